"""The codec's fast path (``firmware_protocol/fastpath.py``) against the generic reference codec:
byte for byte and field for field, the same saturation reports, the same exception types and
messages, on (a) every hand-written vector of the protocol tests, (b) 20k random valid messages
per message type, (c) random and mutated frames and messages, and on layouts the 1.0 table does
not use (signed counters, narrowed ranges, a class that is not slotted)."""

from __future__ import annotations

import ast
import dataclasses
import math
import random
from enum import IntEnum, IntFlag
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import firmware_protocol as fp
from firmware_protocol import codec, fastpath
from firmware_protocol.frame import Frame
from firmware_protocol.messages import SPEC_BY_CLASS, SPEC_BY_ID, TABLE
from firmware_protocol.schema import MessageSpec, Signal, array, scalar

TESTS = Path(__file__).resolve().parent
N_PER_TYPE = 20_000


# --- comparing the two implementations --------------------------------------------------------
def _same_value(a, b) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


def _same_message(a, b) -> bool:
    return type(a) is type(b) and all(
        _same_value(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


def _outcome(fn, arg, **kw):
    """("ok", result) or ("raise", exception type, message)."""
    try:
        return ("ok", fn(arg, **kw))
    except Exception as err:  # whatever escapes, on purpose: both sides must raise the same
        return ("raise", type(err), str(err))


def _report_key(report):
    return [(s.where, repr(s.value), repr(s.sent), s.unit) for s in report]


def check_encode(msg) -> bool:
    """Assert encode, encode(strict=True) and encode_checked agree with the reference; return
    whether the fast path itself produced the frame (else it declined, correctly)."""
    for kw in ({}, {"strict": True}):
        got, want = _outcome(codec.encode, msg, **kw), _outcome(codec.reference_encode, msg, **kw)
        assert got == want, (msg, kw, got, want)
        if got[0] == "ok":
            assert type(got[1].data) is bytes
    got, want = _outcome(codec.encode_checked, msg), _outcome(codec.reference_encode_checked, msg)
    assert got[0] == want[0], (msg, got, want)
    if got[0] == "ok":
        assert got[1][0] == want[1][0] and _report_key(got[1][1]) == _report_key(want[1][1]), msg
        assert type(got[1][1]) is tuple
    else:
        assert got[1:] == want[1:], (msg, got, want)
    fast = fastpath.ENCODERS.get(type(msg))
    return fast is not None and _outcome(fast, msg)[0] == "ok" and _outcome(fast, msg)[1] is not None


def check_decode(frame) -> bool:
    """Assert decode agrees with the reference; return whether the fast path decoded it."""
    got, want = _outcome(codec.decode, frame), _outcome(codec.reference_decode, frame)
    assert got[0] == want[0], (frame, got, want)
    if got[0] == "ok":
        assert _same_message(got[1], want[1]), (frame, got[1], want[1])
    else:
        assert got[1:] == want[1:], (frame, got, want)
        assert issubclass(got[1], fp.ProtocolError)
    fast = fastpath.DECODERS.get(frame.can_id)
    return fast is not None and fast(frame.data) is not None


# --- (a) every hand-written vector of the protocol tests --------------------------------------
_MESSAGE_TYPES = tuple(SPEC_BY_CLASS)
_CALLEES = {cls.__name__ for cls in _MESSAGE_TYPES} | {"Frame"}
_BUILTINS = {f.__name__: f for f in (bytes, bytearray, tuple, list, range, float, int, bool, abs)}
_NAMES = {**vars(fp), "fp": fp, "math": math, "Frame": Frame, "__builtins__": _BUILTINS}


def _is_vector_call(node) -> bool:
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    return (f.id if isinstance(f, ast.Name) else getattr(f, "attr", None)) in _CALLEES


def _harvest(paths):
    """Every message and frame written out literally in ``paths`` (calls of a message class or
    Frame, and (message, can_id, "hex") vectors), evaluated with the package's names and a few
    builtins; the calls that need a test's local variables or that raise are skipped."""
    messages, frames, vectors = [], [], []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            is_tuple = isinstance(node, ast.Tuple) and node.elts and _is_vector_call(node.elts[0])
            if not (is_tuple or _is_vector_call(node)):
                continue
            try:
                value = eval(compile(ast.Expression(node), str(path), "eval"), dict(_NAMES))
            except Exception:  # needs a test's local variables, or raises: not a literal vector
                continue
            if isinstance(value, _MESSAGE_TYPES):
                messages.append(value)
            elif isinstance(value, Frame):
                frames.append(value)
            elif (isinstance(value, tuple) and len(value) == 3 and isinstance(value[0], _MESSAGE_TYPES)
                  and isinstance(value[1], int) and isinstance(value[2], str)):
                vectors.append(value)
                frames.append(Frame(value[1], bytes.fromhex(value[2])))
    return messages, frames, vectors


def test_every_hand_written_vector_agrees_with_the_reference():
    paths = sorted(p for p in TESTS.glob("test_protocol_*.py") if p.name != Path(__file__).name)
    paths += [TESTS / "test_dbc.py", TESTS / "test_framing.py"]
    messages, frames, vectors = _harvest(paths)
    assert len(messages) >= 48 and len(frames) >= 44 and len(vectors) >= 21  # the harvest works
    assert {type(m) for m, _, _ in vectors} == set(_MESSAGE_TYPES)
    for msg in messages:
        check_encode(msg)
        outcome = _outcome(codec.reference_encode, msg)
        if outcome[0] == "ok":
            frames.append(outcome[1])
    for frame in frames:
        check_decode(frame)
    # the hand-written byte vectors are all the common case: the fast path takes every one
    for msg, can_id, data in vectors:
        assert check_encode(msg), msg
        assert check_decode(Frame(can_id, bytes.fromhex(data))), msg


# --- (b) random valid messages -----------------------------------------------------------------
def _random_value(rng: random.Random, sig: Signal, boundary: bool):
    kind = sig.kind
    if kind == "bool":
        return rng.random() < 0.5
    if kind == "physical":
        r = rng.random()
        if boundary and r < 0.5:  # ties, half an LSB beyond the limits, the limits themselves
            k = rng.choice((sig.raw_min, sig.raw_max, rng.randint(sig.raw_min, sig.raw_max)))
            return (k + rng.choice((-0.5, 0.5, 0.0))) * sig.scale * (1 + rng.choice((0, 1e-15, -1e-15)))
        if r < 0.3:
            return rng.randint(sig.raw_min, sig.raw_max) * sig.scale  # exactly on the grid
        if r < 0.35 and sig.raw_min <= 0:
            return rng.choice((0, 1, -1)) if sig.raw_min < 0 else 0  # a plain int
        if r < 0.4:
            return np.float64(rng.uniform(sig.physical_min, sig.physical_max))
        return rng.uniform(sig.physical_min, sig.physical_max)
    if kind == "enum":
        member = rng.choice([m for m in sig.enum if sig.raw_min <= int(m) <= sig.raw_max])
        return int(member) if rng.random() < 0.2 else member
    if kind == "flags":
        raw = rng.randint(sig.raw_min, sig.raw_max)
        return raw if rng.random() < 0.2 else sig.enum(raw)
    return rng.randint(sig.raw_min, sig.raw_max)


def _random_message(rng: random.Random, spec: MessageSpec, boundary: bool = False):
    kwargs = {}
    for fld in spec.fields:
        values = [_random_value(rng, sig, boundary) for sig in fld.signals]
        kwargs[fld.attr] = (tuple(values) if rng.random() < 0.9 else values) if fld.array else values[0]
    return spec.cls(**kwargs)


@pytest.mark.parametrize("spec", TABLE, ids=lambda s: s.name)
def test_random_valid_messages_agree_with_the_reference(spec):
    # Lean per message: the fast encoder once against the reference's encode_checked (when the
    # fast path takes a message, encode, encode(strict=True) and encode_checked all return its
    # frame, and the reference reports nothing: so strict would not raise either); the full
    # check_encode for the messages it declines. Then both decoders on the reference's frame.
    rng = random.Random(spec.can_id)
    fast_encode, fast_decode = fastpath.ENCODERS[spec.cls], fastpath.DECODERS[spec.can_id]
    declined = 0
    for k in range(N_PER_TYPE):
        boundary = k % 10 == 0
        msg = _random_message(rng, spec, boundary)
        frame, report = codec.reference_encode_checked(msg)
        got = fast_encode(msg)
        if got is None:
            assert boundary, msg  # the common case never falls back to the reference
            declined += 1
            check_encode(msg)
        else:
            assert got == frame and type(got.data) is bytes and report == (), msg
        decoded = fast_decode(frame.data)
        assert decoded is not None and _same_message(decoded, codec.reference_decode(frame)), frame
    assert check_encode(msg) or boundary  # the public functions take the fast path
    if spec.fields and any(sig.kind == "physical" for sig in spec.signals):
        assert declined > 50  # the boundary cases did reach the reference


# --- (c) random and mutated frames and messages ----------------------------------------------
def _mutated_frame(rng: random.Random, frame: Frame) -> Frame:
    data, can_id = bytearray(frame.data), frame.can_id
    op = rng.randrange(5)
    if op == 0 and data:
        for _ in range(rng.randint(1, 3)):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    elif op == 1 and data:
        del data[rng.randrange(len(data)):]
    elif op == 2 and len(data) < 8:
        data += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 8 - len(data))))
    elif op == 3:
        can_id = rng.choice((rng.randrange(0x800), min(0x7FF, can_id + 1), max(0, can_id - 1)))
    else:
        data = bytearray(rng.choice((0, 0xFF)) for _ in data)
    return Frame(can_id, bytes(data))


def test_random_and_mutated_frames_raise_the_same_errors():
    rng = random.Random(4)
    ids = sorted(SPEC_BY_ID)
    valid = [codec.reference_encode(_random_message(rng, SPEC_BY_ID[rng.choice(ids)])) for _ in range(500)]
    outcomes = {"fast": 0, "declined": 0}
    for k in range(60_000):
        if k % 3 == 0:
            spec = SPEC_BY_ID[rng.choice(ids)]
            n = spec.length if rng.random() < 0.7 else rng.randint(0, 8)
            frame = Frame(rng.choice((spec.can_id, rng.randrange(0x800))), rng.randbytes(n))
        else:
            frame = _mutated_frame(rng, rng.choice(valid))
        outcomes["fast" if check_decode(frame) else "declined"] += 1
    assert outcomes["fast"] > 10_000 and outcomes["declined"] > 10_000


_ODD_VALUES = (None, "x", b"\x01", 1.5, -1, 256, 1 << 70, True, False, 2, math.nan, math.inf, -math.inf,
               1e308, -1e308, np.float64(math.nan), np.int64(3), np.bool_(True), Fraction(1, 3), [1, 2],
               (0.0,) * 3, (0.0,) * 5, [0.0] * 4, np.zeros(4), 3 + 0j, 10**400)


def test_mutated_messages_raise_or_saturate_as_the_reference():
    rng = random.Random(5)
    for _ in range(20_000):
        spec = rng.choice(TABLE)
        if not spec.fields:
            continue
        msg = _random_message(rng, spec)
        fld = rng.choice(spec.fields)
        if fld.array and rng.random() < 0.7:  # one element odd
            values = list(getattr(msg, fld.attr))
            values[rng.randrange(len(values))] = rng.choice(_ODD_VALUES)
            odd = tuple(values)
        else:
            odd = rng.choice(_ODD_VALUES)
        check_encode(dataclasses.replace(msg, **{fld.attr: odd}))


def test_not_a_message_and_a_subclass_go_to_the_reference():
    @dataclasses.dataclass(frozen=True, slots=True)
    class Sub(fp.Heartbeat):
        pass

    for obj in (Frame(1, b""), object(), Sub(3), None):
        check_encode(obj)


# --- layouts the 1.0 table does not use --------------------------------------------------------
class _Mode(IntEnum):
    LOW = -2
    ZERO = 0
    HIGH = 1
    FAR = 40  # not representable in the 4-bit field: encode refuses it


class _Bits(IntFlag):
    A = 1
    B = 2


@dataclasses.dataclass(frozen=True)  # not slotted: the decoder calls the class
class _Odd:
    n: int
    mode: _Mode
    bits: _Bits
    p: float
    q: tuple


_ODD_SPEC = MessageSpec(
    fp.MsgId.HEARTBEAT, _Odd, 7, "CPM_HOST", "test", "test layout",
    (
        scalar("n", Signal("n", 3, 7, signed=True, raw_min=-50, raw_max=60)),
        scalar("mode", Signal("mode", 10, 4, kind="enum", signed=True, enum=_Mode)),
        scalar("bits", Signal("bits", 14, 3, kind="flags", enum=_Bits, raw_max=5)),
        scalar("p", Signal("p", 17, 12, "physical", False, 0.5, "x", 3, 4000)),
        array("q", [Signal(f"q{i}", 29 + 9 * i, 9, "physical", True, 1e-3, "y", -200, 255) for i in range(2)]),
    ),
)


def test_other_layouts_agree_with_the_reference(monkeypatch):
    spec = _ODD_SPEC
    enc, dec = fastpath.compile_spec(spec)
    monkeypatch.setitem(codec.SPEC_BY_CLASS, _Odd, spec)
    monkeypatch.setitem(codec.SPEC_BY_ID, spec.can_id, spec)
    monkeypatch.setitem(fastpath.ENCODERS, _Odd, enc)
    monkeypatch.setitem(fastpath.DECODERS, spec.can_id, dec)
    rng = random.Random(6)
    took = decoded = 0
    for k in range(5_000):
        msg = _random_message(rng, spec, boundary=k % 5 == 0)
        if k % 7 == 0:
            fld = rng.choice(spec.fields)
            msg = dataclasses.replace(msg, **{fld.attr: rng.choice(_ODD_VALUES + tuple(_Mode))})
        took += check_encode(msg)
        decoded += check_decode(Frame(spec.can_id, rng.randbytes(rng.choice((7, 7, 7, 6, 8)))))
    assert took > 2_000 and decoded > 100
    assert check_encode(_Odd(-50, _Mode.LOW, _Bits.A | _Bits.B, 3 * 0.5, (-0.2, 0.255)))
    check_encode(_Odd(0, _Mode.FAR, _Bits.A, 3.0, (0.0, 0.0)))  # declined: refused by the reference


def test_one_compiled_function_per_message_and_its_source():
    assert fp.encode is codec.encode and fp.decode is codec.decode and fp.encode_checked is codec.encode_checked
    assert set(fastpath.ENCODERS) == set(SPEC_BY_CLASS) and set(fastpath.DECODERS) == set(SPEC_BY_ID)
    src = fastpath.ENCODERS[fp.VoltageCommand].source
    assert "x / 0.004" in src and "-8192.5 < q < 8191.5" in src
    assert "w >> 16 & 16777215" in fastpath.DECODERS[int(fp.MsgId.ENCODER_A)].source
