"""The device end of a pseudo-terminal: the master side, raw and non-blocking.

Used by :class:`PtyLink` (serial protocol) and :class:`SlcanPtyAdapter` (an slcan adapter):
the peer opens ``slave_path`` like any serial device. The slave is put in raw mode at once
(no echo, no line editing) and kept open here, so the master never sees a hang-up while the
peer reconnects. Writes that the pty cannot take yet wait in a bounded buffer.
"""

from __future__ import annotations

import os
import select
import tty

OUT_BUFFER_LIMIT = 1 << 16  # bytes waiting for a peer that does not read


class PtyEnd:
    """Byte I/O on a new pty master. No framing, no math."""

    def __init__(self) -> None:
        master, slave = os.openpty()
        try:
            tty.setraw(slave)
            os.set_blocking(master, False)
            self.slave_path = os.ttyname(slave)
        except OSError:
            os.close(master)
            os.close(slave)
            raise
        self._master = master
        self._slave = slave
        self._out = bytearray()

    def fileno(self) -> int:
        return self._master

    def close(self) -> None:
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    def read(self, timeout: float | None) -> bytes:
        """Bytes available within ``timeout`` (b"" if none). Also pushes pending output."""
        if self._out:
            self.flush()
        ready, _, _ = select.select([self._master], [], [], timeout)
        if not ready:
            return b""
        try:
            return os.read(self._master, 4096)
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> bool:
        """Queue ``data`` and push what the pty takes. False if the peer has stopped reading
        and the buffer limit is reached (then nothing of ``data`` is queued)."""
        if len(self._out) + len(data) > OUT_BUFFER_LIMIT:
            self.flush()
            if len(self._out) + len(data) > OUT_BUFFER_LIMIT:
                return False
        self._out += data
        self.flush()
        return True

    def flush(self) -> None:
        while self._out:
            try:
                n = os.write(self._master, self._out)
            except BlockingIOError:
                return
            del self._out[:n]

    @property
    def pending_output(self) -> int:
        return len(self._out)
