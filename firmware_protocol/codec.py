"""Pure encode/decode of messages to and from frames, driven by the message table. No I/O.

``encode(msg)`` saturates physical values explicitly (never wraps); ``encode_checked`` also
returns what it saturated; ``encode(msg, strict=True)`` raises :class:`SaturationError` instead.
``decode(frame)`` returns a typed message or raises a :class:`ProtocolError` subclass; nothing
else escapes. :class:`CountingDecoder` is the receive-side helper that counts each error kind.

Two implementations from the same table: the generic one here walks the table for every frame
and is the reference (``reference_encode``, ``reference_encode_checked``, ``reference_decode``);
``fastpath.py`` compiles the table at import into one straight-line encoder and decoder per
message, which ``encode``, ``encode_checked`` and ``decode`` try first. The fast path only takes
frames and messages with nothing to saturate, report or refuse, and hands everything else to the
reference, so every result and every error is the reference's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

from .errors import (
    FieldValueError,
    LengthError,
    ProtocolError,
    SaturationError,
    UnknownMessageError,
)
from .fastpath import DECODERS as _FAST_DECODERS
from .fastpath import ENCODERS as _FAST_ENCODERS
from .frame import Frame
from .messages import SPEC_BY_CLASS, SPEC_BY_ID, Message
from .schema import MessageSpec, Signal


@dataclass(frozen=True, slots=True)
class Saturation:
    """One physical value the encoder could not represent and replaced."""

    where: str  # e.g. "VoltageCommand.u[2]"
    value: float  # what the caller asked for
    sent: float  # what the frame carries
    unit: str

    def __str__(self) -> str:
        return f"{self.where}: {self.value!r} {self.unit} saturated to {self.sent!r} {self.unit}"


# --- one signal -------------------------------------------------------------------------------
def _raw_of(sig: Signal, value: object, where: str, strict: bool, report: list | None) -> int:
    kind = sig.kind
    if kind == "physical":
        if isinstance(value, bool) or not isinstance(value, Real):
            raise FieldValueError(where, value, f"must be a real number in {sig.unit or '1'}")
        x = float(value)
        if x != x:  # NaN
            raw = 0 if sig.raw_min <= 0 <= sig.raw_max else sig.raw_min
            reason = "not finite"
        else:
            q = x / sig.scale
            if sig.raw_min - 0.5 <= q <= sig.raw_max + 0.5:
                return min(max(round(q), sig.raw_min), sig.raw_max)
            raw = sig.raw_max if q > 0 else sig.raw_min
            reason = "not finite" if math.isinf(x) else (
                f"out of range {sig.physical_min:g}..{sig.physical_max:g} {sig.unit}".rstrip())
        if strict:
            raise SaturationError(where, x, reason)
        if report is not None:
            report.append(Saturation(where, x, raw * sig.scale, sig.unit))
        return raw
    if kind == "bool":
        if value is True or value is False or (isinstance(value, Integral) and value in (0, 1)):
            return int(value)
        raise FieldValueError(where, value, "must be a bool")
    if kind == "enum":
        try:
            member = sig.enum(value)
        except (ValueError, TypeError):
            raise FieldValueError(where, value, f"not a valid {sig.enum.__name__}") from None
        raw = int(member)
    elif isinstance(value, Integral) and not isinstance(value, bool):
        raw = int(value)
    else:
        raise FieldValueError(where, value, "must be an integer")
    if not sig.raw_min <= raw <= sig.raw_max:
        raise FieldValueError(where, value, f"must be in {sig.raw_min}..{sig.raw_max}")
    return raw


def _value_of(sig: Signal, raw: int, where: str):
    kind = sig.kind
    if kind == "bool":
        return bool(raw)
    if sig.signed and raw >> (sig.length - 1):
        raw -= 1 << sig.length
    if not sig.raw_min <= raw <= sig.raw_max:
        raise FieldValueError(where, raw, f"raw value outside {sig.raw_min}..{sig.raw_max}")
    if kind == "physical":
        return raw * sig.scale
    if kind == "enum":
        try:
            return sig.enum(raw)
        except ValueError:
            raise FieldValueError(where, raw, f"not a valid {sig.enum.__name__}") from None
    if kind == "flags":
        return sig.enum(raw)
    return raw


# --- messages ---------------------------------------------------------------------------------
def _spec_of(msg: object) -> MessageSpec:
    try:
        return SPEC_BY_CLASS[type(msg)]
    except KeyError:
        raise FieldValueError("encode", type(msg).__name__, "not a protocol message") from None


def _pack(msg: object, strict: bool, report: list | None) -> Frame:
    spec = _spec_of(msg)
    name = spec.cls.__name__
    word = 0
    for fld in spec.fields:
        value = getattr(msg, fld.attr)
        if fld.array:
            try:
                values = tuple(value)
            except TypeError:
                raise FieldValueError(f"{name}.{fld.attr}", value, "must be a sequence") from None
            if len(values) != len(fld.signals):
                raise FieldValueError(f"{name}.{fld.attr}", value,
                                      f"must have {len(fld.signals)} elements, got {len(values)}")
            for i, (sig, v) in enumerate(zip(fld.signals, values, strict=True)):
                raw = _raw_of(sig, v, f"{name}.{fld.attr}[{i}]", strict, report)
                word |= (raw & sig.mask) << sig.start
        else:
            sig = fld.signals[0]
            raw = _raw_of(sig, value, f"{name}.{fld.attr}", strict, report)
            word |= (raw & sig.mask) << sig.start
    return Frame(spec.can_id, word.to_bytes(spec.length, "little"))


def encode(msg: Message, *, strict: bool = False) -> Frame:
    """Encode a message. Physical values out of range or not finite are saturated
    (``strict=False``) or raise :class:`SaturationError` (``strict=True``)."""
    fast = _FAST_ENCODERS.get(type(msg))
    if fast is not None:
        frame = fast(msg)
        if frame is not None:  # nothing to saturate, nothing to refuse: strict is moot
            return frame
    return _pack(msg, strict, None)


def encode_checked(msg: Message) -> tuple[Frame, tuple[Saturation, ...]]:
    """Encode with saturation, and return every saturation applied (empty if none)."""
    fast = _FAST_ENCODERS.get(type(msg))
    if fast is not None:
        frame = fast(msg)
        if frame is not None:
            return frame, ()
    return reference_encode_checked(msg)


def reference_encode(msg: Message, *, strict: bool = False) -> Frame:
    """:func:`encode` by the generic, table-walking reference implementation alone."""
    return _pack(msg, strict, None)


def reference_encode_checked(msg: Message) -> tuple[Frame, tuple[Saturation, ...]]:
    """:func:`encode_checked` by the reference implementation alone."""
    report: list[Saturation] = []
    frame = _pack(msg, False, report)
    return frame, tuple(report)


def _spec_for_frame(frame: Frame) -> MessageSpec:
    spec = SPEC_BY_ID.get(frame.can_id)
    if spec is None:
        raise UnknownMessageError(frame.can_id)
    if len(frame.data) != spec.length:
        raise LengthError(spec.cls.__name__, frame.can_id, spec.length, len(frame.data))
    return spec


def decode(frame: Frame) -> Message:
    """Decode a frame into its typed message. Raises only :class:`ProtocolError` subclasses.

    Reserved bits are ignored (a newer minor version may define them)."""
    fast = _FAST_DECODERS.get(frame.can_id)
    if fast is not None:
        msg = fast(frame.data)
        if msg is not None:
            return msg
    return reference_decode(frame)  # unknown id, or a frame it refuses: raises the typed error


def reference_decode(frame: Frame) -> Message:
    """:func:`decode` by the generic, table-walking reference implementation alone."""
    spec = _spec_for_frame(frame)
    name = spec.cls.__name__
    word = int.from_bytes(frame.data, "little")
    kwargs = {}
    for fld in spec.fields:
        if fld.array:
            kwargs[fld.attr] = tuple(
                _value_of(sig, (word >> sig.start) & sig.mask, f"{name}.{fld.attr}[{i}]")
                for i, sig in enumerate(fld.signals))
        else:
            sig = fld.signals[0]
            kwargs[fld.attr] = _value_of(sig, (word >> sig.start) & sig.mask, f"{name}.{fld.attr}")
    return spec.cls(**kwargs)


def decode_signals(frame: Frame) -> dict[str, int | float]:
    """Decode a frame into {DBC signal name: value}: physical values scaled to SI, enums and
    flags as plain ints. The view a DBC tool (cantools, SavvyCAN) has of the frame."""
    msg = decode(frame)  # validates id, length and every value
    spec = SPEC_BY_ID[frame.can_id]
    out: dict[str, int | float] = {}
    for fld in spec.fields:
        value = getattr(msg, fld.attr)
        values = value if fld.array else (value,)
        for sig, v in zip(fld.signals, values, strict=True):
            out[sig.name] = v if sig.kind == "physical" else int(v)
    return out


class CountingDecoder:
    """Receive-side decoding that never raises for bad frames: it counts them by kind.

    ``decode(frame)`` returns the message, or ``None`` after counting the error and keeping it
    in ``last_error``. Counters: ``decoded``, ``unknown_id``, ``bad_length``, ``bad_value``.
    """

    def __init__(self) -> None:
        self.counters = {"decoded": 0, "unknown_id": 0, "bad_length": 0, "bad_value": 0}
        self.last_error: ProtocolError | None = None

    def decode(self, frame: Frame) -> Message | None:
        try:
            msg = decode(frame)
        except UnknownMessageError as err:
            self._count("unknown_id", err)
            return None
        except LengthError as err:
            self._count("bad_length", err)
            return None
        except ProtocolError as err:
            self._count("bad_value", err)
            return None
        self.counters["decoded"] += 1
        return msg

    @property
    def errors(self) -> int:
        c = self.counters
        return c["unknown_id"] + c["bad_length"] + c["bad_value"]

    def _count(self, key: str, err: ProtocolError) -> None:
        self.counters[key] += 1
        self.last_error = err
