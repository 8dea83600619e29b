"""Identifiers and enumerations of the CPM firmware protocol (see SPEC.md).

CAN ids are 11-bit standard ids. A lower id wins arbitration, so the safety commands come first,
then the 1 kHz cycle, then the slow traffic.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag


class MsgId(IntEnum):
    """CAN id of every message (SPEC.md, "Messages")."""

    DEVICE_CMD = 0x010  # host -> fw: ENABLE / DISABLE / CLEAR_FAULT / ESTOP
    STATUS = 0x020  # fw -> host: state, faults, counters (10 Hz, on change, on request)
    VOLTAGE_CMD = 0x100  # host -> fw: the 1 kHz cycle: seq + u_0..u_3; feeds the watchdog
    ENCODER_A = 0x110  # fw -> host: seq, status, waist motor angle, shoulder extension d_2
    ENCODER_B = 0x111  # fw -> host: seq, status, elbow extension d_3, wrist extension d_4
    WATCHDOG_CONFIG = 0x200  # host -> fw: watchdog timeout
    STATUS_REQUEST = 0x300  # host -> fw: ask for a STATUS now
    HEARTBEAT = 0x310  # host -> fw: host liveness (does NOT feed the watchdog)
    VERSION_REQUEST = 0x400  # host -> fw: host protocol version; asks for VERSION_ANSWER
    VERSION_ANSWER = 0x401  # fw -> host: firmware protocol version and build


class DeviceState(IntEnum):
    """Firmware state machine (SPEC.md, "State machine")."""

    DISABLED = 0  # amplifiers off (0 V); power-up state
    ENABLED = 1  # voltage commands are applied; the watchdog is armed
    FAULT = 2  # 0 V; a fault is latched until CLEAR_FAULT


class Fault(IntFlag):
    """Latched fault bits of STATUS.faults (SPEC.md, "Faults"). Unknown bits are kept."""

    NONE = 0
    WATCHDOG = 1 << 0  # no accepted VOLTAGE_CMD within the watchdog timeout while ENABLED
    OVERVOLTAGE = 1 << 1  # supply voltage above the amplifier limit
    UNDERVOLTAGE = 1 << 2  # supply voltage below the amplifier minimum
    OVERCURRENT = 1 << 3  # an amplifier tripped its current limit
    OVERTEMPERATURE = 1 << 4  # amplifier or motor temperature limit
    ENCODER = 1 << 5  # an encoder reading is invalid (disconnected, count error)
    BUS = 1 << 6  # the firmware's own link failed (CAN bus-off, receive overrun)
    ESTOP = 1 << 7  # emergency stop: the e-stop input, or a DEVICE_CMD ESTOP
    LIMIT = 1 << 8  # an axis reached a hard limit (end-of-stroke switch)
    INTERNAL = 1 << 9  # firmware self-check failed


class CommandCode(IntEnum):
    """DEVICE_CMD.command."""

    ENABLE = 1
    DISABLE = 2
    CLEAR_FAULT = 3
    ESTOP = 4


class CommandResult(IntEnum):
    """STATUS.cmd_result: the outcome of the last DEVICE_CMD or WATCHDOG_CONFIG."""

    OK = 0
    REFUSED_FAULT_LATCHED = 1  # ENABLE while in FAULT: send CLEAR_FAULT first
    REFUSED_VERSION = 2  # ENABLE before a VERSION_REQUEST with our major version
    REFUSED_CAUSE_PERSISTS = 3  # CLEAR_FAULT while a fault's cause is still present
    REFUSED_STATE = 4  # WATCHDOG_CONFIG while ENABLED
    REFUSED_RANGE = 5  # a parameter outside its allowed range
    REFUSED_UNKNOWN = 6  # a frame with a valid id that the firmware could not decode
