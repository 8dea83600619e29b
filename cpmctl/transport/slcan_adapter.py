"""The far end of an slcan (LAWICEL ASCII) USB-CAN adapter, so python-can's ``slcan`` interface
can talk across processes over a pty when there is no CAN hardware.

:class:`SlcanAdapterCore` is the pure codec and state machine: feed it the bytes the host
wrote, get back the reply bytes and the frames the host transmitted; ``deliver(frame)`` gives
the line that hands a bus frame to the host. :class:`SlcanPtyAdapter` serves it on a pty as a
:class:`Link`: what the host transmits comes out of ``recv``; ``send`` puts a frame "on the
bus" towards the host. The host opens ``CanLink("slcan", adapter.slave_path,
sleep_after_open=0)``.

Commands handled (each ends with CR; reply CR = ok, BEL = error)::

    O  open          L  open listen-only    C  close         Sn  bitrate code 0..8
    sxxyy  BTR       V  version -> "V1013"  N  serial no.    F  status flags -> "Fxx"
    Z0/Z1, X, Q, M, m, empty line: accepted, no effect       Y2/Y5 (CAN FD): refused
    tiiildd..  standard data frame -> "z" CR    T / r / R (extended, remote): refused

The adapter is lenient where python-can is (O when already open, C when closed: ok). Frames
to deliver while the host has not opened the channel are dropped and counted, as a real
adapter drops bus traffic while closed.
"""

from __future__ import annotations

from firmware_protocol import Frame
from firmware_protocol.delimited import END_OVERLONG, OVERLONG, RECORD, DelimitedSplitter

from .framed_stream import ByteStreamLink
from .pty_end import PtyDeviceEnd, PtyEnd

OK = b"\r"
BELL = b"\a"
MAX_LINE = 64  # longest command we accept; longer input is discarded up to the next CR
_HEX = frozenset(b"0123456789abcdefABCDEF")


def data_frame_line(frame: Frame) -> bytes:
    """The slcan line of a standard-id data frame, ``t`` iii d dd.. CR: what an adapter delivers
    to its host, and what python-can's slcan ``send`` writes to the adapter."""
    return b"t%03X%d%s\r" % (frame.can_id, len(frame.data), frame.data.hex().upper().encode())


class SlcanAdapterCore:
    """Pure slcan adapter logic: no I/O. Counters: ``commands``, ``host_frames`` (frames the
    host transmitted), ``delivered`` (frames handed to the host), ``bad_command``,
    ``unsupported``, ``dropped_closed``, ``overlong``."""

    def __init__(self, version: str = "1013", serial_number: str = "CPM1"):
        self.version = version
        self.serial_number = serial_number
        self.is_open = False
        self.listen_only = False
        self.bitrate_code: int | None = None
        self.counters = {"commands": 0, "host_frames": 0, "delivered": 0, "bad_command": 0,
                         "unsupported": 0, "dropped_closed": 0, "overlong": 0}
        self._lines = DelimitedSplitter(ord("\r"), MAX_LINE)
        self._overrun = False

    def feed(self, data: bytes) -> tuple[bytes, list[Frame]]:
        """Process host bytes. Returns (bytes to write back to the host, frames for the bus)."""
        reply = bytearray()
        frames: list[Frame] = []
        for event, value in self._lines.split(data):
            if event == RECORD:
                reply += self._command(value, frames)
            elif event == OVERLONG:
                self.counters["overlong"] += 1
            elif event == END_OVERLONG:
                reply += BELL
        return bytes(reply), frames

    def deliver(self, frame: Frame) -> bytes:
        """The line that hands ``frame`` to the host (b"" if the channel is closed: dropped)."""
        if not self.is_open:
            self.counters["dropped_closed"] += 1
            self._overrun = True
            return b""
        self.counters["delivered"] += 1
        return data_frame_line(frame)

    def _command(self, line: bytes, frames: list[Frame]) -> bytes:
        self.counters["commands"] += 1
        if not line:
            return OK
        c, arg = line[:1], line[1:]
        if c == b"t":
            frame = self._parse_std(arg)
            if frame is None:
                return self._bad()
            if not self.is_open or self.listen_only:
                return self._bad()
            self.counters["host_frames"] += 1
            frames.append(frame)
            return b"z\r"
        if c in (b"T", b"r", b"R", b"Y", b"d", b"D", b"b", b"B"):
            self.counters["unsupported"] += 1
            return BELL
        if c in (b"O", b"L") and not arg:
            self.is_open, self.listen_only = True, c == b"L"
            return OK
        if c == b"C" and not arg:
            self.is_open = self.listen_only = False
            return OK
        if c == b"S" and len(arg) == 1 and arg in b"012345678":
            if self.is_open:
                return self._bad()
            self.bitrate_code = int(arg)
            return OK
        if c == b"s" and len(arg) == 4 and all(ch in _HEX for ch in arg):
            return OK if not self.is_open else self._bad()
        if c == b"V" and not arg:
            return b"V" + self.version.encode() + OK
        if c == b"N" and not arg:
            return b"N" + self.serial_number.encode() + OK
        if c == b"F" and not arg:
            flags, self._overrun = (0x08 if self._overrun else 0x00), False  # bit 3: data overrun
            return b"F%02X\r" % flags
        if c in (b"Z", b"X", b"Q") and arg in (b"0", b"1", b"2"):
            return OK
        if c in (b"M", b"m") and len(arg) == 8 and all(ch in _HEX for ch in arg):
            return OK
        return self._bad()

    def _parse_std(self, arg: bytes) -> Frame | None:
        # iii l dd..: 3 hex id digits, 1 length digit, 2 hex digits per byte
        if len(arg) < 4 or not all(ch in _HEX for ch in arg[:3]) or arg[3:4] not in b"012345678":
            return None
        length = arg[3] - 0x30
        body = arg[4:]
        if len(body) != 2 * length or not all(ch in _HEX for ch in body):
            return None
        can_id = int(arg[:3], 16)
        if can_id > 0x7FF:
            return None
        return Frame(can_id, bytes.fromhex(body.decode()))

    def _bad(self) -> bytes:
        self.counters["bad_command"] += 1
        return BELL


class SlcanPtyAdapter(PtyDeviceEnd, ByteStreamLink):
    """An slcan adapter served on a new pty. ``recv()`` yields the frames the host transmits
    (and answers its commands on the way); ``send(frame)`` delivers a bus frame to the host.
    The owner must keep calling ``recv`` so that commands (such as V) get answered."""

    def __init__(self, version: str = "1013", serial_number: str = "CPM1",
                 write_timeout: float = 0.05):
        super().__init__("slcan-adapter:(not open)")
        self.write_timeout = write_timeout
        self._version = version
        self._serial_number = serial_number
        self.core = SlcanAdapterCore(version, serial_number)
        self._pty: PtyEnd | None = None
        self._torn = False
        self.slave_path: str | None = None

    @property
    def counters(self) -> dict[str, int]:
        out = dict(self._counters)
        out.update(self.core.counters)
        return out

    def _open_impl(self) -> None:
        self._open_pty("slcan-adapter")
        self.core = SlcanAdapterCore(self._version, self._serial_number)
        self._ready.clear()

    def _send_impl(self, frame: Frame) -> None:
        line = self.core.deliver(frame)
        if line:
            self._write(line)

    def _frames_from(self, data: bytes) -> list[Frame]:
        reply, frames = self.core.feed(data)  # the host's commands are answered on the way
        if reply:
            self._write(reply)
        return frames

    def _write(self, data: bytes) -> None:
        if self._torn:
            # end the line a failed write left half-sent, so the host does not glue the next
            # line onto it (python-can then drops or counts the stub)
            data = b"\r" + data
            self._torn = False
        self._write_pty(data)

    def _short_write(self, left: int, total: int) -> None:
        self._torn = left < total  # part of a line went out
