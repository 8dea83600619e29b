"""The wire protocol's typed error tree.

``firmware_protocol`` is shared by the controller (cpmctl) and the firmware twin (the emulator),
so it does not import cpmctl and has its own base class. Every error a bad frame, a bad byte
stream or a bad message value can cause is a :class:`ProtocolError`, a ``ValueError``::

    ProtocolError(ValueError)
     +-- FrameError            a frame that cannot exist: CAN id > 0x7FF, more than 8 data bytes
     +-- UnknownMessageError   a CAN id that is not in the message table
     +-- LengthError           a data length (DLC) that is not the message's length
     +-- FieldValueError       a field value that is not allowed (enum, counter, range, type)
     |    +-- SaturationError  strict encode only: a physical value out of range or not finite
     +-- FramingError          a serial frame: bad COBS, bad CRC, too short or too long
     +-- VersionMismatchError  the peer speaks another protocol major version

Messages name the message, the field and the bad value, for example
``VoltageCommand.u[2]: not finite (nan)`` or ``CAN id 0x7a3: unknown message``.
"""

from __future__ import annotations


class ProtocolError(ValueError):
    """Base class of every wire-protocol error."""


class FrameError(ProtocolError):
    """A frame that classic CAN cannot carry (id or length out of range)."""


class UnknownMessageError(ProtocolError):
    """A frame whose CAN id is not a message of this protocol."""

    def __init__(self, can_id: int):
        self.can_id = can_id
        super().__init__(f"CAN id 0x{can_id:03x}: unknown message")


class LengthError(ProtocolError):
    """A frame whose data length is not the length its message requires."""

    def __init__(self, message: str, can_id: int, expected: int, got: int):
        self.message = message
        self.can_id = can_id
        self.expected = expected
        self.got = got
        super().__init__(
            f"{message} (CAN id 0x{can_id:03x}): data length must be {expected} bytes, got {got}"
        )


class FieldValueError(ProtocolError):
    """A message field holds a value the protocol does not allow.

    ``where`` is ``Message.field`` or ``Message.field[index]``; ``value`` is the offending value.
    """

    def __init__(self, where: str, value: object, rule: str):
        self.where = where
        self.value = value
        self.rule = rule
        super().__init__(f"{where}: {rule} ({value!r})")


class SaturationError(FieldValueError):
    """Strict encoding refused a physical value that the default encode would saturate."""


class FramingError(ProtocolError):
    """A serial frame is damaged: bad COBS code, CRC mismatch, too short or too long."""

    def __init__(self, kind: str, detail: str):
        self.kind = kind
        super().__init__(f"serial frame: {kind}: {detail}")


class VersionMismatchError(ProtocolError):
    """The peer's protocol major version differs from ours; the link must not be used."""

    def __init__(self, ours: tuple[int, int], theirs: tuple[int, int], peer: str = "firmware"):
        self.ours = ours
        self.theirs = theirs
        super().__init__(
            f"protocol version mismatch: {peer} speaks {theirs[0]}.{theirs[1]}, "
            f"this side speaks {ours[0]}.{ours[1]} (major versions must be equal)"
        )
