"""CanLink: the protocol over any python-can interface (socketcan, slcan, virtual, pcan, ...).

This is the only module that touches ``can.Message``. Bus problems are never swallowed: an
error frame, error-passive, bus-off, a full transmit queue (ENOBUFS) or a failed read/write is
counted and raised as :class:`LinkBusError`; the link stays open. Frames that are not ours
(extended ids, remote frames, CAN FD) are skipped and counted as ``rx_foreign``; input the
interface cannot parse, or a frame whose DLC disagrees with its data (a damaged slcan line),
is dropped and counted as ``rx_malformed``.
"""

from __future__ import annotations

import errno
import os
import re
import select
import time

import can
import serial

from firmware_protocol import Frame

from .base import Link
from .can_errors import classify_error_frame
from .errors import LinkClosedError, LinkOpenError
from .nonblocking import write_all
from .slcan_adapter import data_frame_line

_SLCAN_LINES_PER_POLL = 64  # non-frame lines read in one poll before giving the loop back
_SLCAN_READ = 4096  # bytes read at once from an slcan port (a cycle brings ~50)
_SLCAN_EOL = re.compile(rb"[\r\a]")  # python-can ends an slcan line at CR (ok) or BEL (error)
_SLCAN_FRAME_START = frozenset(b"tTrRdDbBx")  # the lines python-can's parser makes a Message of


class CanLink(Link):
    """``can.Bus(interface=interface, channel=channel, bitrate=bitrate, **bus_kwargs)``.

    ``send_timeout``: how long ``send`` may wait for room in the transmit queue before it
    raises ``tx_buffer_full``. The wait happens only when the queue is full (a broken bus).
    For slcan it becomes pyserial's write timeout, which pyserial also applies to a write that
    completed while the process was descheduled; stalls of 50-70 ms were seen on a loaded
    2-core machine, hence the 0.2 s default.
    Interface-specific options go in ``bus_kwargs`` (for slcan e.g. ``sleep_after_open=0``,
    ``tty_baudrate``; for socketcan e.g. ``fd=False``).

    slcan: python-can reads its serial port one byte at a time, each read waiting up to the
    bus's ``timeout`` (default 1 ms) when no byte is there, so every poll that finds nothing,
    the last of each cycle's drain, would cost the control loop up to 1 ms. The link opens it
    with ``timeout=0`` (unless given, or the channel is a pyserial URL) and waits for bytes with
    select(2) on the port itself.

    Even so, python-can reads an slcan line one byte per call into pyserial (a select and a
    read system call per byte: ~200 us per cycle for two encoder frames and an acknowledgement).
    The link therefore reads what the port holds in one read(2), splits it into lines as
    python-can does (CR or BEL ends a line) and hands each frame line to python-can's own parser
    through the bus's line queue (``_queue``, which its ``_recv_internal`` consults before the
    port); acknowledgements ('z', empty lines) are skipped, as python-can skips them. One
    difference: a line that is not ASCII is line noise, counted as ``rx_malformed``, where
    python-can's own reading raises a read error (``rx_error``, which would end the session).
    A python-can without that queue keeps the byte-at-a-time path (``slcan_batched`` False).
    On the batched path the link also sends itself: the data-frame line python-can's ``send``
    would format (:func:`~cpmctl.transport.slcan_adapter.data_frame_line`), in one write(2),
    without pyserial's select(2) after it and python-can's drain (tcdrain) of the port.

    ``bus``: a python-can bus the caller built (e.g. a :class:`~cpmctl.transport.memory_bus.MemoryBus`)
    instead of ``can.Bus(interface, channel)``; the link owns it from ``open`` and shuts it down
    on ``close`` (it cannot be opened again).
    """

    def __init__(self, interface: str, channel: str, bitrate: int | None = None, *,
                 send_timeout: float = 0.2, bus: can.BusABC | None = None, **bus_kwargs):
        super().__init__(f"can:{interface}:{channel}")
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self.send_timeout = send_timeout
        if interface == "slcan" and "://" not in channel:  # a device path: it has a descriptor
            bus_kwargs.setdefault("timeout", 0.0)
        self._bus_kwargs = bus_kwargs
        self._given_bus = bus
        self._was_given = bus is not None
        self._bus: can.BusABC | None = None
        self._wait_fd: int | None = None  # slcan with timeout 0: select(2) on it to wait
        self._slcan_queue = None  # python-can's line queue, when lines are read in one go
        self._slcan_rx = bytearray()  # bytes read but not yet a whole line
        self._slcan_reads_left = -1  # read(2)s _poll_lines may still make (-1: any; recv_ready: 1)
        self._slcan_torn = False  # a short write left part of a line on the port: end it first

    def _open_impl(self) -> None:
        kwargs = dict(self._bus_kwargs)
        if self.bitrate is not None:
            kwargs["bitrate"] = self.bitrate
        if self._given_bus is not None:
            self._bus, self._given_bus = self._given_bus, None
            return
        if self._was_given:  # the caller's bus was shut down by close()
            raise LinkOpenError(self.name, "the bus this link was given has been shut down")
        try:
            self._bus = can.Bus(interface=self.interface, channel=self.channel, **kwargs)
        except Exception as err:  # backends raise CanError, OSError, ValueError, ImportError...
            raise LinkOpenError(self.name, f"{type(err).__name__}: {err}") from err
        self._wait_fd = None
        self._slcan_queue = None
        self._slcan_rx.clear()
        if self.interface == "slcan" and kwargs.get("timeout") == 0.0:
            try:
                self._wait_fd = self._bus.fileno()
            except Exception as err:  # no descriptor after all: python-can cannot wait with timeout 0
                self._close_impl()
                raise LinkOpenError(self.name, f"slcan channel {self.channel} has no file descriptor to "
                                               f"wait on ({err}); give the bus a timeout option") from err
            queue = getattr(self._bus, "_queue", None)
            if callable(getattr(queue, "put", None)) and callable(getattr(queue, "qsize", None)):
                self._slcan_queue = queue

    @property
    def slcan_batched(self) -> bool:
        """True when slcan lines are read in one read(2) and fed to python-can's parser."""
        return self._slcan_queue is not None

    def _close_impl(self) -> None:
        bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:  # a dead device may fail to close; the link is closed anyway
                pass

    def _send_impl(self, frame: Frame) -> None:
        if self._slcan_queue is not None:
            self._send_slcan_line(frame)
            return
        msg = can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=False,
                          check=False)
        try:
            self._bus.send(msg, timeout=self.send_timeout)
        except can.CanError as err:
            code = getattr(err, "error_code", None)
            # socketcan: ENOBUFS, or "Transmit buffer full" after send_timeout; slcan: the
            # serial write to the adapter timed out
            if (code == errno.ENOBUFS or "buffer full" in str(err).lower()
                    or isinstance(err.__cause__, (serial.SerialTimeoutException, TimeoutError))):
                raise self._bus_error("tx_buffer_full", f"transmit queue full: {err}") from err
            raise self._bus_error("tx_error", f"send failed: {err}") from err
        except OSError as err:
            kind = "tx_buffer_full" if err.errno == errno.ENOBUFS else "tx_error"
            raise self._bus_error(kind, f"send failed: {err}") from err

    def _send_slcan_line(self, frame: Frame) -> None:
        """Batched slcan: the frame's line, as python-can's ``send`` formats it, in ONE write(2) to
        the port. python-can's ``send`` writes through pyserial, which adds a select(2) after the
        write, then flushes (tcdrain(3)): 40 us of CPU at the median for one frame against 19 us
        for the write alone, and a p99 of ~300 us against 50 (docs/realtime.md). The kernel hands
        written bytes to the adapter's driver at once; the drain only made the send wait for it."""
        line = data_frame_line(frame)
        if self._slcan_torn:  # end the stub a short write left, so the adapter drops only that
            line = b"\r" + line
            self._slcan_torn = False
        try:
            left = write_all(self._wait_fd, line, self.send_timeout)
        except OSError as err:
            kind = "tx_buffer_full" if err.errno == errno.ENOBUFS else "tx_error"
            raise self._bus_error(kind, f"send failed: {err}") from err
        if left:
            self._slcan_torn = left < len(line)
            raise self._bus_error("tx_buffer_full", f"transmit queue full: {left} of {len(line)} bytes of "
                                                    f"the slcan line not written within {self.send_timeout:g} s")

    def send_error_frame(self, error_class: int, data: bytes = bytes(8)) -> None:
        """Put a SocketCAN-style error frame (class bits as in ``can_errors``) on the bus, for
        fault injection in SIL runs: python-can's virtual bus hands it to the other nodes,
        whose CanLink raises the matching LinkBusError. Counted as ``tx_error_frames``."""
        if not self.is_open:
            raise LinkClosedError(self.name, "send an error frame")
        msg = can.Message(arbitration_id=error_class, data=bytes(data), is_error_frame=True,
                          is_extended_id=False, check=False)
        try:
            self._bus.send(msg, timeout=self.send_timeout)
        except (can.CanError, OSError) as err:
            raise self._bus_error("tx_error", f"send failed: {err}") from err
        self._count("tx_error_frames")

    def _recv_impl(self, timeout: float | None) -> Frame | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        remaining = timeout
        fd = self._wait_fd
        while True:
            try:
                if fd is not None:  # poll; wait for bytes only when that found no frame
                    msg = self._poll_fd(fd)
                    if msg is None and remaining != 0.0:
                        select.select([fd], [], [], remaining)
                        msg = self._poll_fd(fd)
                else:
                    msg = self._bus.recv(remaining)
            except (can.CanError, OSError) as err:
                raise self._bus_error("rx_error", f"receive failed: {err}") from err
            except (ValueError, IndexError):
                # The interface could not parse what its device sent (e.g. a damaged slcan
                # line): line noise, not a bus event. Counted and dropped, like serial noise.
                self._count("rx_malformed")
            else:
                if msg is not None:
                    frame = self._accept(msg)
                    if frame is not None:
                        return frame
                elif fd is None or remaining == 0.0:
                    return None  # python-can waited the whole time itself, or this was a poll
                # else slcan: part of a line has come; wait for the rest until the deadline
            if deadline is not None:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return None

    def recv_ready(self, out: list, max_frames: int) -> None:
        """The base class's frame-by-frame poll; on batched slcan with at most one read(2) of the
        port: the lines it holds now. Without the bound, the poll would end with one more read
        that finds nothing (bytes that arrive after the read wait for the next call)."""
        if self._slcan_queue is None:
            super().recv_ready(out, max_frames)
            return
        self._slcan_reads_left = 1
        try:
            super().recv_ready(out, max_frames)
        finally:
            self._slcan_reads_left = -1

    def _poll_fd(self, fd: int):
        """A message if one is complete, without waiting. python-can's slcan returns None for a
        line that is not a frame (the adapter's 'z' transmit acknowledgement) as it does for no
        data, so poll again while bytes are still waiting on the port."""
        if self._slcan_queue is not None:
            return self._poll_lines(fd)
        bus = self._bus
        for _ in range(_SLCAN_LINES_PER_POLL):
            msg = bus.recv(0.0)
            if msg is not None or not select.select([fd], [], [], 0.0)[0]:
                return msg
        return None

    def _poll_lines(self, fd: int):
        """The next frame line's message, parsed by python-can; reads the port only when no whole
        line is buffered. Lines that are not frames are skipped (at most _SLCAN_LINES_PER_POLL)."""
        buf = self._slcan_rx
        for _ in range(_SLCAN_LINES_PER_POLL):
            m = _SLCAN_EOL.search(buf)
            if m is None:
                if self._slcan_reads_left == 0:  # recv_ready's one read is done
                    return None
                if self._slcan_reads_left > 0:
                    self._slcan_reads_left -= 1
                try:  # pyserial opens the port O_NONBLOCK: one read(2), no select(2) first
                    data = os.read(fd, _SLCAN_READ)
                except BlockingIOError:
                    return None
                if not data:
                    return None
                buf += data
                continue
            end = m.end()
            line = bytes(buf[:end])
            del buf[:end]
            if not line.isascii():  # line noise; python-can's own reading raises a read error for it
                self._count("rx_malformed")
            elif line[0] in _SLCAN_FRAME_START:
                self._slcan_queue.put(line.decode("ascii"))
                return self._bus.recv(0.0)
        return None

    def _accept(self, msg: can.Message) -> Frame | None:
        """The frame in ``msg``, or None (counted) if it is not ours; raises for bus events."""
        if msg.is_error_frame:
            kind, detail = classify_error_frame(msg.arbitration_id, bytes(msg.data))
            raise self._bus_error(kind, detail)
        if msg.is_extended_id or msg.is_remote_frame or msg.is_fd or msg.dlc > 8:
            self._count("rx_foreign")
            return None
        if msg.dlc != len(msg.data):
            self._count("rx_malformed")  # a truncated line: the DLC promises more bytes
            return None
        return Frame(msg.arbitration_id, bytes(msg.data))
