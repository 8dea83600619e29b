"""Serial framing: CRC-16/CCITT-FALSE, COBS, the frame vector, and the streaming decoder's
resynchronisation with exact error counters."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import Frame, FramingError, StreamDecoder
from firmware_protocol.framing import (
    MAX_ENCODED,
    cobs_decode,
    cobs_encode,
    crc16_ccitt,
    decode_serial_frame,
    encode_serial_frame,
)


def test_crc_check_value():
    # The catalogued check value of CRC-16/CCITT-FALSE (a.k.a. CRC-16/IBM-3740)
    assert crc16_ccitt(b"123456789") == 0x29B1
    assert crc16_ccitt(b"") == 0xFFFF


def test_crc_agrees_with_an_independent_implementation():
    crccheck = pytest.importorskip("crccheck.crc")
    for data in (b"\x00", b"\xff" * 10, bytes(range(12)), b"\x10\x00\x01"):
        assert crc16_ccitt(data) == crccheck.Crc16CcittFalse.calc(data)


# The worked examples of the COBS literature (Cheshire and Baker 1999; Wikipedia's table)
_R = bytes(range(1, 255))  # 01 .. FE
COBS_VECTORS = [
    (b"", b"\x01"),
    (b"\x00", b"\x01\x01"),
    (b"\x00\x00", b"\x01\x01\x01"),
    (b"\x00\x11\x00", b"\x01\x02\x11\x01"),
    (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
    (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    (_R, b"\xff" + _R),
    (b"\x00" + _R, b"\x01\xff" + _R),
    (_R + b"\xff", b"\xff" + _R + b"\x02\xff"),
    (_R[1:] + b"\xff\x00", b"\xff" + _R[1:] + b"\xff\x01\x01"),
    (_R[2:] + b"\xff\x00\x01", b"\xfe" + _R[2:] + b"\xff\x02\x01"),
]


@pytest.mark.parametrize("raw,enc", COBS_VECTORS)
def test_cobs_vectors(raw, enc):
    assert cobs_encode(raw) == enc
    assert cobs_decode(enc) == raw


@given(st.binary(max_size=600))
@settings(max_examples=300, deadline=None)
def test_cobs_output_has_no_zero_and_inverts(raw):
    enc = cobs_encode(raw)
    assert 0 not in enc
    assert len(enc) <= len(raw) + 1 + len(raw) // 254
    assert cobs_decode(enc) == raw


@pytest.mark.parametrize("bad", [b"\x05\x11", b"\x00", b"\x02\x11\x03\x01", b"\x03\x00\x01"])
def test_cobs_decode_rejects_malformed(bad):
    with pytest.raises(FramingError) as err:
        cobs_decode(bad)
    assert err.value.kind == "cobs"


# Hand-built wire frames: 00 | COBS(hdr_lo hdr_hi data crc_hi crc_lo) | 00, hdr = id | len << 11,
# CRCs from crccheck.
ENABLE_WIRE = bytes.fromhex("00 06 10 08 01 16 77 00")  # hdr 0x0810, data 01, CRC 0x1677
VOLTAGE_WIRE = bytes.fromhex("00 01 04 41 05 fa 03 83 1f 01 04 80 53 68 00")  # hdr 0x4100, CRC 0x5368
STATUS_REQUEST_WIRE = bytes.fromhex("00 01 04 03 2d 6c 00")  # hdr 0x0300, no data, CRC 0x2D6C
ENABLE = Frame(0x010, b"\x01")
VOLTAGE = Frame(0x100, bytes.fromhex("05 fa 00 83 1f 00 00 80"))
STATUS_REQUEST = Frame(0x300, b"")


@pytest.mark.parametrize("frame,wire", [(ENABLE, ENABLE_WIRE), (VOLTAGE, VOLTAGE_WIRE),
                                        (STATUS_REQUEST, STATUS_REQUEST_WIRE)])
def test_serial_frame_vectors(frame, wire):
    assert encode_serial_frame(frame) == wire
    assert decode_serial_frame(wire[1:-1]) == frame
    dec = StreamDecoder()
    assert dec.feed(wire) == [frame]
    assert dec.counters["frames"] == 1 and dec.errors == 0


def test_longest_frame_fits_the_decoder_limit():
    # hdr 0x47FF (id 0x7FF, 8 bytes), CRC 0xC4AE (crccheck): one COBS block of 12 bytes
    wire = encode_serial_frame(Frame(0x7FF, b"\xff" * 8))
    assert wire == bytes.fromhex("00 0d ff 47 ff ff ff ff ff ff ff ff c4 ae 00")
    assert len(wire) == MAX_ENCODED + 2 == 15


@pytest.mark.parametrize("inner,kind", [
    (bytes.fromhex("03 11 22"), "short"),  # 2 bytes after COBS
    (bytes.fromhex("01 04 08 9c 07"), "header"),  # hdr 0x0800 says 1 data byte, has 0; CRC ok
    (bytes.fromhex("0d ff c7 ff ff ff ff ff ff ff ff 7b 1c"), "header"),  # hdr bit 15 set, CRC ok
    (bytes.fromhex("06 10 08 01 16 76"), "crc"),  # last CRC bit flipped
    (bytes.fromhex("05 11"), "cobs"),
    (b"\x01" * (MAX_ENCODED + 1), "oversize"),
])
def test_decode_serial_frame_errors(inner, kind):
    with pytest.raises(FramingError) as err:
        decode_serial_frame(inner)
    assert err.value.kind == kind
    assert str(err.value).startswith(f"serial frame: {kind}: ")


def _flip(wire: bytes, index: int, mask: int) -> bytes:
    b = bytearray(wire)
    b[index] ^= mask
    return bytes(b)


def test_stream_recovers_from_every_error_kind_with_exact_counts():
    garbage = b"\xaa" * 100  # a burst without a delimiter: one oversize candidate
    stream = b"".join([
        ENABLE_WIRE,
        _flip(VOLTAGE_WIRE, 4, 0x10),  # bit flip in a data byte (0x05 -> 0x15): CRC error
        STATUS_REQUEST_WIRE,
        VOLTAGE_WIRE[:-4],  # truncated: the last code (04) now runs past the end: COBS error
        ENABLE_WIRE,
        garbage,
        VOLTAGE_WIRE,
        b"\x00\x03\x11\x22\x00",  # a frame too short to hold id + CRC
        b"\x00\x01\x04\x08\x9c\x07\x00",  # id 0x800 with a valid CRC
        b"\x00\x00\x00",  # idle delimiters: not errors
        STATUS_REQUEST_WIRE,
    ])
    dec = StreamDecoder()
    assert dec.feed(stream) == [ENABLE, STATUS_REQUEST, ENABLE, VOLTAGE, STATUS_REQUEST]
    assert dec.counters == {
        "frames": 5, "cobs_error": 1, "short_frame": 1, "crc_error": 1, "bad_header": 1,
        "oversize": 1,
        # dropped: flipped voltage 13, truncated 10, garbage 100, short 3, header 5
        "bytes_dropped": 13 + 10 + 100 + 3 + 5,
    }
    assert dec.errors == 5
    assert dec.pending == 0


def test_stream_truncated_tail_does_not_swallow_the_next_frame():
    # A frame cut off in the middle, the next frame's leading delimiter ends it.
    dec = StreamDecoder()
    assert dec.feed(ENABLE_WIRE[:4] + ENABLE_WIRE) == [ENABLE]
    assert dec.counters["frames"] == 1 and dec.errors == 1


def test_oversize_counts_once_however_long_the_garbage():
    dec = StreamDecoder()
    for _ in range(100):
        assert dec.feed(b"\x55" * 1000) == []
        assert dec.pending <= MAX_ENCODED
    assert dec.feed(ENABLE_WIRE) == [ENABLE]
    assert dec.counters["oversize"] == 1
    assert dec.counters["bytes_dropped"] == 100_000


@given(st.lists(st.integers(min_value=1, max_value=20), min_size=1, max_size=40))
@settings(max_examples=200, deadline=None)
def test_stream_decoding_does_not_depend_on_chunking(cuts):
    stream = (ENABLE_WIRE + _flip(VOLTAGE_WIRE, 7, 0x01) + VOLTAGE_WIRE + b"\x77" * 30
              + STATUS_REQUEST_WIRE) * 3
    dec = StreamDecoder()
    frames = []
    pos = 0
    i = 0
    while pos < len(stream):
        step = cuts[i % len(cuts)]
        frames += dec.feed(stream[pos:pos + step])
        pos += step
        i += 1
    assert frames == [ENABLE, VOLTAGE, STATUS_REQUEST] * 3
    assert dec.counters["crc_error"] == 3 and dec.counters["oversize"] == 3
