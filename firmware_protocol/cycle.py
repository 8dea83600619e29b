"""One control cycle's encoder reply: split into ENCODER_A + ENCODER_B and joined again.

The firmware answers VOLTAGE_CMD seq k with ENCODER_A and ENCODER_B, both carrying seq k.
:class:`CycleAssembler` (host side) joins the halves and detects half-received, duplicate and
stale cycles by sequence number: newest wins. Pure, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

from .enums import DeviceState
from .messages import SEQ_BITS, EncoderA, EncoderB
from .sequence import is_newer, seq_distance

_NO4 = (False, False, False, False)


@dataclass(frozen=True, slots=True)
class EncoderCycle:
    """A complete encoder sample of one cycle."""

    seq: int
    state: DeviceState
    # (waist motor-shaft angle [rad], d_2 [m], d_3 [m], d_4 [m]): axes 0..3
    position: tuple[float, float, float, float]
    encoder_fault: tuple[bool, bool, bool, bool] = _NO4
    voltage_limited: tuple[bool, bool, bool, bool] = _NO4


def encoder_messages(
    seq: int,
    state: DeviceState,
    position,
    encoder_fault=_NO4,
    voltage_limited=_NO4,
) -> tuple[EncoderA, EncoderB]:
    """The two frames' messages of one cycle (firmware side)."""
    p0, p1, p2, p3 = position
    f0, f1, f2, f3 = encoder_fault
    v0, v1, v2, v3 = voltage_limited
    return (
        EncoderA(seq, state, p0, p1, bool(f0), bool(f1), bool(v0), bool(v1)),
        EncoderB(seq, state, p2, p3, bool(f2), bool(f3), bool(v2), bool(v3)),
    )


def _joint_state(a: DeviceState, b: DeviceState) -> DeviceState:
    # The two halves are sampled together, so they agree; if not, report the safer state.
    if DeviceState.FAULT in (a, b):
        return DeviceState.FAULT
    if DeviceState.DISABLED in (a, b):
        return DeviceState.DISABLED
    return DeviceState.ENABLED


class CycleAssembler:
    """Join ENCODER_A and ENCODER_B of the same seq into an :class:`EncoderCycle`.

    ``feed(msg)`` returns the cycle when its second half arrives, else ``None``. Counters:
    ``complete``; ``incomplete`` (a newer seq arrived before both halves of a cycle);
    ``lost`` (sequence numbers skipped entirely); ``duplicate`` (a half received twice);
    ``stale`` (a half older than the cycle being assembled); ``state_mismatch``.
    """

    __slots__ = ("counters", "_seq", "_a", "_b", "_done")

    def __init__(self) -> None:
        self.counters = {"complete": 0, "incomplete": 0, "lost": 0, "duplicate": 0, "stale": 0,
                         "state_mismatch": 0}
        self.reset()

    def reset(self) -> None:
        self._seq: int | None = None
        self._a: EncoderA | None = None
        self._b: EncoderB | None = None
        self._done = False

    @property
    def newest_seq(self) -> int | None:
        return self._seq

    def feed(self, msg: EncoderA | EncoderB) -> EncoderCycle | None:
        c = self.counters
        s = msg.seq
        if self._seq is None or is_newer(s, self._seq):
            if self._seq is not None:
                if not self._done:
                    c["incomplete"] += 1
                c["lost"] += seq_distance(s, self._seq, SEQ_BITS) - 1
            self._seq, self._a, self._b, self._done = s, None, None, False
        elif s != self._seq:
            c["stale"] += 1
            return None
        if isinstance(msg, EncoderA):
            if self._done or self._a is not None:
                c["duplicate"] += 1
                return None
            self._a = msg
        else:
            if self._done or self._b is not None:
                c["duplicate"] += 1
                return None
            self._b = msg
        a, b = self._a, self._b
        if a is None or b is None:
            return None
        self._done = True
        c["complete"] += 1
        if a.state != b.state:
            c["state_mismatch"] += 1
        return EncoderCycle(
            s,
            _joint_state(a.state, b.state),
            (a.waist_motor_angle, a.shoulder_extension, b.elbow_extension, b.wrist_extension),
            (a.waist_encoder_fault, a.shoulder_encoder_fault, b.elbow_encoder_fault,
             b.wrist_encoder_fault),
            (a.waist_voltage_limited, a.shoulder_voltage_limited, b.elbow_voltage_limited,
             b.wrist_voltage_limited),
        )
