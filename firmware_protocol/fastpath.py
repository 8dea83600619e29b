"""The codec's fast path: each message of the table compiled, at import, into straight-line code.

The generic codec (``codec.py``) walks the table for every frame: per signal a kind dispatch,
attribute look-ups, range checks built from the signal each time, and a keyword call to build the
message. That costs several microseconds per frame, and the 1 kHz cycle encodes and decodes three
frames on each side. Here every :class:`~firmware_protocol.schema.MessageSpec` is turned once into
the Python source of one encoder and one decoder (shifts, masks, scales and limits written in as
constants, ``int.to_bytes`` / ``int.from_bytes`` for the whole word), and that source is compiled.
The layout still comes only from the table: nothing here names a message or a field.

The fast path handles the common case only and *declines* everything else by returning ``None``:

* encode: exact ``int`` counters / enums in range, ``True``/``False`` bools, enum members, ``float``
  (or ``int``, or a float subclass such as ``numpy.float64``) physical values strictly inside the
  range that needs no saturation, a tuple or list of the right length for an array field;
* decode: the message's data length, enum values that are defined, raw values in range.

On ``None`` the caller runs the generic codec, the reference, which then saturates, reports or
raises exactly as it always did. So saturation, NaN handling, strict mode, the error types and
their messages are the reference's by construction; the fast path only skips work when there is
nothing to report. ``tests/protocol/test_protocol_fastpath.py`` checks that both agree bit for bit.

Pure: no I/O, no import of cpmctl.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable

from .errors import FrameError
from .frame import Frame
from .messages import TABLE
from .schema import MessageSpec, Signal

Encoder = Callable[[object], "Frame | None"]
Decoder = Callable[[bytes], object]


# --- building objects without re-validating what is valid by construction -------------------
def _slot_setters(cls: type, names: tuple[str, ...], post_init_checked: bool = False) -> list | None:
    """The slot descriptors' setters of ``names`` (in that order), if ``cls`` is a plain slotted
    dataclass whose fields are exactly these, with no ``__post_init__`` (or one whose checks the
    caller has made: ``post_init_checked``); else ``None``: call the class."""
    if not dataclasses.is_dataclass(cls) or cls.__new__ is not object.__new__:
        return None
    if hasattr(cls, "__post_init__") and not post_init_checked:
        return None
    fields = dataclasses.fields(cls)
    if sorted(f.name for f in fields) != sorted(names) or not all(f.init for f in fields):
        return None
    setters = []
    for name in names:
        slot = cls.__dict__.get(name)
        if not isinstance(slot, types.MemberDescriptorType):
            return None
        setters.append(slot.__set__)
    return setters


# --- source generation ------------------------------------------------------------------------
def _full_range(sig: Signal) -> tuple[int, int]:
    if sig.signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


def _enum_table(sig: Signal) -> dict[int, object]:
    """raw -> member for every member whose value the signal can carry (what ``sig.enum(raw)``
    returns, aliases resolved)."""
    out = {}
    for member in sig.enum.__members__.values():
        raw = int(member)
        if sig.raw_min <= raw <= sig.raw_max:
            out[raw] = sig.enum(raw)
    return out


class _Source:
    """The lines of one generated function and the constants it needs (bound as defaults)."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.consts: dict[str, object] = {}

    def const(self, stem: str, value: object) -> str:
        name = f"_{stem}{len(self.consts)}"
        self.consts[name] = value
        return name

    def emit(self, line: str, indent: int = 1) -> None:
        self.lines.append("    " * indent + line)

    def compile(self, name: str, arg: str, filename: str) -> Callable:
        params = ", ".join([arg] + [f"{k}={k}" for k in self.consts])
        text = "\n".join([f"def {name}({params}):", *self.lines]) + "\n"
        namespace: dict[str, object] = dict(self.consts)
        exec(compile(text, filename, "exec"), namespace)  # the source generated above, nothing else
        fn = namespace[name]
        fn.source = text  # for debugging and the tests
        return fn


def _emit_frame(src: _Source, can_id: int, length: int, data: str) -> None:
    """Lines that return ``Frame(can_id, data)``. The generated encoders only ever pass ``bytes``
    of the message's length, so ``Frame``'s own checks give the same answer every time: they run
    once here, and are then skipped if ``Frame`` is the plain slotted dataclass it is."""
    try:
        Frame(can_id, bytes(length))
    except FrameError:  # a table bug: let every encode raise it, as the reference does
        setters = None
    else:
        setters = _slot_setters(Frame, ("can_id", "data"), post_init_checked=True)
    frame = src.const("Frame", Frame)
    if setters is None:
        src.emit(f"return {frame}({can_id}, {data})")
        return
    new, set_id, set_data = (src.const(stem, fn) for stem, fn in (
        ("new", object.__new__), ("set", setters[0]), ("set", setters[1])))
    src.emit(f"f = {new}({frame})")
    src.emit(f"{set_id}(f, {can_id})")
    src.emit(f"{set_data}(f, {data})")
    src.emit("return f")


def _emit_raw(src: _Source, sig: Signal, value: str, raw: str) -> None:
    """Lines that check ``value`` (an expression) and leave the raw field, already masked and
    shifted into place, in the variable ``raw``; ``return None`` where the reference must decide."""
    kind, shift = sig.kind, f" << {sig.start}" if sig.start else ""
    if kind == "bool":
        src.emit(f"v = {value}")
        src.emit("if v is True:")
        src.emit(f"{raw} = {1 << sig.start}", 2)
        src.emit("elif v is False:")
        src.emit(f"{raw} = 0", 2)
        src.emit("else:")
        src.emit("return None", 2)
        return
    if kind == "physical":
        # The reference: q = float(value) / scale; |q| within the range +- half an LSB is rounded
        # (ties to even) and clamped; anything else (NaN included) is a saturation. Strictly
        # inside the interval, round(q) is already within raw_min..raw_max; the boundary itself
        # and everything outside go to the reference, which reports or refuses the saturation.
        src.emit(f"x = {value}")
        src.emit("if type(x) is not float:")
        src.emit("if type(x) is int or isinstance(x, float):", 2)
        src.emit("x = float(x)", 3)
        src.emit("else:", 2)
        src.emit("return None", 3)
        src.emit(f"q = x / {sig.scale!r}")
        src.emit(f"if not {sig.raw_min - 0.5!r} < q < {sig.raw_max + 0.5!r}:")
        src.emit("return None", 2)
        mask = f" & {sig.mask}" if sig.raw_min < 0 else ""
        src.emit(f"{raw} = (round(q){mask}){shift}")
        return
    src.emit(f"v = {value}")
    if kind == "enum":
        # a member of the signal's enum, or an int that is the value of one (the common inputs
        # the reference accepts); the table holds only the values the field can carry
        table = src.const("E", {raw: raw for raw in _enum_table(sig)})
        cls = src.const("C", sig.enum)
        src.emit(f"if type(v) is not int and type(v) is not {cls}:")
        src.emit("return None", 2)
        src.emit(f"v = {table}.get(v)")
        src.emit("if v is None:")
        src.emit("return None", 2)
    elif kind == "flags":  # a plain int or a member of the flag class, in range
        cls = src.const("C", sig.enum)
        src.emit("if type(v) is not int:")
        src.emit(f"if type(v) is not {cls}:", 2)
        src.emit("return None", 3)
        src.emit("v = v._value_", 2)
        src.emit(f"if not {sig.raw_min} <= v <= {sig.raw_max}:")
        src.emit("return None", 2)
    else:  # int: a plain int in range
        src.emit(f"if type(v) is not int or not {sig.raw_min} <= v <= {sig.raw_max}:")
        src.emit("return None", 2)
    mask = f" & {sig.mask}" if sig.raw_min < 0 else ""
    src.emit(f"{raw} = (v{mask}){shift}" if mask else f"{raw} = v{shift}")


def _compile_encoder(spec: MessageSpec) -> Encoder:
    src = _Source()
    raws = []
    for fld in spec.fields:
        if fld.array:
            n = len(fld.signals)
            src.emit(f"a = msg.{fld.attr}")
            src.emit(f"if (type(a) is not tuple and type(a) is not list) or len(a) != {n}:")
            src.emit("return None", 2)
            values = [f"a[{i}]" for i in range(n)]
        else:
            values = [f"msg.{fld.attr}"]
        for sig, value in zip(fld.signals, values, strict=True):
            raw = f"r{len(raws)}"
            _emit_raw(src, sig, value, raw)
            raws.append(raw)
    word = " | ".join(raws) or "0"
    _emit_frame(src, spec.can_id, spec.length, f"({word}).to_bytes({spec.length}, 'little')")
    return src.compile(f"encode_{spec.cls.__name__}", "msg", f"<fastpath encode {spec.name}>")


def _emit_value(src: _Source, sig: Signal, out: str) -> None:
    """Lines that leave the decoded value of ``sig`` (from the word ``w``) in ``out``, or
    ``return None`` where the reference raises."""
    field = f"w >> {sig.start} & {sig.mask}" if sig.start else f"w & {sig.mask}"
    if sig.kind == "bool":
        src.emit(f"{out} = (w & {1 << sig.start}) != 0")
        return
    if sig.kind == "enum" and not sig.signed:  # undefined or out of range: not in the table
        src.emit(f"{out} = {src.const('E', _enum_table(sig))}.get({field})")
        src.emit(f"if {out} is None:")
        src.emit("return None", 2)
        return
    src.emit(f"{out} = {field}")
    if sig.signed:
        src.emit(f"if {out} > {sig.mask >> 1}:")
        src.emit(f"{out} -= {1 << sig.length}", 2)
    if (sig.raw_min, sig.raw_max) != _full_range(sig):
        src.emit(f"if not {sig.raw_min} <= {out} <= {sig.raw_max}:")
        src.emit("return None", 2)
    if sig.kind == "physical":
        src.emit(f"{out} = {out} * {sig.scale!r}")
    elif sig.kind == "flags":
        src.emit(f"{out} = {src.const('C', sig.enum)}({out})")
    elif sig.kind == "enum":  # a signed enum (none in 1.0)
        src.emit(f"{out} = {src.const('E', _enum_table(sig))}.get({out})")
        src.emit(f"if {out} is None:")
        src.emit("return None", 2)


def _compile_decoder(spec: MessageSpec) -> Decoder:
    src = _Source()
    src.emit(f"if len(data) != {spec.length}:")
    src.emit("return None", 2)
    src.emit("w = int.from_bytes(data, 'little')")
    values: dict[str, str] = {}
    n = 0
    for fld in spec.fields:
        names = []
        for sig in fld.signals:
            out = f"v{n}"
            n += 1
            _emit_value(src, sig, out)
            names.append(out)
        values[fld.attr] = f"({', '.join(names)},)" if fld.array else names[0]
    cls = src.const("cls", spec.cls)
    setters = _slot_setters(spec.cls, tuple(values))
    if setters is None:  # keyword call, as the reference does
        args = ", ".join(f"{attr}={v}" for attr, v in values.items())
        src.emit(f"return {cls}({args})")
    else:  # a plain frozen slotted dataclass: set its slots, skipping __init__'s frozen-guard
        new = src.const("new", object.__new__)
        src.emit(f"o = {new}({cls})")
        for setter, value in zip(setters, values.values(), strict=True):
            src.emit(f"{src.const('set', setter)}(o, {value})")
        src.emit("return o")
    return src.compile(f"decode_{spec.cls.__name__}", "data", f"<fastpath decode {spec.name}>")


def compile_spec(spec: MessageSpec) -> tuple[Encoder, Decoder]:
    """The fast encoder (``msg -> Frame``) and decoder (``data -> message``) of one message; each
    returns ``None`` where the reference implementation must decide."""
    return _compile_encoder(spec), _compile_decoder(spec)


def _compile_table(table: tuple[MessageSpec, ...]) -> tuple[dict[type, Encoder], dict[int, Decoder]]:
    compiled = {spec: compile_spec(spec) for spec in table}
    return ({spec.cls: enc for spec, (enc, _) in compiled.items()},
            {spec.can_id: dec for spec, (_, dec) in compiled.items()})


#: message class -> fast encoder; CAN id -> fast decoder (see :func:`compile_spec`)
ENCODERS, DECODERS = _compile_table(TABLE)
