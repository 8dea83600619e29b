"""What commands and faults do to the mode: the transitions of :mod:`.modes` and their entry actions.

A mixin of :class:`cpmctl.runtime.controller.Controller` (it uses the controller's estimator,
supervisor, jog, servo arrays, firmware session and flight recorder):

* entering an active mode from rest queues ENABLE; estop, disable and immediate faults queue
  DISABLE with 0 V (sent in the same cycle, before the voltage command); reset queues CLEAR_FAULT;
* HOLD holds the measured pose (bumpless after a path law) or, after JOG, the jog's reference;
* a start farther than ``approach.capture_distance`` from the path (a PID start with
  ``trajectory_start``: from that point) begins with the approach phase (:mod:`.approach`): the
  joint servo moves the arm there at bounded speeds, then the run's law takes over; a stop during
  it slows the move down to HOLD;
* a fault latches FAULT with its code and reason, triggers the flight recorder, and either zeroes
  the output at once or, for the controlled-stop faults, holds the pose for
  ``safety.controlled_stop_time`` first (:mod:`.supervisor` lists which).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from cpmctl.control.approach import ApproachError
from cpmctl.control.layout import F_ZERO_OUTPUT, PS_ARC_REF, PS_REF_STARTED
from cpmctl.runtime.approach import FAILED, HAND_OVER, ApproachPhase, approach_target
from cpmctl.runtime.commands import Command, PreparedRun
from cpmctl.runtime.modes import ACTIVE, LATCHED, ON_PATH, Mode
from cpmctl.runtime.servo import H_KD, bumpless_integral_k
from cpmctl.runtime.supervisor import FaultRecord
from firmware_protocol import CommandCode

MAX_FAULTS_KEPT = 8  # faults listed while FAULT latches (the first one is the cause)
log = logging.getLogger("cpmctl.modes")


class ModeActions:
    """Command application and fault latching (mixed into Controller)."""

    def apply(self, cmd: Command, now: float) -> dict:
        """Apply one validated command; the reply says whether it was accepted. Which mode a
        command may lead to is the table's (:data:`.modes.ALLOWED`, via ``self.modes.can``)."""
        mode = self.modes.mode
        name = cmd.name
        if name == "estop":
            self.estop("estop command", now)
            return self._ok()
        if name == "reset":
            if mode not in LATCHED:
                return self._refuse(f"reset: nothing to reset (mode {mode.name})") if not self.fw.fw_faults \
                    else self._clear_firmware(now)
            return self._reset(now)
        if mode in LATCHED:
            return self._refuse(f"{name}: in {mode.name} ({self._latch_line()}); reset first")
        if name == "disable":
            if mode != Mode.DISABLED:
                self._go(Mode.DISABLED, "disable command", now)
                self._zero_and_disable()
            return self._ok()
        if name in ("hold", "start", "jog") and mode == Mode.DISABLED and not cmd.jog_stop:
            if self.sup.not_ready:
                return self._refuse(f"{name}: not ready: {self.sup.not_ready}; refused until the encoder "
                                    "data is fresh again (check the firmware link)")
            if not self.est.started:  # after a reset, until the next sample: q is unknown, not 0
                return self._refuse(f"{name}: no encoder sample since the reset yet; try again")
        if name == "hold":
            if mode == Mode.HOLD:
                return self._ok()
            self._enter_hold(f"hold command (from {mode.name})", now, from_ref=mode == Mode.JOG)
            return self._ok()
        if name == "stop":
            if mode in (Mode.PATH, Mode.TRAJECTORY) and self.approach is not None:
                self._go(Mode.STOPPING, f"stop command during the approach: slowing the move to rest in "
                         f"{self.approach.stop_time:.2f} s", now)
                return self._ok()
            if mode in (Mode.PATH, Mode.TRAJECTORY):
                self._go(Mode.STOPPING, f"stop command: ramping {self.run.holder.speed_ref * 1e3:.0f} mm/s to 0 at "
                         f"{self.rt.stop.deceleration:g} m/s^2", now)
                return self._ok()
            if mode == Mode.JOG:
                self._enter_hold("stop command (jog)", now, from_ref=True)
                return self._ok()
            return self._ok()  # STOPPING, HOLD, DISABLED: stopping or at rest already
        if name == "start":
            new = self._run_mode(cmd.run)
            if not self.modes.can(new):
                return self._refuse(f"start: refused in {mode.name}; stop first")
            outside = self.sup.outside(self.est.q)
            if outside:
                return self._refuse(f"start: {outside}; jog it back inside first")
            return self._start(cmd.run, new, now)
        if name == "jog":
            return self._jog(cmd, now)
        return self._refuse(f"{name}: not allowed in {mode.name}")

    def _ok(self) -> dict:
        return {"ok": True, "mode": self.modes.mode.name}

    def _refuse(self, text: str) -> dict:
        return {"ok": False, "error": text, "kind": "refused", "mode": self.modes.mode.name}

    # --- mode changes ------------------------------------------------------------------------------
    def _go(self, new: Mode, reason: str, now: float, fault: str | None = None) -> None:
        old = self.modes.mode
        self.modes.transition(new, reason, now, fault)
        self.motion.restart()
        if old not in ACTIVE and new in ACTIVE:
            self.fw.command(CommandCode.ENABLE)
            self.enabled_at = now
        if new in ON_PATH:
            self.sup.strict()
        elif new in (Mode.HOLD, Mode.JOG) and old not in (Mode.HOLD, Mode.JOG):
            self.sup.allow_from(self.est.q, self.read.d)
        if old == Mode.JOG and new != Mode.JOG:
            self.jog.end()
        if new not in ON_PATH:
            self.approach = None
            self.diag = self.zero_diag
            if new != Mode.FAULT and self.run is not None:
                self.last_run = self.run  # for the transversal error shown while holding
                self.run = None

    def _enter_hold(self, reason: str, now: float, from_ref: bool = False) -> None:
        """HOLD at the current reference (after JOG) or the measured pose (bumpless after a law)."""
        if not from_ref:
            self._servo_takes_over(self.modes.mode)
        self.qd_ref[:] = 0.0
        self._go(Mode.HOLD, reason, now)

    def _servo_takes_over(self, previous: Mode) -> None:
        """The servo holds the measured pose. After a path law it starts with the effort that law
        last applied (bumpless transfer); after HOLD/JOG it keeps its integral; else from zero."""
        self.q_ref[:] = self.est.q
        self.qd_ref[:] = 0.0
        if previous in ON_PATH and self.est.started and not self.flags & F_ZERO_OUTPUT:  # a law output to keep
            bumpless_integral_k(self.est.q, self.est.qd, self.u, self.P, self.H, self.servo_state, self.servo_work)
        elif previous not in (Mode.HOLD, Mode.JOG):
            self.servo_state[:] = 0.0

    @staticmethod
    def _run_mode(run: PreparedRun) -> Mode:
        """The mode a run's law runs in (its registry entry says)."""
        return Mode[run.law.mode]

    def _start(self, run: PreparedRun, new: Mode, now: float) -> dict:
        approach = None
        holder = run.holder
        # a PID trajectory told where to start (PidTracker.start_at) must start there
        arc0 = float(holder.state[PS_ARC_REF]) if new == Mode.TRAJECTORY and holder.state[PS_REF_STARTED] else None
        if self.est.started:
            _, y_star, distance = approach_target(self.est.q, holder.path, self.P,
                                                  self.control.controllers.singularity.centre_tolerance, arc0)
            if distance >= self.rt.approach.capture_distance:
                where = "its nearest point" if arc0 is None else f"sigma({arc0:g} m)"
                try:
                    approach = ApproachPhase(self.rt.approach, self.est.q.copy(), holder.path, self.P,
                                             self.control.elbow_sign, y_star, arc0 is not None, now)
                except ApproachError as err:
                    return self._refuse(f"start: cannot approach {run.path}: {err}")
                outside = self.sup.outside(approach.q_target)
                if outside:
                    return self._refuse(f"start: cannot approach {run.path}: at {where} the {outside}")
                approach.arc0 = arc0
        self.run = run
        self.stop_ramp_done_at = math.inf
        self.sup.start_path(now)
        self.diag = run.holder.diag
        how = "" if approach is None else (
            f", approaching from {approach.start_distance * 1e3:.0f} mm in {approach.duration:.2f} s first")
        self._go(new, f"start: {run.controller} on {run.path} at {holder.speed_ref * 1e3:.0f} mm/s{how}", now)
        if approach is not None:
            if self.modes.last.old == Mode.DISABLED:
                self.servo_state[:] = 0.0  # (from HOLD the servo keeps its integral: bumpless)
            self.approach = approach
        return self._ok()

    # --- the approach phase of PATH / TRAJECTORY (see .approach) --------------------------------------
    def _approach_cycle(self, now: float, dt: float) -> None:
        """PATH, TRAJECTORY or STOPPING while approaching: the servo tracks the move; hand over or stop."""
        ap = self.approach
        stopping = self.modes.mode == Mode.STOPPING
        if stopping:
            ap.slow_down(dt)
        result = ap.step(self.est.q, dt, now, self.q_ref, self.qd_ref)
        self.run.holder.step(self.est.q, self.est.qd, 0.0)  # dt = 0: evaluates the transversal error (record, status)
        # The servo's a = kp e + kd (q'_ref + ff - q') + ki int e: ff = q''_ref / kd adds exactly the
        # acceleration feedforward q''_ref of computed torque (M q''_ref) without a second servo kernel.
        ff = self.approach_qd_servo  # (in place: no arrays allocated per cycle)
        np.divide(ap.qdd_ref, self.H[H_KD : H_KD + 4], out=ff)
        ff += self.qd_ref
        self._servo(dt, ff)
        if stopping and ap.rate == 0.0:
            self._enter_hold("controlled stop during the approach done", now, from_ref=True)
        elif result == FAILED:
            self._fault(self.sup.approach_failed(ap.failure(), now))  # a controlled stop: the servo holds
        elif result == HAND_OVER and not stopping:
            self._hand_over(now)

    def _hand_over(self, now: float) -> None:
        """The move has ended on the path: the law starts afresh from here, as a start there would
        (a PID trajectory from its trajectory_start, its time running from now)."""
        ap = self.approach
        self.approach = None
        self.last_approach = {**ap.describe(now), "handover_distance_mm": ap.distance * 1e3, "handed_over_at": now}
        self.run.holder.reset()
        if ap.arc0 is not None:
            self.run.holder.start_at(ap.arc0)
        self.sup.start_path(now)
        log.info("approach done after %.2f s (wrist %.2f mm from its target): %s", now - ap.started,
                 ap.distance * 1e3, self.modes.mode.name)

    def _jog(self, cmd: Command, now: float) -> dict:
        mode = self.modes.mode
        if cmd.jog_stop:
            if mode == Mode.JOG:
                self._enter_hold("jog stop", now, from_ref=True)
            return self._ok()
        kind, index, velocity = cmd.jog
        if mode == Mode.JOG:
            if (kind, index) == (self.jog.kind, self.jog.index):
                self.jog.velocity = velocity
                self.jog.renew(now)
            else:
                self.jog.begin(kind, index, velocity, now)
            return self._ok()
        if not self.modes.can(Mode.JOG):
            return self._refuse(f"jog: refused in {mode.name}; stop first")
        if mode == Mode.DISABLED:
            self.q_ref[:] = self.est.q
            self.servo_state[:] = 0.0
        self.jog.begin(kind, index, velocity, now)
        self._go(Mode.JOG, f"jog {kind} {index + 1 if kind == 'joint' else 'xyz'[index]} at {velocity:g} "
                 f"{'rad/s' if kind == 'joint' else 'm/s'}", now)
        return self._ok()

    def estop(self, reason: str, now: float) -> None:
        """0 V and firmware DISABLE in this cycle; latched (ESTOP) until ``reset``. In FAULT the
        fault stays latched and a controlled stop's hold ends now."""
        if self.modes.mode not in LATCHED:
            self._go(Mode.ESTOP, reason, now)
        self._zero_and_disable()
        self.fault_zeroed = True

    def shutdown_output(self, reason: str, now: float) -> None:
        """0 V and DISABLE for good (daemon exit), also ending a controlled-stop fault's hold."""
        if self.modes.mode not in LATCHED and self.modes.mode != Mode.DISABLED:
            self._go(Mode.DISABLED, reason, now)
        self._zero_and_disable()
        self.fault_zeroed = True

    def _zero_and_disable(self) -> None:
        self.u[:] = 0.0
        self.fw.command(CommandCode.DISABLE)
        self.enabled_at = math.inf

    def _reset(self, now: float) -> dict:
        self.faults.clear()
        self.sup.reset()
        self.est.reset()
        self.fault_zero_at = math.inf
        self.fault_zeroed = True
        self.run = None
        self._go(Mode.DISABLED, "reset command", now)
        return self._clear_firmware(now)

    def _clear_firmware(self, now: float) -> dict:
        self.fw.clear_faults()
        self.fw_grace_until = now + self.rt.safety.enable_timeout
        return self._ok()

    def _fault(self, rec: FaultRecord) -> None:
        """Latch the supervisor's finding ``rec`` (a code already listed is not added again)."""
        code, reason, now = rec.code, rec.reason, rec.time
        if any(f.code == code for f in self.faults):
            return
        if len(self.faults) < MAX_FAULTS_KEPT:
            self.faults.append(rec)
        self.fault_count += 1
        self.this_fault = int(code)
        if self.modes.mode == Mode.FAULT:
            if not rec.controlled_stop and not self.fault_zeroed:  # escalate to 0 V now
                self._zero_and_disable()
                self.fault_zeroed = True
            return
        previous = self.modes.mode
        self._go(Mode.FAULT, f"{code.name}: {reason}", now, fault=code.name)
        if rec.controlled_stop and previous in ACTIVE:
            self._servo_takes_over(previous)
            self.fault_zero_at = now + self.rt.safety.controlled_stop_time
            self.fault_zeroed = False
        else:
            self._zero_and_disable()
            self.fault_zeroed = True
        if self.recorder is not None:
            self.recorder.trigger(reason, code.name.lower(), extra={"faults": [f.as_dict() for f in self.faults]})

    def _latch_line(self) -> str:
        """What latched: the first faults, or the estop's reason."""
        if self.modes.mode == Mode.ESTOP:
            return f"{self.modes.last.reason} at {self.modes.since:.3f} s"
        return "; ".join(f"{f.code.name}: {f.reason}" for f in self.faults[:2]) or "no fault recorded"
