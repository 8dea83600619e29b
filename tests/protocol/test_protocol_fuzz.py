"""Fuzzing: 100k random and mutated CAN frames through the codec, 100k frames' worth of mutated
byte stream through the serial decoder. Everything decodes or raises the package's typed
ProtocolError; nothing else escapes, nothing hangs, memory stays bounded."""

from __future__ import annotations

import math
import random

from hypothesis import given, settings
from hypothesis import strategies as st

import firmware_protocol as fp
from firmware_protocol import Frame, ProtocolError, StreamDecoder
from firmware_protocol.framing import MAX_ENCODED, encode_serial_frame
from firmware_protocol.messages import SPEC_BY_ID

IDS = sorted(SPEC_BY_ID)
N_FRAMES = 100_000


def _valid_frames(rng: random.Random, n: int) -> list[Frame]:
    """Frames the codec produced from random valid messages."""
    out = []
    for _ in range(n):
        spec = SPEC_BY_ID[rng.choice(IDS)]
        data = bytearray(rng.getrandbits(8) for _ in range(spec.length))
        try:
            msg = fp.decode(Frame(spec.can_id, bytes(data)))
        except ProtocolError:
            continue
        out.append(fp.encode(msg))
    return out


def _mutate(rng: random.Random, frame: Frame) -> Frame:
    data = bytearray(frame.data)
    can_id = frame.can_id
    op = rng.randrange(6)
    if op == 0 and data:  # flip 1..3 bits
        for _ in range(rng.randint(1, 3)):
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
    elif op == 1 and data:  # truncate
        del data[rng.randrange(len(data)):]
    elif op == 2 and len(data) < 8:  # extend
        data += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 8 - len(data))))
    elif op == 3:  # another id
        can_id = rng.randrange(0x800)
    elif op == 4:  # a neighbouring id
        can_id = min(0x7FF, max(0, can_id + rng.choice((-1, 1))))
    else:  # all ones / all zeros
        data = bytearray((0xFF if rng.random() < 0.5 else 0) for _ in data)
    return Frame(can_id, bytes(data))


def _check_decoded(frame: Frame, msg) -> None:
    spec = SPEC_BY_ID[frame.can_id]
    assert isinstance(msg, spec.cls)
    # Decoding is the exact inverse of encoding on the used bits; reserved bits are ignored.
    again = fp.encode(msg, strict=True)
    used = spec._used_bits
    assert int.from_bytes(again.data, "little") == int.from_bytes(frame.data, "little") & used
    for fld in spec.fields:
        values = getattr(msg, fld.attr)
        for sig, v in zip(fld.signals, values if fld.array else (values,), strict=True):
            if sig.kind == "physical":
                assert math.isfinite(v) and sig.physical_min <= v <= sig.physical_max


def test_100k_random_and_mutated_frames_decode_or_raise_protocol_error():
    rng = random.Random(20240601)
    valid = _valid_frames(rng, 2000)
    counts = {"decoded": 0, "rejected": 0}
    for k in range(N_FRAMES):
        r = k % 4
        if r == 0:  # pure random: any id, any length
            frame = Frame(rng.randrange(0x800), bytes(rng.getrandbits(8)
                                                      for _ in range(rng.randint(0, 8))))
        elif r == 1:  # a protocol id, random data of random length
            frame = Frame(rng.choice(IDS), bytes(rng.getrandbits(8)
                                                 for _ in range(rng.randint(0, 8))))
        else:  # a mutation of a valid frame
            frame = _mutate(rng, rng.choice(valid))
        try:
            msg = fp.decode(frame)
        except ProtocolError as err:
            assert str(err)  # a message that says something
            counts["rejected"] += 1
        else:
            _check_decoded(frame, msg)
            counts["decoded"] += 1
    assert counts["decoded"] + counts["rejected"] == N_FRAMES
    # both outcomes well represented, so the fuzz exercised both paths
    assert counts["decoded"] > 10_000 and counts["rejected"] > 10_000


@given(st.integers(0, 0x7FF), st.binary(max_size=8))
@settings(max_examples=500, deadline=None)
def test_any_frame_decodes_or_raises_protocol_error(can_id, data):
    frame = Frame(can_id, data)
    try:
        msg = fp.decode(frame)
    except ProtocolError:
        return
    _check_decoded(frame, msg)


_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(st.integers(0, 255), st.lists(st.floats(-32.768, 32.764), min_size=4, max_size=4))
@settings(max_examples=300, deadline=None)
def test_in_range_voltages_round_trip_within_half_an_lsb(seq, u):
    got = fp.decode(fp.encode(fp.VoltageCommand(seq, tuple(u)), strict=True))
    assert got.seq == seq
    assert all(abs(a - b) <= fp.VOLTAGE_LSB / 2 + 1e-12 for a, b in zip(got.u, u, strict=True))


@given(st.lists(st.one_of(_finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf)),
                min_size=4, max_size=4))
@settings(max_examples=300, deadline=None)
def test_any_voltage_encodes_to_a_value_in_range(u):
    frame, report = fp.encode_checked(fp.VoltageCommand(0, tuple(u)))
    got = fp.decode(frame)
    for want, have in zip(u, got.u, strict=True):
        assert -32.768 <= have <= 32.764
        if math.isnan(want):
            assert have == 0.0
        elif want >= 32.764:
            assert have == 32.764
        elif want <= -32.768:
            assert have == -32.768
        else:
            assert abs(have - want) <= fp.VOLTAGE_LSB / 2 + 1e-12
    n_bad = sum(1 for x in u if not math.isfinite(x) or not -32.770 <= x <= 32.766)
    assert len(report) == n_bad


def test_100k_frames_of_mutated_serial_stream_resynchronise():
    rng = random.Random(7)
    valid = _valid_frames(rng, 2000)
    wires = [encode_serial_frame(f) for f in valid]
    dec = StreamDecoder()
    expected: list[Frame] = []
    got: list[Frame] = []
    chunk = bytearray()
    damaged = 0
    for k in range(N_FRAMES):
        i = rng.randrange(len(wires))
        wire = wires[i]
        op = rng.randrange(8)
        if op < 4:  # intact: it must come out
            chunk += wire
            expected.append(valid[i])
        else:
            damaged += 1
            w = bytearray(wire)
            if op == 4:  # 1..4 distinct bit flips anywhere, delimiters included
                for bit in rng.sample(range(8 * len(w)), rng.randint(1, 4)):
                    w[bit // 8] ^= 1 << (bit % 8)
            elif op == 5:  # truncation
                del w[rng.randrange(1, len(w) - 1):]  # the trailing delimiter and >= 1 byte
            elif op == 6:  # garbage burst, zeros included
                w = bytearray(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
            else:  # dropped and duplicated bytes
                j = rng.randrange(1, len(w) - 1)
                w = w[:j] + w[j + 1:] if rng.random() < 0.5 else w[:j] + w[j:j + 1] + w[j:]
            chunk += w
        if len(chunk) > 4096 or k == N_FRAMES - 1:
            # feed in random-sized pieces
            pos = 0
            while pos < len(chunk):
                step = rng.randint(1, 200)
                got += dec.feed(bytes(chunk[pos:pos + step]))
                assert dec.pending <= MAX_ENCODED
                pos += step
            chunk.clear()
    got += dec.feed(b"\x00")
    # Every intact frame came out, in order. A damaged candidate passes header + CRC-16 with
    # odds of about 2^-16, so of the ~50k damaged frames at most a few may come out as extras.
    it = iter(got)
    assert all(any(g == e for g in it) for e in expected), "an intact frame was lost"
    assert len(got) - len(expected) <= 3
    assert dec.counters["frames"] == len(got)
    assert dec.errors > damaged // 2
