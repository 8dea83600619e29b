"""Serial (UART) framing: the same (CAN id, data) frames, byte-stuffed with COBS, checked with
CRC-16/CCITT-FALSE, delimited by 0x00 (SPEC.md, "Serial framing"). Pure, no I/O.

Wire form of one frame::

    0x00  COBS( hdr_lo hdr_hi  data[0..8]  crc_hi crc_lo )  0x00

``hdr`` is a little-endian u16: bits 0..10 the CAN id, bits 11..14 the data length, bit 15
zero. The CRC covers header and data. The length in the header matters: with a CRC alone, a
frame whose CRC ends in 0x00 would still check out after losing or gaining one trailing 0x00.

A 0x00 is sent before and after every frame, so garbage on the line spoils only itself: the
decoder treats the bytes between two delimiters as one candidate frame, drops it if it is
damaged, counts why, and goes on with the next.
"""

from __future__ import annotations

import binascii

from cobs import cobs as _cobs

from .delimited import DROPPED, OVERLONG, RECORD, DelimitedSplitter
from .errors import FramingError
from .frame import MAX_CAN_ID, MAX_DATA_LENGTH, Frame

DELIMITER = 0x00
CRC_INIT = 0xFFFF
CRC_POLY = 0x1021  # x^16 + x^12 + x^5 + 1, MSB first, no reflection, no final xor
MIN_RAW = 2 + 2  # id + crc, no data
MAX_RAW = 2 + MAX_DATA_LENGTH + 2
MAX_ENCODED = MAX_RAW + 1  # COBS adds one byte per 254


def crc16_ccitt(data: bytes, crc: int = CRC_INIT) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF); check value of b"123456789" is 0x29B1.

    The standard library's ``binascii.crc_hqx`` is exactly this CRC (poly 0x1021, MSB first, no
    reflection, no final xor) given the initial value, and runs in C."""
    return binascii.crc_hqx(data, crc)


def cobs_encode(data: bytes) -> bytes:
    """Consistent-overhead byte stuffing (Cheshire and Baker 1999): the result contains no 0x00.
    The ``cobs`` package's C implementation; delimiters are not included."""
    return _cobs.encode(data)


def cobs_decode(encoded: bytes) -> bytes:
    """Undo :func:`cobs_encode`. Raises :class:`FramingError` (kind ``cobs``) if malformed."""
    try:
        return _cobs.decode(encoded)
    except _cobs.DecodeError as err:
        raise FramingError("cobs", str(err)) from None


def encode_serial_frame(frame: Frame) -> bytes:
    """The bytes to write for one frame, both delimiters included."""
    raw = (frame.can_id | (len(frame.data) << 11)).to_bytes(2, "little") + frame.data
    raw += crc16_ccitt(raw).to_bytes(2, "big")
    return b"\x00" + cobs_encode(raw) + b"\x00"


def decode_serial_frame(encoded: bytes) -> Frame:
    """Decode the bytes between two delimiters. Raises :class:`FramingError` with ``kind`` one of
    ``oversize``, ``cobs``, ``short``, ``crc``, ``header``."""
    if len(encoded) > MAX_ENCODED:
        raise FramingError("oversize", f"{len(encoded)} bytes, at most {MAX_ENCODED}")
    raw = cobs_decode(encoded)
    if len(raw) < MIN_RAW:
        raise FramingError("short", f"{len(raw)} bytes after COBS, at least {MIN_RAW}")
    if len(raw) > MAX_RAW:
        raise FramingError("oversize", f"{len(raw)} bytes after COBS, at most {MAX_RAW}")
    body, crc = raw[:-2], int.from_bytes(raw[-2:], "big")
    want = crc16_ccitt(body)
    if crc != want:
        raise FramingError("crc", f"CRC 0x{crc:04x}, computed 0x{want:04x}")
    header = int.from_bytes(body[:2], "little")
    data = body[2:]
    if header >> 15 or (header >> 11) != len(data):
        raise FramingError("header", f"header 0x{header:04x} does not describe {len(data)} "
                                     "data bytes (bits 11..14 length, bit 15 zero)")
    return Frame(header & MAX_CAN_ID, data)


_COUNTER_OF_KIND = {"cobs": "cobs_error", "short": "short_frame", "crc": "crc_error",
                    "header": "bad_header", "oversize": "oversize"}


class StreamDecoder:
    """Feed it bytes in any chunks; it returns the frames completed so far.

    Resynchronises on every 0x00. Counters: ``frames`` (good), ``cobs_error``, ``short_frame``,
    ``crc_error``, ``bad_header``, ``oversize`` (more than MAX_ENCODED bytes without a delimiter;
    the rest up to the next 0x00 is skipped, so memory stays bounded), and ``bytes_dropped``
    (bytes of every rejected candidate). Empty candidates (two delimiters in a row) are idle
    line, not errors.
    """

    __slots__ = ("counters", "_split", "last_error")

    def __init__(self) -> None:
        self.counters = {"frames": 0, "cobs_error": 0, "short_frame": 0, "crc_error": 0,
                         "bad_header": 0, "oversize": 0, "bytes_dropped": 0}
        self._split = DelimitedSplitter(DELIMITER, MAX_ENCODED)
        self.last_error: FramingError | None = None

    @property
    def errors(self) -> int:
        c = self.counters
        return (c["cobs_error"] + c["short_frame"] + c["crc_error"] + c["bad_header"]
                + c["oversize"])

    @property
    def pending(self) -> int:
        """Bytes held of a frame not yet delimited."""
        return self._split.pending

    def feed(self, data: bytes) -> list[Frame]:
        frames: list[Frame] = []
        for event, value in self._split.split(data):
            if event == RECORD:
                if value:  # a candidate frame between two delimiters (none between 0x00 0x00)
                    try:
                        frames.append(decode_serial_frame(value))
                    except FramingError as err:
                        self._reject(err, len(value))
                    else:
                        self.counters["frames"] += 1
            elif event == OVERLONG:
                self._reject(FramingError("oversize", f"no delimiter within {MAX_ENCODED} bytes"), value)
            elif event == DROPPED:
                self.counters["bytes_dropped"] += value
        return frames

    def _reject(self, err: FramingError, nbytes: int) -> None:
        self.counters[_COUNTER_OF_KIND[err.kind]] += 1
        self.counters["bytes_dropped"] += nbytes
        self.last_error = err
