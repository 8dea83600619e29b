"""Typed messages and THE message table: ids, fields, bit layout, scale, unit and range.

This table is the protocol's single source of truth. The codec (``codec.py``) encodes and
decodes from it, ``dbc.py`` generates ``cpm.dbc`` from it, and SPEC.md describes it (a test
checks that the committed DBC equals the generated text).

Axes: 0 waist, 1 shoulder, 2 elbow, 3 wrist. The waist reports its MOTOR-shaft angle (the
controller divides by the worm ratio r_1, a model parameter); the linear axes report the
actuator extension d_i of the paper's (13)-(14). u_i are the motor voltages of (13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .enums import CommandCode, CommandResult, DeviceState, Fault, MsgId
from .schema import MessageSpec, Signal, array, scalar
from .version import PROTOCOL_MAJOR, PROTOCOL_MINOR

# --- fixed-point scales (SI units per LSB); one definition each ------------------------------
VOLTAGE_LSB = 0.004  # V per LSB; signed 14 bit -> -32.768 .. +32.764 V
MOTOR_ANGLE_LSB = 2.0 * math.pi / 65536.0  # rad per LSB (2^16 per motor turn); signed 24 bit
EXTENSION_LSB = 0.25e-6  # m per LSB (0.25 um); signed 24 bit -> +-2.097 m
WATCHDOG_LSB = 0.001  # s per LSB
WATCHDOG_MIN_RAW = 2  # 2 ms: two 1 kHz cycles
WATCHDOG_MAX_RAW = 1000  # 1 s
WATCHDOG_DEFAULT = 0.050  # s, the firmware's power-up timeout
SEQ_BITS = 8  # cycle sequence numbers are mod 2^8
SEQ_MODULO = 1 << SEQ_BITS
AXIS_NAMES = ("waist", "shoulder", "elbow", "wrist")


# --- typed messages ---------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class VoltageCommand:
    """Host -> fw, every cycle. ``u``: motor voltages u_0..u_3 [V]. Also the cycle handshake."""

    seq: int  # cycle sequence number, 0..255, +1 per cycle (mod 256)
    u: tuple[float, float, float, float]  # V, axes 0..3


@dataclass(frozen=True, slots=True)
class EncoderA:
    """Fw -> host, first half of a cycle's encoder reply (axes 0 and 1)."""

    seq: int  # the VOLTAGE_CMD seq this reply answers
    state: DeviceState
    waist_motor_angle: float  # rad, waist motor shaft (joint angle q_1 = angle / r_1)
    shoulder_extension: float  # m, actuator extension d_2
    waist_encoder_fault: bool = False
    shoulder_encoder_fault: bool = False
    waist_voltage_limited: bool = False  # fw clamped this axis' applied voltage
    shoulder_voltage_limited: bool = False


@dataclass(frozen=True, slots=True)
class EncoderB:
    """Fw -> host, second half of a cycle's encoder reply (axes 2 and 3)."""

    seq: int
    state: DeviceState
    elbow_extension: float  # m, d_3
    wrist_extension: float  # m, d_4
    elbow_encoder_fault: bool = False
    wrist_encoder_fault: bool = False
    elbow_voltage_limited: bool = False
    wrist_voltage_limited: bool = False


@dataclass(frozen=True, slots=True)
class Status:
    """Fw -> host at 10 Hz, on every state change, after every command and on request."""

    state: DeviceState
    faults: Fault  # latched fault bits
    version_ok: bool = False  # a VERSION_REQUEST with our major was received
    last_voltage_seq: int = 0  # seq of the newest accepted VOLTAGE_CMD
    cmd_result: CommandResult = CommandResult.OK  # outcome of the last DEVICE_CMD/WATCHDOG_CONFIG
    cmd_counter: int = 0  # DEVICE_CMD + WATCHDOG_CONFIG frames processed, mod 16
    stale_cmd_count: int = 0  # VOLTAGE_CMDs dropped as stale or duplicate, mod 256
    rx_error_count: int = 0  # frames the fw could not decode (unknown id, length, value), mod 256
    heartbeat_counter: int = 0  # counter of the last HEARTBEAT received


@dataclass(frozen=True, slots=True)
class DeviceCommand:
    """Host -> fw: a state-machine command."""

    command: CommandCode


@dataclass(frozen=True, slots=True)
class WatchdogConfig:
    """Host -> fw: the watchdog timeout [s], 0.002 .. 1.0 in 1 ms steps. Refused while ENABLED."""

    timeout: float


@dataclass(frozen=True, slots=True)
class StatusRequest:
    """Host -> fw: send a STATUS now. Does not feed the watchdog."""


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Host -> fw at 10 Hz: host liveness, echoed in STATUS. Does not feed the watchdog."""

    counter: int  # 0..255, +1 per heartbeat


@dataclass(frozen=True, slots=True)
class VersionRequest:
    """Host -> fw: the host's protocol version; the fw answers VERSION_ANSWER."""

    protocol_major: int = PROTOCOL_MAJOR
    protocol_minor: int = PROTOCOL_MINOR


@dataclass(frozen=True, slots=True)
class VersionAnswer:
    """Fw -> host: the firmware's protocol version and build number."""

    protocol_major: int
    protocol_minor: int
    firmware_build: int = 0


Message = (
    VoltageCommand | EncoderA | EncoderB | Status | DeviceCommand | WatchdogConfig
    | StatusRequest | Heartbeat | VersionRequest | VersionAnswer
)


# --- the table --------------------------------------------------------------------------------
def _u8(name: str, start: int, comment: str = "") -> Signal:
    return Signal(name, start, 8, comment=comment)


def _bit(name: str, start: int, comment: str) -> Signal:
    return Signal(name, start, 1, kind="bool", comment=comment)


def _state(start: int) -> Signal:
    return Signal("state", start, 2, kind="enum", enum=DeviceState, comment="device state")


def _encoder_fields(axes: tuple[int, int]) -> tuple:
    first, second = (AXIS_NAMES[a] for a in axes)
    fields = [
        scalar("seq", _u8("seq", 0, "seq of the VOLTAGE_CMD this cycle answers")),
        scalar("state", _state(8)),
        scalar(f"{first}_encoder_fault", _bit(f"{first}_encoder_fault", 10, "reading invalid")),
        scalar(f"{second}_encoder_fault", _bit(f"{second}_encoder_fault", 11, "reading invalid")),
        scalar(f"{first}_voltage_limited", _bit(f"{first}_voltage_limited", 12, "fw clamped u")),
        scalar(f"{second}_voltage_limited", _bit(f"{second}_voltage_limited", 13, "fw clamped u")),
    ]
    for axis, start in zip(axes, (16, 40), strict=True):
        name = AXIS_NAMES[axis]
        if axis == 0:
            sig = Signal("waist_motor_angle", start, 24, "physical", True, MOTOR_ANGLE_LSB, "rad",
                         comment="waist motor-shaft angle (q_1 * r_1)")
        else:
            sig = Signal(f"{name}_extension", start, 24, "physical", True, EXTENSION_LSB, "m",
                         comment=f"actuator extension d_{axis + 1}")
        fields.append(scalar(sig.name, sig))
    return tuple(fields)


TABLE: tuple[MessageSpec, ...] = (
    MessageSpec(
        MsgId.DEVICE_CMD, DeviceCommand, 1, "CPM_HOST", "on demand",
        "State-machine command; the fw answers with a STATUS.",
        (scalar("command", Signal("command", 0, 8, kind="enum", enum=CommandCode)),),
    ),
    MessageSpec(
        MsgId.STATUS, Status, 8, "CPM_FW", "10 Hz, on state change, after each command, on request",
        "Device state, latched faults and counters.",
        (
            scalar("state", _state(0)),
            scalar("version_ok", _bit("version_ok", 2, "host major version checked and equal")),
            scalar("faults", Signal("faults", 8, 16, kind="flags", enum=Fault,
                                    comment="latched fault bits")),
            scalar("last_voltage_seq", _u8("last_voltage_seq", 24, "newest accepted seq")),
            scalar("cmd_result", Signal("cmd_result", 32, 4, kind="enum", enum=CommandResult,
                                        comment="outcome of the last command")),
            scalar("cmd_counter", Signal("cmd_counter", 36, 4, comment="commands processed mod 16")),
            scalar("stale_cmd_count", _u8("stale_cmd_count", 40, "stale VOLTAGE_CMDs mod 256")),
            scalar("rx_error_count", _u8("rx_error_count", 48, "undecodable frames mod 256")),
            scalar("heartbeat_counter", _u8("heartbeat_counter", 56, "last HEARTBEAT counter")),
        ),
        cycle_time_ms=100,
    ),
    MessageSpec(
        MsgId.VOLTAGE_CMD, VoltageCommand, 8, "CPM_HOST", "every cycle (1 kHz)",
        "Motor voltages u_0..u_3; the cycle handshake; the only message feeding the watchdog.",
        (
            scalar("seq", _u8("seq", 0, "cycle sequence number mod 256")),
            array("u", [Signal(f"u_{i}", 8 + 14 * i, 14, "physical", True, VOLTAGE_LSB, "V",
                               comment=f"{AXIS_NAMES[i]} motor voltage") for i in range(4)]),
        ),
        cycle_time_ms=1,
    ),
    MessageSpec(
        MsgId.ENCODER_A, EncoderA, 8, "CPM_FW", "one per accepted VOLTAGE_CMD",
        "Encoder reply, axes 0 (waist) and 1 (shoulder).", _encoder_fields((0, 1)), cycle_time_ms=1,
    ),
    MessageSpec(
        MsgId.ENCODER_B, EncoderB, 8, "CPM_FW", "one per accepted VOLTAGE_CMD",
        "Encoder reply, axes 2 (elbow) and 3 (wrist).", _encoder_fields((2, 3)), cycle_time_ms=1,
    ),
    MessageSpec(
        MsgId.WATCHDOG_CONFIG, WatchdogConfig, 2, "CPM_HOST", "on demand, while not ENABLED",
        "Watchdog timeout; the fw answers with a STATUS.",
        (scalar("timeout", Signal("timeout", 0, 16, "physical", False, WATCHDOG_LSB, "s",
                                  WATCHDOG_MIN_RAW, WATCHDOG_MAX_RAW, comment="watchdog timeout")),),
    ),
    MessageSpec(
        MsgId.STATUS_REQUEST, StatusRequest, 0, "CPM_HOST", "on demand",
        "Ask for a STATUS now; does not feed the watchdog.", (),
    ),
    MessageSpec(
        MsgId.HEARTBEAT, Heartbeat, 1, "CPM_HOST", "10 Hz",
        "Host liveness, echoed in STATUS; does not feed the watchdog.",
        (scalar("counter", _u8("counter", 0, "+1 per heartbeat mod 256")),),
        cycle_time_ms=100,
    ),
    MessageSpec(
        MsgId.VERSION_REQUEST, VersionRequest, 2, "CPM_HOST", "at start-up",
        "The host's protocol version; the fw answers VERSION_ANSWER.",
        (
            scalar("protocol_major", _u8("protocol_major", 0)),
            scalar("protocol_minor", _u8("protocol_minor", 8)),
        ),
    ),
    MessageSpec(
        MsgId.VERSION_ANSWER, VersionAnswer, 4, "CPM_FW", "in reply to VERSION_REQUEST",
        "The firmware's protocol version and build number.",
        (
            scalar("protocol_major", _u8("protocol_major", 0)),
            scalar("protocol_minor", _u8("protocol_minor", 8)),
            scalar("firmware_build", Signal("firmware_build", 16, 16)),
        ),
    ),
)

SPEC_BY_ID: dict[int, MessageSpec] = {spec.can_id: spec for spec in TABLE}
SPEC_BY_CLASS: dict[type, MessageSpec] = {spec.cls: spec for spec in TABLE}
