"""SerialLink: the protocol over a UART (or anything ``serial.serial_for_url`` opens: a device
path such as /dev/ttyUSB0, a pty path, ``loop://``, ``socket://host:port``, ``spy://...``).
"""

from __future__ import annotations

import os
import select
import termios
import time

import serial

from .errors import LinkOpenError
from .framed_stream import FramedStreamLink
from .nonblocking import write_all

_POLL = 0.0002  # s, for URL handlers without a file descriptor (loop://)
_READ_CHUNK = 4096  # bytes per read(2): ~100 frames


class SerialLink(FramedStreamLink):
    """COBS + CRC framed frames over a pyserial port.

    ``url``: device path or pyserial URL. ``baudrate``: line rate (ignored by ptys and
    ``loop://``). ``write_timeout``: how long a write may wait for the driver before it counts
    as ``tx_buffer_full``. Other keyword arguments go to ``serial.serial_for_url``.
    """

    def __init__(self, url: str, baudrate: int = 2_000_000, *, write_timeout: float = 0.05,
                 **serial_kwargs):
        super().__init__(f"serial:{url}")
        self.url = url
        self.baudrate = baudrate
        self.write_timeout = write_timeout
        self._serial_kwargs = serial_kwargs
        self._port = None
        self._fd: int | None = None
        self._eof_means_gone = False  # an empty read(2) of the descriptor means hung up (see _open_impl)

    def _open_impl(self) -> None:
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0,
                                         write_timeout=self.write_timeout, **self._serial_kwargs)
        except (serial.SerialException, OSError, ValueError) as err:
            raise LinkOpenError(self.name, str(err)) from err
        try:
            fd = port.fileno()
        except Exception:  # loop:// and other URL handlers have no descriptor
            fd = None
        self._port, self._fd = port, fd
        self._eof_means_gone = fd is not None and set_one_byte_minimum(fd)
        self._reset_stream()

    def _close_impl(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    def _read_bytes(self, timeout: float | None) -> bytes:
        if self._fd is not None:
            return self._read_fd(timeout)
        port = self._port
        try:
            deadline = None if timeout is None else time.monotonic() + timeout
            while True:
                n = port.in_waiting
                if n:
                    return port.read(n)
                if deadline is not None and time.monotonic() >= deadline:
                    return b""
                time.sleep(_POLL)
        except (serial.SerialException, OSError) as err:
            raise self._bus_error("rx_error", f"read failed: {err}") from err

    def _read_fd(self, timeout: float | None) -> bytes:
        # Straight from the descriptor (pyserial's read costs an ioctl and a select before each
        # read). A tty with VMIN = 1 (set in _open_impl) on a non-blocking descriptor answers a
        # poll in ONE read(2): EAGAIN is "nothing yet", an empty read is "hung up". Without it
        # (pyserial's VMIN = VTIME = 0, or a socket:// URL) an empty read can also mean nothing
        # yet, and a select(2) tells the two apart: readable and empty is a device gone away.
        fd = self._fd
        try:
            try:
                data = os.read(fd, _READ_CHUNK)
            except BlockingIOError:
                if timeout == 0.0:  # a poll, and nothing waiting
                    return b""
                data = None
            if data:
                return data
            if data is not None and not self._eof_means_gone:
                if timeout == 0.0 and not select.select([fd], [], [], 0.0)[0]:
                    return b""
                data = None
            if data is None:  # wait for bytes, then read them
                if not select.select([fd], [], [], timeout)[0]:
                    return b""
                data = os.read(fd, _READ_CHUNK)
        except BlockingIOError:
            return b""
        except OSError as err:
            raise self._bus_error("rx_error", f"read failed: {err}") from err
        if not data:
            raise self._bus_error("rx_error", "read failed: the device reports data but none came "
                                              "(disconnected?)")
        return data

    def _write_bytes(self, data: bytes) -> None:
        if self._fd is not None:
            self._write_fd(data)
            return
        try:
            self._port.write(data)
        except serial.SerialTimeoutException as err:
            raise self._bus_error("tx_buffer_full", f"write timed out after "
                                                    f"{self.write_timeout:g} s") from err
        except (serial.SerialException, OSError) as err:
            raise self._bus_error("tx_error", f"write failed: {err}") from err

    def _write_fd(self, data: bytes) -> None:
        # Straight to the (non-blocking) descriptor: pyserial's own write raises a timeout
        # even for a completed write when the thread was descheduled past write_timeout.
        try:
            left = write_all(self._fd, data, self.write_timeout)
        except OSError as err:
            raise self._bus_error("tx_error", f"write failed: {err}") from err
        if left:
            raise self._bus_error("tx_buffer_full", f"{left} of {len(data)} bytes not "
                                                    f"written within {self.write_timeout:g} s")


def set_one_byte_minimum(fd: int) -> bool:
    """Set VMIN = 1, VTIME = 0 on a tty descriptor (pyserial leaves 0, 0), so that a non-blocking
    read(2) of an empty tty fails with EAGAIN instead of returning 0 bytes; 0 bytes then means the
    line hung up. True if done; False for a descriptor that is not a tty (socket://)."""
    try:
        attrs = termios.tcgetattr(fd)
        attrs[6][termios.VMIN] = 1
        attrs[6][termios.VTIME] = 0
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except (termios.error, OSError):
        return False
    return True
