"""The CPM firmware wire protocol, shared by the controller (cpmctl) and the firmware twin.

Pure: turns messages into frames and bytes and back; no I/O, and no import of cpmctl.
The human-readable definition is SPEC.md; the single source of truth is the table in
``messages.py``; ``cpm.dbc`` is generated from it.
"""

from .codec import CountingDecoder, Saturation, decode, decode_signals, encode, encode_checked
from .cycle import CycleAssembler, EncoderCycle, encoder_messages
from .enums import CommandCode, CommandResult, DeviceState, Fault, MsgId
from .errors import (
    FieldValueError,
    FrameError,
    FramingError,
    LengthError,
    ProtocolError,
    SaturationError,
    UnknownMessageError,
    VersionMismatchError,
)
from .frame import Frame
from .framing import StreamDecoder, decode_serial_frame, encode_serial_frame
from .messages import (
    EXTENSION_LSB,
    MOTOR_ANGLE_LSB,
    SEQ_MODULO,
    TABLE,
    VOLTAGE_LSB,
    WATCHDOG_DEFAULT,
    DeviceCommand,
    EncoderA,
    EncoderB,
    Heartbeat,
    Message,
    Status,
    StatusRequest,
    VersionAnswer,
    VersionRequest,
    VoltageCommand,
    WatchdogConfig,
)
from .sequence import SequenceTracker, is_newer, next_seq
from .version import PROTOCOL_MAJOR, PROTOCOL_MINOR, PROTOCOL_VERSION, check_compatible

__all__ = [
    "CommandCode", "CommandResult", "CountingDecoder", "CycleAssembler", "DeviceCommand",
    "DeviceState", "EXTENSION_LSB", "EncoderA", "EncoderB", "EncoderCycle", "Fault",
    "FieldValueError", "Frame", "FrameError", "FramingError", "Heartbeat", "LengthError",
    "MOTOR_ANGLE_LSB", "Message", "MsgId", "PROTOCOL_MAJOR", "PROTOCOL_MINOR", "PROTOCOL_VERSION",
    "ProtocolError", "SEQ_MODULO", "Saturation", "SaturationError", "SequenceTracker", "Status",
    "StatusRequest", "StreamDecoder", "TABLE", "UnknownMessageError", "VOLTAGE_LSB",
    "VersionAnswer", "VersionMismatchError", "VersionRequest", "VoltageCommand",
    "WATCHDOG_DEFAULT", "WatchdogConfig", "check_compatible", "decode", "decode_serial_frame",
    "decode_signals", "encode", "encode_checked", "encode_serial_frame", "encoder_messages",
    "is_newer", "next_seq",
]
