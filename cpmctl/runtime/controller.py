"""THE control cycle. One :meth:`Controller.cycle` reads, computes and writes:

* read: receive this cycle's encoder frames (protocol codec, newest sequence number wins),
  estimate q and q' from a fresh sample; the cycle's state record is :class:`CycleRead`, and
  the supervisor judges what was read (link and bus errors, the estimator's verdict, stale data);
* commands queued by other threads are applied (:mod:`.mode_actions`);
* compute: supervise (firmware, soft limits, loop overruns), then ONE law call of the mode gives
  ONE command ``u`` (saturated by the kernel), then the joint-space motion checks;
* write: encode and send the voltage command (queued DEVICE_CMDs first), fill the record, push it
  to the flight recorder and telemetry, publish the status every ``publish_every`` cycles.

Every fault comes from a :class:`~.supervisor.Supervisor` method; the controller only latches the
records it returns. :meth:`Controller.status` reads what the cycles left and computes nothing.

It never sleeps and takes the time as an argument, so the same object runs under the real-time
daemon loop (:mod:`cpmctl.runtime.daemon`) and lock-step, as fast as possible, against the
in-process emulator (the experiments)::

    emu = InProcessEmulator(load_emulator("config/emulator.yaml"))  # the plant, stepped by us
    ctl = Controller(control, runtime_sections(cfg), emu.host_link)  # a CanLink, as on the robot
    ctl.handshake(sleep=emu.sleep)                           # version, watchdog, first encoder frame
    ctl.request({"cmd": "start", "path": "paper-fig4"})      # the default law
    for k in range(n):
        ctl.cycle(k * ctl.period)                            # ctl.rec: this cycle's record
        emu.service()                                        # lock-step: the plant's period

What each mode outputs: DISABLED and ESTOP 0 V; HOLD / JOG the joint servo (:mod:`.servo`); PATH the TFL
kernel (robust (27) or state feedback); TRAJECTORY the PID baseline; STOPPING the same kernel with
the speed reference ramping to 0, then HOLD; FAULT 0 V + DISABLE (immediately, or after a short
controlled hold for the faults listed in :mod:`.supervisor`).
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque

import numpy as np

from cpmctl.config.physics import joint_top_speeds
from cpmctl.config.runtime import RuntimeSections
from cpmctl.control import layout as CL
from cpmctl.errors import CommandError
from cpmctl.runtime.commands import Command, CommandParser, PreparedRun
from cpmctl.runtime.estimator import ES_RAW, EST_OK, Estimator
from cpmctl.runtime.firmware_session import FirmwareSession
from cpmctl.runtime.jog import Jog
from cpmctl.runtime.mode_actions import ModeActions
from cpmctl.runtime.modes import ACTIVE, ON_PATH, Mode, ModeMachine
from cpmctl.runtime.motion_check import MC_OK, MC_STALL, S_ARMED, S_PEAK, MotionCheck
from cpmctl.runtime.record import R_Y, new_record
from cpmctl.runtime.record_fill import fill_record_k
from cpmctl.runtime.servo import (
    SERVO_NONFINITE,
    SERVO_SATURATED,
    SERVO_STATE_LEN,
    SERVO_WORK_LEN,
    joint_servo_k,
    pack_servo,
)
from cpmctl.runtime.supervisor import FaultRecord, Supervisor

log = logging.getLogger("cpmctl.controller")

JOG_LIMIT_MARGIN = 0.01  # rad: a jog stops this far inside the soft joint limits
TAKEN_REPLY_WAIT = 0.1  # s: a command the loop took is answered within that cycle; this is the margin
PATH_WINDOWS = 50  # publication windows whose worst transversal error the status keeps: 5 s at 10 Hz


# the life of a posted command; every change is made under _Pending.lock, so exactly one of the
# loop (TAKEN, EXPIRED) and the waiting thread (CANCELLED) decides what happened to it
PENDING, TAKEN, EXPIRED, CANCELLED = range(4)


class _Pending:
    """A command posted by another thread, answered by the loop (a tiny future with a deadline)."""

    __slots__ = ("command", "deadline", "event", "reply", "state", "lock")

    def __init__(self, command: Command, deadline: float = math.inf):
        self.command = command
        self.deadline = deadline  # time.monotonic() by which the loop must take it, or drop it
        self.event = threading.Event()
        self.reply: dict | None = None
        self.state = PENDING
        self.lock = threading.Lock()


class CycleRead:
    """The state record of one cycle's read (filled in place, never reallocated)."""

    __slots__ = ("gap", "dt", "sample_ok", "raw", "d")

    def __init__(self, est: Estimator) -> None:
        self.gap = 0.0  # s since the previous cycle (> period: the loop itself was late)
        self.dt = 0.0  # s, the gap bounded to [0, 10 periods]: the laws' time step
        self.sample_ok = False  # a fresh encoder sample was accepted this cycle
        # views into the estimator's state (updated in place): the last accepted reading as taken,
        # waist motor angle [rad] and d2..d4 [m]; and d2..d4 alone (q, q' are est.q, est.qd)
        self.raw = est.S[ES_RAW : ES_RAW + 4]
        self.d = self.raw[1:]


class Controller(ModeActions):
    def __init__(self, control, rt: RuntimeSections, link, *, recorder=None, telemetry=None):
        self.control = control
        self.rt = rt
        model = control.model
        self.model = model
        self.P = model.P
        self.vlim = float(model.voltage_limit)
        self.period = rt.loop.period
        self.modes = ModeMachine()
        self.est = Estimator(self.P, rt.estimator, self.period)
        self.sup = Supervisor(rt.safety, self.P, model.joint_limits, self.period, voltage_limit=self.vlim,
                              top_speeds=joint_top_speeds(model.params)[0])
        self.motion = MotionCheck(rt.safety, self.P)  # following error and stall, joint space
        self._pid_ref = np.zeros(4)  # TRAJECTORY: last q_ref of the PID, and its rate
        self._pid_qd_ref = np.zeros(4)
        self._pid_ref_cycle = -2
        self.jog = Jog(rt.jog, self.P, self.sup.q_lo + JOG_LIMIT_MARGIN, self.sup.q_hi - JOG_LIMIT_MARGIN)
        self.parser = CommandParser(control, self.jog.validate, rt.safety.max_path_speed)
        self.fw = FirmwareSession(link, heartbeat_every=max(1, int(round(rt.loop.rate_hz / 10))))
        self.recorder = recorder
        self.telemetry = telemetry
        # servo (HOLD, JOG, controlled stops)
        self.H = pack_servo(rt.hold, self.vlim)
        self.servo_state = np.zeros(SERVO_STATE_LEN)
        self.servo_work = np.zeros(SERVO_WORK_LEN)
        self.q_ref = np.zeros(4)
        self.qd_ref = np.zeros(4)
        # the law of PATH / TRAJECTORY / STOPPING
        self.run: PreparedRun | None = None  # its holder keeps eta_2^2ref (ramps in STOPPING): holder.speed_ref
        self.stop_ramp_done_at = math.inf
        self.approach = None  # ApproachPhase while PATH / TRAJECTORY / STOPPING approach the path (.approach)
        self.last_approach: dict | None = None
        self.approach_qd_servo = np.zeros(4)  # q'_ref plus the acceleration feedforward, for the servo
        self.zero_diag = np.zeros(CL.DIAG_LEN)
        self.diag = self.zero_diag  # the diagnostics of this cycle's law (zeros outside the path modes)
        self.flags = 0
        # output
        self.u = np.zeros(4)
        self.rec = new_record()
        self.saturated_cycles = 0
        self.saturated_axis = [0, 0, 0, 0]
        # the worst transversal distance [m] of the PATH cycles since the last publication, and
        # (end time, worst) of the last PATH_WINDOWS windows that had any: a client polling at
        # 2 Hz still sees every cycle's error (status "path_error_windows")
        self._window_worst = -1.0
        self.path_windows: deque[tuple[float, float]] = deque(maxlen=PATH_WINDOWS)
        # faults
        self.faults: list[FaultRecord] = []
        self.fault_zero_at = math.inf  # when a controlled-stop fault goes to 0 V
        self.fault_zeroed = True
        self.fault_count = 0
        self.this_fault = 0
        self.enabled_at = math.inf  # when ENABLE was sent
        self.fw_grace_until = 0.0
        # commands from other threads, and the status they read
        self.inbox: queue.SimpleQueue[_Pending] = queue.SimpleQueue()
        # What the loop publishes for the socket thread (:attr:`snapshot`): ~10 Hz and after every
        # posted command. The loop only copies (:meth:`_capture`, a few us); the socket thread
        # builds the status dict from the copy (:meth:`_format`, ~100 us that stay out of the cycle).
        self._captured: dict | None = None
        self.publish_every = max(1, int(round(rt.loop.rate_hz / 10)))
        self.cycles = 0
        self.now = 0.0
        self.read = CycleRead(self.est)
        self._last_now: float | None = None
        self.timing = None  # LoopTiming of the real-time loop, if any
        self.last_lapse: dict | None = None
        self.last_run: PreparedRun | None = None
        self._captured = self._capture()

    # --- start-up --------------------------------------------------------------------------------
    def handshake(self, timeout: float | None = None, **kw) -> None:
        """Version check, firmware watchdog, first fresh encoder cycle (taken as the initial state)."""
        t = self.rt.transport
        first = self.fw.handshake(t.handshake_timeout if timeout is None else timeout, t.watchdog_timeout,
                                  self.period, **kw)
        code = self.est.update(first.seq, first.position, self.fw.sent_at[first.seq])
        self._latch(self.sup.encoder(code, self.est, 0.0, "first encoder sample: "))
        self._captured = self._capture()

    # --- commands ------------------------------------------------------------------------------
    def request(self, req: dict) -> dict:
        """Validate and apply a request now (the loop's own thread, or lock-step use)."""
        if req.get("cmd") == "status":
            return {"ok": True, **self.status()}
        try:
            cmd = self.parser.parse(req)
        except CommandError as err:
            return {"ok": False, "error": str(err), "kind": "invalid"}
        return self.apply(cmd, self.now)

    def post(self, cmd: Command, timeout: float = 1.0) -> dict:
        """From another thread: hand a parsed command to the loop and wait for its answer.

        The command carries its deadline (now + ``timeout``). It is carried out and acknowledged,
        or never carried out: the loop drops one it finds past its deadline, and a waiter that
        times out withdraws it first, so a "not carried out" reply is always true."""
        p = _Pending(cmd, time.monotonic() + timeout)
        self.inbox.put(p)
        if p.event.wait(timeout):
            return p.reply or {"ok": False, "error": f"{cmd.name}: no reply", "kind": "refused"}
        with p.lock:
            if p.state == PENDING:
                p.state = CANCELLED  # the loop will skip it
        if p.state == CANCELLED:
            return {"ok": False, "kind": "expired",
                    "error": f"{cmd.name}: not carried out: the control loop did not take it within {timeout:g} s"}
        # the loop took it (or dropped it) in the same instant: its answer follows within a cycle
        if p.event.wait(TAKEN_REPLY_WAIT):
            return p.reply or {"ok": False, "error": f"{cmd.name}: no reply", "kind": "refused"}
        return {"ok": False, "kind": "unknown",
                "error": f"{cmd.name}: the control loop took it but has not answered; check status"}

    def _drain(self, now: float) -> None:
        inbox = self.inbox
        if inbox.empty():  # the usual cycle: one C call, not a raised and caught queue.Empty
            return
        while True:
            try:
                p = inbox.get_nowait()
            except queue.Empty:
                return
            with p.lock:
                if p.state != PENDING:
                    continue  # withdrawn by its waiter: never carried out
                late = time.monotonic() - p.deadline
                p.state = EXPIRED if late > 0.0 else TAKEN
            if p.state == EXPIRED:
                p.reply = {"ok": False, "kind": "expired",
                           "error": f"{p.command.name}: not carried out: it reached the control loop "
                                    f"{late * 1e3:.0f} ms after its deadline"}
                p.event.set()
                continue
            try:
                p.reply = self.apply(p.command, now)
            except Exception as err:  # noqa: BLE001 - never let a command kill the loop
                log.exception("command %s failed", p.command.name)
                p.reply = {"ok": False, "error": f"{p.command.name}: internal error: {err}", "kind": "refused"}
            self._captured = self._capture()  # before the reply: a status right after it shows the effect
            p.event.set()

    # --- the cycle ----------------------------------------------------------------------------------
    def cycle(self, now: float) -> None:
        """One control cycle at time ``now`` [s]: read, commands, compute, write."""
        self._read(now)
        self._drain(now)  # commands from the socket
        # compute: supervise, then the law of the mode -> ONE command, self.u [V]; the joint-space checks
        dt = self.read.dt
        self._supervise(now)
        self._law(now, dt)
        if self.modes.mode in ACTIVE:
            self._check_motion(now, dt)
        self._write(now)

    def _read(self, now: float) -> None:
        """This cycle's state record (:class:`CycleRead`): the frames that arrived, the estimate
        from a fresh sample, and the supervisor's verdict on them."""
        r = self.read
        last = self._last_now
        r.gap = self.period if last is None else now - last  # > period: the loop itself was late
        r.dt = min(max(r.gap, 0.0), 10.0 * self.period)
        self._last_now = now
        self.now = now
        self.this_fault = 0
        fw = self.fw
        sup = self.sup
        fresh = fw.receive(now)
        if fw.link_error:
            self._fault(sup.transport(fw.link_error, now))
        if fw.bus_error:
            self._latch(sup.bus_error(fw.bus_error, now))
        r.sample_ok = False
        if fresh is not None:
            code = self.est.update(fresh.seq, fresh.position, fw.sent_at[fresh.seq])
            r.sample_ok = code == EST_OK
            if not r.sample_ok:
                self._latch(sup.encoder(code, self.est, now))
            f = sup.encoder_flags(fresh.encoder_fault, now)
            if f is not None:
                self._fault(f)
        f = sup.sample(r.sample_ok, now, r.gap, self.drives_motors, self.u, self.est.qd)  # u: still applied
        if f is not None:
            self._fault(f)

    def _write(self, now: float) -> None:
        """Send the command (queued DEVICE_CMDs first), record the cycle, publish the status."""
        fw = self.fw
        fw.send_cycle(self.u, now)
        if fw.link_error and self.modes.mode != Mode.FAULT:
            self._fault(self.sup.transport(fw.link_error, now))
        tm = self.timing
        fill_record_k(self.rec, now, self.cycles, fw.last_sent_seq, int(self.modes.mode), self.this_fault,
                      self.flags, fw.fw_faults, self.read.raw, self.est.q, self.est.qd, self.P,
                      self.diag, self.u, 0.0 if tm is None else tm.period_error_ns * 1e-9,
                      0.0 if tm is None else tm.last_exec_ns * 1e-9)
        if self.recorder is not None:
            self.recorder.push(self.rec)
        if self.telemetry is not None:
            self.telemetry.offer(self.rec)
        self.cycles += 1
        if self.cycles % self.publish_every == 0:
            if self._window_worst >= 0.0:
                self.path_windows.append((now, self._window_worst))
                self._window_worst = -1.0
            self._captured = self._capture()

    def _latch(self, f: FaultRecord | None) -> None:
        if f is not None:
            self._fault(f)

    def _supervise(self, now: float) -> None:
        fw = self.fw
        sup = self.sup
        mode = self.modes.mode
        tm = self.timing
        if tm is not None and tm.late_cycles and mode in ACTIVE:  # at 0 V a slow loop endangers nothing
            self._latch(sup.overrun(tm.late_cycles, self.rt.loop.max_consecutive_misses, now))
        if now >= self.fw_grace_until:
            f = sup.firmware(fw.fw_faults, fw.state, now)
            if f is not None:
                self._fault(f)
        if self.modes.mode in ACTIVE:
            f = sup.firmware_state(fw, self.enabled_at, now)
            if f is not None:
                self._fault(f)
            elif self.est.started:
                f = sup.limits(self.est.q, self.read.d, now)
                if f is not None:
                    self._fault(f)

    def _law(self, now: float, dt: float) -> None:
        mode = self.modes.mode
        u = self.u
        self.flags = 0
        if mode == Mode.DISABLED or mode == Mode.ESTOP:
            u[:] = 0.0
            return
        if mode == Mode.FAULT:
            if self.fault_zeroed:
                u[:] = 0.0
                return
            if now >= self.fault_zero_at:
                self._zero_and_disable()
                self.fault_zeroed = True
                log.warning("controlled stop done: 0 V, firmware disabled")
                return
            self._servo(dt)
            return
        if mode == Mode.HOLD:
            self._servo(dt)
            return
        if mode == Mode.JOG:
            if self.jog.expired(now):
                renewed = self.jog.renewed
                self.last_lapse = {"renewed": renewed, "lapsed": now, "after_s": now - renewed}
                self._enter_hold(f"jog lease lapsed ({(now - renewed) * 1e3:.0f} ms without renewal)", now,
                                 from_ref=True)
                self._servo(dt)
                return
            self.jog.step(self.est.q, self.q_ref, self.qd_ref, dt)
            self._servo(dt)
            return
        if self.approach is not None:  # PATH / TRAJECTORY / STOPPING, approaching: joint servo on the move
            self._approach_cycle(now, dt)
            return
        # PATH, TRAJECTORY, STOPPING: the run's kernel
        run = self.run
        assert run is not None
        holder = run.holder
        if mode == Mode.STOPPING:
            self._ramp(holder, now, dt)
            if self.modes.mode == Mode.HOLD:
                self._servo(dt)
                return
        flags = holder.step(self.est.q, self.est.qd, dt)
        self.flags = flags
        u[:] = holder.u
        if mode == Mode.PATH:
            d = float(holder.diag[CL.D_DISTANCE])
            if d > self._window_worst:
                self._window_worst = d
        if flags & CL.F_SATURATED:
            self._count_saturation()
        f = self.sup.law_output(flags, run.controller, run.law.margin_of, holder.diag, holder.speed_ref, now)
        if f is not None:
            self._fault(f)
        if self.modes.mode == Mode.FAULT and not self.fault_zeroed:
            self._servo(dt)  # a controlled-stop fault: hold from this very cycle
        elif self.modes.mode == Mode.FAULT:
            u[:] = 0.0

    def _check_motion(self, now: float, dt: float) -> None:
        """Following error (modes with a joint reference) and stall (all driving modes)."""
        mode = self.modes.mode
        run = self.run
        if mode in (Mode.HOLD, Mode.JOG) or self.approach is not None:  # the servo's reference (approach too)
            q_ref, qd_ref, has_ref = self.q_ref, self.qd_ref, True
        elif run is not None and not run.law.follows_path:  # TRAJECTORY, or STOPPING on the PID
            q_ref, qd_ref = self.diag[CL.D_QREF : CL.D_QREF + 4], self._pid_qd_ref
            if self._pid_ref_cycle == self.cycles - 1 and dt > 0.0:  # q'_ref: difference of q_ref
                np.subtract(q_ref, self._pid_ref, out=qd_ref)
                qd_ref /= dt
            else:
                qd_ref[:] = 0.0
            self._pid_ref[:] = q_ref
            self._pid_ref_cycle = self.cycles
            has_ref = True
        else:  # PATH / STOPPING on the TFL law: no joint reference, the stall check only
            q_ref, qd_ref, has_ref = self.q_ref, self.qd_ref, False
        code = self.motion.check(self.est.q, self.est.qd, q_ref, qd_ref, has_ref, self.u, dt)
        if code != MC_OK:
            self._fault(self.sup.motion(code == MC_STALL, f"{mode.name}: {self.motion.describe(code)}", now))

    def _ramp(self, holder, now: float, dt: float) -> None:
        """STOPPING: speed reference -> 0 at the configured deceleration, then HOLD when settled."""
        v = holder.speed_ref
        step = self.rt.stop.deceleration * dt
        v = 0.0 if abs(v) <= step else v - math.copysign(step, v)
        holder.speed_ref = v
        if v == 0.0:
            if self.stop_ramp_done_at == math.inf:
                self.stop_ramp_done_at = now
            speed = abs(holder.diag[CL.D_ETA + 1])
            waited = now - self.stop_ramp_done_at
            if speed < self.rt.stop.settle_speed or waited > self.rt.stop.timeout:
                why = f"speed {speed * 1e3:.1f} mm/s" if speed < self.rt.stop.settle_speed else \
                    f"timeout {self.rt.stop.timeout:g} s"
                self._enter_hold(f"controlled stop done ({why})", now)

    def _servo(self, dt: float, qd_ref=None) -> None:
        flags = joint_servo_k(self.est.q, self.est.qd, self.q_ref, self.qd_ref if qd_ref is None else qd_ref, dt,
                              self.P, self.H, self.servo_state, self.servo_work, self.u)
        if flags & SERVO_SATURATED:
            self._count_saturation()
        if flags & SERVO_NONFINITE:
            self._fault(self.sup.servo_output(True, self.now))
            self.u[:] = 0.0

    def _count_saturation(self) -> None:
        self.saturated_cycles += 1
        u = self.u
        for i in range(4):
            if abs(u[i]) >= self.vlim:
                self.saturated_axis[i] += 1

    @property
    def drives_motors(self) -> bool:
        """True while voltages may be applied: an active mode, or a controlled-stop fault still
        holding. The daemon's loop spins (keeps its deadlines tight) only then."""
        mode = self.modes.mode
        return mode in ACTIVE or (mode == Mode.FAULT and not self.fault_zeroed)

    @property
    def speed_ref(self) -> float:
        """eta_2^2ref now [m/s], as the run's law reads it (0 without a run)."""
        return 0.0 if self.run is None else self.run.holder.speed_ref

    # --- status ------------------------------------------------------------------------------------
    @property
    def snapshot(self) -> dict:
        """The status as the loop last published it (:meth:`_capture`); built by the caller's thread."""
        return self._format(self._captured)

    @property
    def publication(self) -> object:
        """The loop's last publication itself: a new object each time the loop publishes (10 Hz and
        after each command), so a reader can tell whether :attr:`snapshot` would differ."""
        return self._captured

    def status(self) -> dict:
        """The status object now (the socket adds ``loop``). SI values plus the display fields in mm.

        It reads what the cycles recorded and computes nothing: the path figures are those of the
        run's last law step (``path_figures``: "live" while a path mode runs it, "end of run" for
        a run that ended, in FAULT too), the wrist position that of the last record."""
        return self._format(self._capture())

    def _capture(self) -> dict:
        """Copies of what the cycles change, taken in the loop thread (no formatting: a few us)."""
        run = self.run
        shown = run if run is not None else self.last_run
        sup, motion = self.sup, self.motion
        return {
            "mode": self.modes.mode, "since": self.modes.since, "faults": list(self.faults), "shown": shown,
            "diag": (shown.holder.diag if shown is not None else self.zero_diag).copy(),
            "speed_ref": shown.holder.speed_ref if shown is not None else None,
            "approach": None if self.approach is None else self.approach.describe(self.now),
            "last_approach": self.last_approach, "q": self.est.q.copy(), "qd": self.est.qd.copy(),
            "u": self.u.copy(), "wrist": self.rec[R_Y : R_Y + 3].copy(),
            "saturated": (self.saturated_cycles, list(self.saturated_axis)),
            "not_ready": sup.not_ready, "rejected": self.est.rejected,
            "stale": (sup.max_stale, sup.stale_age, sup.max_stale_age), "armed": sup.armed,
            "motion": (bool(motion.S[S_ARMED]), motion.max_timer, float(motion.S[S_PEAK])),
            "jog": self.jog.describe(), "last_lapse": self.last_lapse,
            "transitions": list(self.modes.history)[-8:], "cycles": self.cycles, "now": self.now,
            "path_windows": list(self.path_windows),
        }

    def _format(self, c: dict) -> dict:
        """The status dict of a capture (any thread). The firmware session's facts and the link's
        counters are read here, as they are: they are counters and states the loop replaces whole."""
        mode, shown, diag = c["mode"], c["shown"], c["diag"]
        on_path = shown is not None
        max_stale, stale_age, max_stale_age = c["stale"]
        armed, max_timer, peak = c["motion"]
        return {
            "mode": mode.name,
            "since": round(c["since"], 6),
            "faults": [f.as_dict() for f in c["faults"]],
            "transversal_error_mm": float(diag[CL.D_DISTANCE]) * 1e3 if on_path else None,
            # [end time s, worst transversal error mm] of each ~0.1 s publication window with PATH
            # cycles, the last PATH_WINDOWS of them: every cycle's error, whatever the poll rate
            "path_error_windows": [[round(t, 6), round(w * 1e3, 4)] for t, w in c["path_windows"]],
            "speed_mm_s": float(diag[CL.D_ETA + 1]) * 1e3 if on_path else None,
            "speed_ref_mm_s": c["speed_ref"] * 1e3 if on_path else None,
            "path": None if shown is None else shown.path,
            "path_figures": None if shown is None else "live" if mode in ON_PATH else "end of run",
            "phase": ("approach" if c["approach"] is not None else "follow") if mode in ON_PATH else None,
            "approach": c["approach"],
            "last_approach": c["last_approach"],
            "controller": None if shown is None else shown.controller,
            "arc_m": float(diag[CL.D_ETA]) if on_path else None,
            "xi": [float(x) for x in diag[CL.D_XI : CL.D_XI + 6]],
            "margin": float(diag[CL.D_MARGIN]),
            "q": c["q"].tolist(),
            "qd": c["qd"].tolist(),
            "u": c["u"].tolist(),
            "wrist_mm": [float(v) * 1e3 for v in c["wrist"]],
            "saturation": {"cycles": c["saturated"][0], "per_axis": c["saturated"][1]},
            "firmware": self.fw.describe(),
            "ready": c["not_ready"] is None,
            "not_ready": c["not_ready"],  # why start / jog / hold are refused now, or None
            "estimator": {"rejected": c["rejected"], "max_stale_cycles": max_stale,
                          "stale_ms": round(stale_age * 1e3, 3), "max_stale_ms": round(max_stale_age * 1e3, 3)},
            "path_check_armed": c["armed"],
            "motion_check": {"following_armed": armed, "max_stall_s": round(max_timer, 4),
                             "peak_following_fraction": round(peak, 4)},
            "jog": {**c["jog"], "lease_s": self.jog.lease, "last_lapse": c["last_lapse"]},
            "transitions": [t.as_dict() for t in c["transitions"]],
            "cycles": c["cycles"],
            "time": round(c["now"], 6),
            "link": dict(self.fw.link.counters),
        }
