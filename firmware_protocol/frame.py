"""The project's own frame type: one classic-CAN data frame, standard (11-bit) id.

Both transports carry exactly this: the CAN link maps it to a ``can.Message`` at its edge, the
serial link wraps it in a COBS + CRC frame (see ``framing.py``). Nothing else in the code base
sees a ``can.Message`` or raw serial bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import FrameError

MAX_CAN_ID = 0x7FF  # 11-bit standard identifier
MAX_DATA_LENGTH = 8  # classic CAN


@dataclass(frozen=True, slots=True)
class Frame:
    """One frame: ``can_id`` (0..0x7FF) and ``data`` (0..8 bytes)."""

    can_id: int
    data: bytes = b""

    def __post_init__(self) -> None:
        if type(self.can_id) is not int or not 0 <= self.can_id <= MAX_CAN_ID:
            raise FrameError(f"Frame.can_id: must be an int in 0..0x7ff ({self.can_id!r})")
        if type(self.data) is not bytes:
            if not isinstance(self.data, (bytearray, memoryview)):
                raise FrameError(f"Frame.data: must be bytes ({type(self.data).__name__})")
            object.__setattr__(self, "data", bytes(self.data))
        if len(self.data) > MAX_DATA_LENGTH:
            raise FrameError(f"Frame.data: at most 8 bytes, got {len(self.data)}")

    def __repr__(self) -> str:
        return f"Frame(0x{self.can_id:03x}, {self.data.hex(' ') or '-'})"
