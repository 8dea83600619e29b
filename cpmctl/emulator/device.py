"""The emulated device: true plant + firmware twin + encoders + latency + fault injection.

Frames in, outgoing items out (see :mod:`cpmctl.emulator.faults`); no I/O and no clock of its
own: ``now`` (monotonic wall time [s]) is passed in. Two clock modes:

* **lock-step**: every VOLTAGE_CMD that reaches the emulator is one cycle handshake: the plant
  advances exactly one control period (even if a fault then loses the frame, or the firmware
  drops it as stale: the controller's cycle happened), and the encoder reply carries the state
  at the end of that period. Deterministic, as fast as the CPU allows.
* **real-time**: :meth:`update` advances the plant on the wall clock, one period per period
  elapsed; a VOLTAGE_CMD only sets the voltage and is answered with the newest encoder sample
  (the periods that ended before it arrived run first; commands found queued together after
  the emulator was descheduled are answered one period apart, see :meth:`_pace`).
  A late controller is simply late: its previous voltage (or 0 V after the watchdog) stays on.

Host gaps (:mod:`cpmctl.emulator.host_clock`, docs/emulator-time.md): with ``detect_host_gaps``
(the serving loop sets it) the firmware and the plant run on the host clock minus the time this
process could not run; every public entry converts the host time ``now`` it is given into that
firmware time first. Commands found queued after a gap give back one period each (paced).

Latency: a voltage command takes effect ``latency_periods`` plant cycles after it was received.
The amplifier output is 0 V whenever the firmware is not ENABLED (the delay line is flushed).
"""

from __future__ import annotations

import numpy as np

from cpmctl.config.emulator import EmulatorConfig, FaultSpec
from cpmctl.emulator.choices import CLOCKS, LOCKSTEP, REALTIME  # noqa: F401 - re-exported
from cpmctl.emulator.faults import BUS_OFF, SEND, FaultInjector, Outgoing
from cpmctl.emulator.firmware import FirmwareTiming, FirmwareTwin
from cpmctl.emulator.host_clock import HostGapClock
from cpmctl.emulator.plant import make_plant
from cpmctl.emulator.sensors import EncoderModel
from cpmctl.emulator.stability import check_scenario_physics
from firmware_protocol import DeviceState, Fault, Frame, MsgId, encode

MAX_CATCH_UP = 100  # real-time: at most this many periods owed at once; beyond, the clock resyncs
_ENABLED = DeviceState.ENABLED


class EmulatedDevice:
    """One emulated CPM: ``receive(frame, now)`` and ``update(now)`` return what to transmit."""

    def __init__(self, cfg: EmulatorConfig, clock: str = LOCKSTEP, detect_host_gaps: bool = False):
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, got {clock!r}")
        self.cfg = cfg
        self.clock = clock
        check_scenario_physics(cfg)  # a plant too stiff for its integrator step is never built
        self.plant = make_plant(cfg)
        fw = cfg.firmware
        self.firmware = FirmwareTwin(FirmwareTiming(fw.watchdog_timeout, fw.status_period, fw.firmware_build,
                                                    plant_clock_watchdog=clock == LOCKSTEP))
        self.encoders = EncoderModel(cfg)
        self.faults = FaultInjector(cfg.faults, fw.control_period)
        self.period = fw.control_period
        self.host_clock = HostGapClock(self.period, detect=detect_host_gaps)
        self.latency = cfg.latency_periods
        self._delay_line = np.zeros((self.latency + 1, 4))  # a ring of the commands in flight
        self._target = np.zeros(4)  # the newest accepted command while ENABLED [V]
        self._applied = np.zeros(4)
        self.reading = [0.0] * 4  # the newest encoder reading (protocol axes)
        self.encoder_fault = [False] * 4
        self.voltage_limited = [False] * 4
        self.counters = {"rx_frames": 0, "tx_frames": 0, "replies": 0, "late_periods": 0, "paced_commands": 0}
        self._t0: float | None = None  # real-time: wall time of plant time 0
        self._was_silent = False
        self._sample()

    # --- truth, for the status socket and the experiments ----------------------------------------
    @property
    def cycle(self) -> int:
        return self.plant.cycles

    @property
    def plant_time(self) -> float:
        return self.plant.time

    @property
    def applied_voltage(self) -> np.ndarray:
        return self._applied.copy()

    # --- inputs ----------------------------------------------------------------------------------
    def receive(self, frame: Frame, now: float, queued_after: int = 0) -> list[Outgoing]:
        """One frame from the host at host time ``now``. ``queued_after``: real time only, how many
        more VOLTAGE_CMDs were read with this one and wait behind it (see :meth:`_pace`)."""
        self.host_clock.observe(now)
        return self._receive(frame, self.host_clock.now(now), queued_after)

    def _receive(self, frame: Frame, now: float, queued_after: int) -> list[Outgoing]:
        """:meth:`receive` at firmware time ``now``."""
        self.counters["rx_frames"] += 1
        out: list[Outgoing] = []
        is_voltage = frame.can_id == MsgId.VOLTAGE_CMD
        handshake = is_voltage and self.clock == LOCKSTEP
        if handshake:
            self._begin_cycle(now, out)
        elif is_voltage and self.clock == REALTIME:
            self._pace(now, queued_after, out)
        fate = self.faults.take_in(frame)
        accepted = None
        if fate == "pass":
            replies, accepted = self.firmware.handle(frame, now, self.plant_time)
            self._emit_messages(replies, out)
        elif fate == "corrupt":
            self.firmware.counters["rx_errors"] += 1  # the receiver's CRC check caught it
        if accepted is not None and self.firmware.enabled:
            self._target[:] = accepted.u
        if handshake:
            self._step(now, out)
        if accepted is not None:
            a, b = self.firmware.encoder_reply(accepted.seq, self.reading, self.encoder_fault,
                                               self.voltage_limited)
            self.counters["replies"] += 1
            self._emit_messages((a, b), out)
        if handshake:
            out.extend(self.faults.release(self.cycle))
        self._cut_if_disabled()
        return out

    def receive_batch(self, frames: list[Frame], now: float) -> list[Outgoing]:
        """Frames read together from the host, in order; in real time each VOLTAGE_CMD learns how
        many more wait behind it (the pacing of :meth:`_pace`). After a host gap, each queued
        VOLTAGE_CMD gives one period back to the firmware clock (they were sent while the
        emulated MCU could not run; it answers them one period apart)."""
        out: list[Outgoing] = []
        behind = sum(1 for f in frames if f.can_id == MsgId.VOLTAGE_CMD)
        clk = self.host_clock
        clk.observe(now)
        clk.credit(behind)
        now = clk.now(now)
        for f in frames:
            if f.can_id == MsgId.VOLTAGE_CMD:
                behind -= 1
            out.extend(self._receive(f, now, behind))
        return out

    def update(self, now: float) -> list[Outgoing]:
        """Timers: the watchdog and periodic STATUS; in real time also the plant's periods."""
        self.host_clock.observe(now)
        now = self.host_clock.now(now)
        out: list[Outgoing] = []
        if self.clock == REALTIME:
            self._advance(self._periods_due(now), now, out)
        self._emit_messages(self.firmware.tick(now, self.plant_time), out)
        self._cut_if_disabled()
        return out

    def _periods_due(self, now: float, backlog: int = 0) -> int:
        """Real time: plant periods whose end has passed on the firmware clock but not been run
        (at most MAX_CATCH_UP, or one per queued command and this one: a paced backlog)."""
        if self._t0 is None:
            self._t0 = now - self.plant_time
        due = int((now - self._t0) / self.period) - self.cycle
        cap = max(MAX_CATCH_UP, backlog + 1)
        if due > cap:
            self.counters["late_periods"] += due - cap
            self._t0 += (due - cap) * self.period
            due = cap
        return due

    def _advance(self, periods: int, now: float, out: list[Outgoing]) -> None:
        """Run ``periods`` plant periods, each at the wall time it ended (never after ``now``): the
        firmware checks its watchdog every period, so a period it owed from before a command
        arrived must not be checked as if it ended after the stall."""
        for _ in range(periods):
            t = min(now, self._t0 + (self.cycle + 1) * self.period)
            self._begin_cycle(t, out)
            self._step(t, out)
            out.extend(self.faults.release(self.cycle))

    def _pace(self, now: float, queued_after: int, out: list[Outgoing]) -> None:
        """Real time, before a VOLTAGE_CMD: run the periods that ended before it arrived.

        The firmware on its microcontroller samples the encoders when each command arrives, one
        period apart. An emulator process that the host descheduled finds several commands
        queued and several periods due at once; answering them all with one sample would show
        the controller a jump of several periods of motion between two samples 1 ms apart. So
        the periods due are shared out: all but ``queued_after`` of them run before this
        command, and each command behind it gets one more (its sample one period later).
        """
        due = self._periods_due(now, queued_after)
        if due > queued_after:
            self._advance(due - queued_after, now, out)
        if queued_after and due:
            self.counters["paced_commands"] += 1

    def next_deadline(self, now: float) -> float:
        """Real time: the host time of the next plant period (lock-step: now + one period)."""
        if self.clock == REALTIME and self._t0 is not None:
            return self._t0 + (self.cycle + 1) * self.period + self.host_clock.removed
        return now + self.period

    def power_off(self) -> None:
        """The emulator stops: amplifiers off (0 V), the firmware DISABLED."""
        self.firmware.power_off()
        self._cut_if_disabled()

    def inject(self, spec: FaultSpec, name: str | None = None) -> dict:
        """Schedule a fault now (or at its at_cycle / at_time if later)."""
        return self.faults.schedule(spec, self.cycle, name).describe()

    def clear_injections(self) -> list[Outgoing]:
        """End every fault; held (delayed) frames go out now."""
        return [(SEND, f) for f in self.faults.clear()]

    # --- one plant cycle -------------------------------------------------------------------------
    def _cut_if_disabled(self) -> None:
        """The amplifiers output 0 V at once whenever the firmware is not ENABLED."""
        if self.firmware.state != _ENABLED and (self._applied.any() or self._target.any()
                                                or self._delay_line.any()):
            self._target[:] = 0.0
            self._applied[:] = 0.0
            self._delay_line[:] = 0.0

    def _begin_cycle(self, now: float, out: list[Outgoing]) -> None:
        for f in self.faults.begin_cycle(self.cycle, self.reading):
            if f.spec.kind == "bus_off":
                out.append((BUS_OFF, None))
                self._emit_messages(self.firmware.latch(Fault.BUS, "CAN bus-off (injected)", now), out)

    def _step(self, now: float, out: list[Outgoing]) -> None:
        fw = self.firmware
        self._cut_if_disabled()
        # the delay line is a ring of latency + 1 rows: write this cycle's target, apply the
        # one written `latency` cycles ago
        line = self._delay_line
        rows = self.latency + 1
        k = self.cycle % rows
        line[k] = self._target
        mask = self.plant.step(line[(k - self.latency) % rows])
        self._applied[:] = self.plant.u_applied
        limited = self.voltage_limited
        for i in range(4):
            limited[i] = bool(mask >> i & 1)
        detected = self._sample()
        bus_off = self.faults.bus_off
        if detected or bus_off or fw.active_causes:
            causes = (Fault.ENCODER if detected else Fault.NONE) | (Fault.BUS if bus_off else Fault.NONE)
            if detected and not fw.faults & Fault.ENCODER:
                axes = [i for i, bad in enumerate(self.encoder_fault) if bad]
                self._emit_messages(fw.latch(Fault.ENCODER, f"encoder reading invalid on axis {axes}", now), out)
            fw.active_causes = causes
        self._emit_messages(fw.tick(now, self.plant_time), out)
        silent = self.faults.silent
        if self._was_silent and not silent:
            self._emit_messages([fw.status()], out)  # back on the line: say what happened
        self._was_silent = silent

    def _sample(self) -> bool:
        self.reading = self.encoders.read(self.plant.encoder_view)
        self.encoder_fault = [False] * 4
        return self.faults.apply_to_reading(self.reading, self.encoder_fault)

    def _emit_messages(self, messages, out: list[Outgoing]) -> None:
        for m in messages:
            items = self.faults.take_out(encode(m), self.cycle)
            self.counters["tx_frames"] += len(items)
            out.extend(items)

    # --- status ----------------------------------------------------------------------------------
    def status(self, now: float) -> dict:
        """A snapshot at host time ``now`` (firmware times in it are on the firmware clock)."""
        fw = self.firmware
        now = self.host_clock.now(now)
        age = fw.watchdog_age(now)
        return {
            "clock": self.clock,
            "state": DeviceState(fw.state).name,
            "faults": [{"code": name, "reason": fw.fault_reasons.get(name, "")}
                       for name in (f.name for f in Fault if f.value and fw.faults & f and f.name)],
            "fault_bits": int(fw.faults),
            "watchdog_tripped": fw.watchdog_tripped,
            "watchdog": {"timeout_s": fw.watchdog_timeout, "armed": fw.enabled,
                         "since_last_feed_s": age, "last_feed_s": fw.last_feed,
                         "tripped_at_s": fw.trip_time, "tripped_after_feed_s": fw.trip_age,
                         "check_before_trip_s": fw.trip_previous_check},
            "applied_voltage_V": self._applied.tolist(),
            "commanded_voltage_V": self._target.tolist(),
            "q": self.plant.q.tolist(),
            "qd": self.plant.qd.tolist(),
            "extension_m": self.plant.extensions().tolist(),
            "wrist_m": self.plant.wrist_output()[:3].tolist(),
            "encoder_reading": list(self.reading),
            "encoder_fault": list(self.encoder_fault),
            "cycles": self.cycle,
            "plant_time_s": self.plant_time,
            "version_ok": fw.version_ok,
            "last_voltage_seq": fw.last_voltage_seq,
            "counters": {**self.counters, **fw.counters, **{"seq_" + k: v for k, v in fw.tracker.counters.items()},
                         **{"fault_" + k: v for k, v in self.faults.counters.items()}},
            "injections": self.faults.active(),
            "host_gaps": self.host_clock.status(),
        }
