"""Fault injection: scripted from the scenario's ``faults:`` or injected at run time (status socket).

Each fault starts at a plant cycle (``at_cycle``, or ``at_time`` / control period) and affects
either a number of frames or a number of cycles (``count``)::

    drop            out: the next `count` encoder frames are not sent (the host sees cycles
                    incomplete / lost); in: the next `count` VOLTAGE_CMDs are lost on the way
                    (no reply; STATUS.last_voltage_seq lags; the watchdog starves)
    delay           the next `count` encoder frames are held `delay_periods` cycles and then
                    sent after newer ones (the host sees them stale)
    corrupt         out: the next `count` encoder frames are damaged on the wire (serial: CRC
                    error; slcan: a malformed line; CAN: an error frame instead of the frame);
                    in: the next `count` VOLTAGE_CMDs arrive damaged (STATUS.rx_error_count)
    freeze_encoder  axis `axis` reads its value at the onset for `count` cycles
    jump_encoder    axis `axis` reads `amount` more for `count` cycles
                    (both, when `detected`: the axis' encoder_fault bit is set and the firmware
                    latches ENCODER while the fault lasts)
    silent          cable pull for `count` cycles: nothing goes out, every received frame is ignored
    bus_off         like silent, and the firmware latches BUS; a CAN host also gets a bus-off
                    error frame at the onset

Frame-level faults act on the 1 kHz cycle traffic only (encoder frames out, VOLTAGE_CMDs in), so
runs stay deterministic whatever the wall-clock STATUS timing. Pure logic: the device and the
transport adapters (:mod:`cpmctl.emulator.outlets`) act on what it decides.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from cpmctl.config.emulator import FaultSpec
from firmware_protocol import Frame, MsgId

# what to do with an outgoing frame
SEND = "send"
CORRUPT = "corrupt"
BUS_OFF = "bus_off"  # no frame: signal bus-off where the transport can
Outgoing = tuple[str, Frame | None]

_ENCODER_IDS = (MsgId.ENCODER_A, MsgId.ENCODER_B)
_FRAME_KINDS = ("drop", "delay", "corrupt")
_SENSOR_KINDS = ("freeze_encoder", "jump_encoder")


@dataclass
class ActiveFault:
    name: str
    spec: FaultSpec
    start: int  # plant cycle of onset
    left: int  # frames (frame kinds) or cycles still to go
    on: bool = False
    frozen: float = 0.0  # freeze_encoder: the reading at the onset

    def describe(self) -> dict:
        s = self.spec
        d = {"name": self.name, "kind": s.kind, "start_cycle": self.start, "left": self.left, "active": self.on}
        if s.kind in _FRAME_KINDS:
            d["direction"] = s.direction
        if s.kind in _SENSOR_KINDS:
            d.update(axis=s.axis, detected=s.detected)
        return d


def start_cycle(spec: FaultSpec, period: float, now_cycle: int) -> int:
    """The plant cycle at which ``spec`` begins (a start in the past means: now)."""
    if spec.at_cycle >= 0:
        c = spec.at_cycle
    elif spec.at_time >= 0:
        c = math.ceil(spec.at_time / period - 1e-9)
    else:
        c = now_cycle
    return max(c, now_cycle)


class FaultInjector:
    """The faults scheduled and active, and their effect on frames and encoder readings."""

    def __init__(self, specs: Mapping[str, FaultSpec], period: float):
        self.period = period
        self.faults: list[ActiveFault] = []
        self.counters = {"dropped_out": 0, "dropped_in": 0, "delayed": 0, "corrupted_out": 0,
                         "corrupted_in": 0, "ignored_silent": 0, "blocked_out": 0, "started": 0, "ended": 0}
        self._delayed: list[tuple[int, Frame]] = []
        self._serial = 0
        for name, spec in specs.items():
            self.schedule(spec, 0, name)

    # --- scheduling ------------------------------------------------------------------------------
    def schedule(self, spec: FaultSpec, now_cycle: int, name: str | None = None) -> ActiveFault:
        if name is None:
            self._serial += 1
            name = f"inject-{self._serial}"
        f = ActiveFault(name, spec, start_cycle(spec, self.period, now_cycle), spec.count)
        self.faults.append(f)
        return f

    def clear(self) -> list[Frame]:
        """Forget every fault; returns the delayed frames, which the caller sends now."""
        self.faults.clear()
        held = [f for _, f in sorted(self._delayed, key=lambda x: x[0])]
        self._delayed.clear()
        return held

    def begin_cycle(self, cycle: int, last_reading: list[float]) -> list[ActiveFault]:
        """Start faults due at ``cycle`` and end cycle-based ones that have run out.
        Returns the faults that started (the device reacts to bus_off and detected encoders)."""
        if not self.faults:
            return []
        started = []
        keep = []
        for f in self.faults:
            if not f.on and f.start <= cycle:
                f.on = True
                self.counters["started"] += 1
                if f.spec.kind == "freeze_encoder":
                    f.frozen = float(last_reading[f.spec.axis])
                started.append(f)
            if f.on and f.spec.kind not in _FRAME_KINDS and cycle >= f.start + f.spec.count:
                self.counters["ended"] += 1
                continue
            if f.on and f.left <= 0:
                self.counters["ended"] += 1
                continue
            keep.append(f)
        self.faults = keep
        return started

    def _active(self, kind: str, direction: str | None = None) -> ActiveFault | None:
        if not self.faults:
            return None
        for f in self.faults:
            if f.on and f.spec.kind == kind and (direction is None or f.spec.direction == direction) and f.left > 0:
                return f
        return None

    @property
    def silent(self) -> bool:
        """Nothing in or out: a pulled cable or a bus-off."""
        return self._active("silent") is not None or self._active("bus_off") is not None

    @property
    def bus_off(self) -> bool:
        return self._active("bus_off") is not None

    def active(self) -> list[dict]:
        return [f.describe() for f in self.faults]

    # --- frames ----------------------------------------------------------------------------------
    def take_in(self, frame: Frame) -> str:
        """What happens to a received frame: "pass", "ignore" (silent), "drop" or "corrupt"."""
        if not self.faults:
            return "pass"
        if self.silent:
            self.counters["ignored_silent"] += 1
            return "ignore"
        if frame.can_id != MsgId.VOLTAGE_CMD:
            return "pass"
        for kind, counter in (("drop", "dropped_in"), ("corrupt", "corrupted_in")):
            f = self._active(kind, "in")
            if f is not None:
                f.left -= 1
                self.counters[counter] += 1
                return kind
        return "pass"

    def take_out(self, frame: Frame, cycle: int) -> list[Outgoing]:
        """The outgoing items for ``frame`` sent at ``cycle``."""
        if not self.faults:
            return [(SEND, frame)]
        if self.silent:
            self.counters["blocked_out"] += 1
            return []
        if frame.can_id in _ENCODER_IDS:
            f = self._active("drop", "out")
            if f is not None:
                f.left -= 1
                self.counters["dropped_out"] += 1
                return []
            f = self._active("corrupt", "out")
            if f is not None:
                f.left -= 1
                self.counters["corrupted_out"] += 1
                return [(CORRUPT, frame)]
            f = self._active("delay")
            if f is not None:
                f.left -= 1
                self.counters["delayed"] += 1
                self._delayed.append((cycle + f.spec.delay_periods, frame))
                return []
        return [(SEND, frame)]

    def release(self, cycle: int) -> list[Outgoing]:
        """Delayed frames due at ``cycle`` (sent after the cycle's own frames)."""
        if not self._delayed or self.silent:
            return []
        due = [f for c, f in self._delayed if c <= cycle]
        if due:
            self._delayed = [(c, f) for c, f in self._delayed if c > cycle]
        return [(SEND, f) for f in due]

    # --- encoders --------------------------------------------------------------------------------
    def apply_to_reading(self, reading: list[float], encoder_fault: list[bool]) -> bool:
        """Apply freeze/jump faults to ``reading`` (4 floats) in place and set ``encoder_fault`` bits.
        Returns True if a detected encoder fault is active."""
        if not self.faults:
            return False
        detected = False
        for f in self.faults:
            if not f.on or f.spec.kind not in _SENSOR_KINDS:
                continue
            axis = f.spec.axis
            if f.spec.kind == "freeze_encoder":
                reading[axis] = f.frozen
            else:
                reading[axis] += f.spec.amount
            if f.spec.detected:
                encoder_fault[axis] = True
                detected = True
        return detected
