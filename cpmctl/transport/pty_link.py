"""PtyLink: the device end of a serial link on a new pseudo-terminal.

The emulator (or a test) opens a ``PtyLink``; the controller opens
``SerialLink(link.slave_path)``. Same framing as a real UART.
"""

from __future__ import annotations

from .framed_stream import FramedStreamLink
from .pty_end import PtyDeviceEnd, PtyEnd


class PtyLink(PtyDeviceEnd, FramedStreamLink):
    """Frames over the master side of a pty. ``slave_path`` is valid once open.
    ``write_timeout``: how long a send may wait for a peer that does not read."""

    def __init__(self, write_timeout: float = 0.05) -> None:
        super().__init__("pty:(not open)")
        self.write_timeout = write_timeout
        self._pty: PtyEnd | None = None
        self.slave_path: str | None = None

    def _open_impl(self) -> None:
        self._open_pty("pty")
        self._reset_stream()

    def _write_bytes(self, data: bytes) -> None:
        self._write_pty(data)
