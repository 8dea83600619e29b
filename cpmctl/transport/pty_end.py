"""The device end of a pseudo-terminal: the master side, raw and non-blocking.

Used by :class:`PtyLink` (serial protocol) and :class:`SlcanPtyAdapter` (an slcan adapter):
the peer opens ``slave_path`` like any serial device. The slave is put in raw mode at once
(no echo, no line editing) and kept open here, so the master never sees a hang-up while the
peer reconnects. Writes wait a bounded time for room; nothing is buffered here.
"""

from __future__ import annotations

import os
import select
import tty

from .errors import LinkClosedError, LinkOpenError
from .nonblocking import write_all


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
        """Bytes available within ``timeout`` (b"" if none)."""
        ready, _, _ = select.select([self._master], [], [], timeout)
        if not ready:
            return b""
        try:
            return os.read(self._master, 4096)
        except BlockingIOError:
            return b""

    def write(self, data: bytes, timeout: float) -> int:
        """Write ``data``, waiting up to ``timeout`` for room. Returns the number of bytes NOT
        written (0: all written): see :func:`~cpmctl.transport.nonblocking.write_all`."""
        return write_all(self._master, data, timeout)


class PtyDeviceEnd:
    """Mixin for the links that ARE the device end of a pty (``self._pty``: a :class:`PtyEnd` or
    None, ``self.write_timeout``): opening it, reading it, closing it, and raw byte injection for
    SIL fault tests."""

    _pty: PtyEnd | None
    write_timeout: float
    slave_path: str | None

    def _open_pty(self, kind: str) -> None:
        """A new pty; the link is named ``kind:slave path``. LinkOpenError if none can be made."""
        try:
            self._pty = PtyEnd()
        except OSError as err:
            raise LinkOpenError(kind, f"openpty failed: {err}") from err
        self.slave_path = self._pty.slave_path
        self.name = f"{kind}:{self.slave_path}"

    def _write_pty(self, data: bytes) -> None:
        """Write ``data`` to the peer; LinkBusError ``tx_error`` if the pty fails, ``tx_buffer_full``
        if the peer does not read (after :meth:`_short_write`)."""
        try:
            left = self._pty.write(data, self.write_timeout)  # type: ignore[union-attr]
        except OSError as err:
            raise self._bus_error("tx_error", f"write failed: {err}") from err  # type: ignore[attr-defined]
        if left:
            self._short_write(left, len(data))
            raise self._bus_error("tx_buffer_full", f"the peer is not reading: {left} of "  # type: ignore[attr-defined]
                                                    f"{len(data)} bytes not written")

    def _short_write(self, left: int, total: int) -> None:
        """Called when ``left`` of ``total`` bytes could not be written (a hook)."""

    def _read_bytes(self, timeout: float | None) -> bytes:
        try:
            return self._pty.read(timeout)  # type: ignore[union-attr]
        except OSError as err:
            raise self._bus_error("rx_error", f"read failed: {err}") from err  # type: ignore[attr-defined]

    def _close_impl(self) -> None:
        pty, self._pty = self._pty, None
        if pty is not None:
            pty.close()

    def inject_raw(self, data: bytes) -> None:
        """Write ``data`` to the peer as it is, bypassing the protocol: fault injection for
        SIL tests (line noise, truncated or corrupted frames)."""
        if not self.is_open:  # type: ignore[attr-defined]
            raise LinkClosedError(self.name, "inject bytes")  # type: ignore[attr-defined]
        self._pty.write(bytes(data), self.write_timeout)  # type: ignore[union-attr]
