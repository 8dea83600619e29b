"""A small declarative schema: YAML mappings -> frozen, validated dataclasses.

Each config section is a frozen dataclass whose fields carry their rule and unit in
``dataclasses.field(metadata=...)`` (see :func:`param`). :func:`build` walks the dataclass,
checks every key and value, and raises :class:`~cpmctl.errors.ConfigError` naming the file, the
key path and the rule. Unknown keys are errors. A section may define ``_check(self, err)`` for
rules across fields; it calls ``err(key, rule)`` to fail. Nothing is returned until every check
has passed, so a half-loaded config can never be used.

Supported field types: float, int, bool, str, tuple[float, ...] (fixed length from metadata
``shape``), nested dataclasses, ``dict[str, Dataclass]`` (named entries, e.g. paths), and a
:func:`tagged` union: a mapping whose tag key (e.g. ``kind``) picks the dataclass it is built as.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from cpmctl.errors import ConfigError

T = TypeVar("T")
Rule = Callable[[Any], "str | None"]


def param(
    *,
    unit: str = "",
    doc: str = "",
    rule: Rule | None = None,
    shape: tuple[int, ...] | None = None,
    default: Any = dataclasses.MISSING,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """Declare a config field with its unit, its rule and (for arrays) its shape."""
    md = {"unit": unit, "doc": doc, "rule": rule, "shape": shape, "choices": choices}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=md)
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults are not allowed")
    return dataclasses.field(default=default, metadata=md)


# --- rules: each returns None when the value is fine, else the rule text ----------------------
def gt(bound: float) -> Rule:
    return lambda v: None if v > bound else f"must be > {bound:g}, got {_fmt(v)}"


def ge(bound: float) -> Rule:
    return lambda v: None if v >= bound else f"must be >= {bound:g}, got {_fmt(v)}"


def between(lo: float, hi: float) -> Rule:
    return lambda v: None if lo <= v <= hi else f"must be in [{lo:g}, {hi:g}], got {_fmt(v)}"


def each(rule: Rule) -> Rule:
    """Apply a scalar rule to every element of an array value."""

    def check(v: Any) -> str | None:
        flat = _flatten(v)
        for i, x in enumerate(flat):
            msg = rule(x)
            if msg:
                return f"element {i}: {msg}"
        return None

    return check


def _flatten(v: Any) -> list[Any]:
    if isinstance(v, tuple):
        out: list[Any] = []
        for x in v:
            out.extend(_flatten(x))
        return out
    return [v]


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return repr(v)


class _Tagged:
    def __init__(self, key: str, variants: Mapping[str, type], default: str):
        self.key, self.variants, self.default = key, variants, default


def tagged(key: str, variants: Mapping[str, type], default: str) -> Any:
    """A type for a field (or ``dict[str, ...]`` entry) built as ``variants[value[key]]``; a mapping
    without ``key`` is the ``default`` variant. Each variant declares ``key`` itself (with choices)."""
    return _Tagged(key, variants, default)


# --- the walker --------------------------------------------------------------------------------
class _Ctx:
    def __init__(self, file: str):
        self.file = file

    def fail(self, path: str, rule: str) -> typing.NoReturn:
        raise ConfigError(self.file, path, rule)


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _type_name(v: Any) -> str:
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean"}.get(type(v), type(v).__name__)


def _scalar(ctx: _Ctx, path: str, tp: type, v: Any) -> Any:
    if tp is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            hint = ""
            if isinstance(v, str) and _looks_numeric(v):
                hint = " (YAML 1.1 reads an exponent without a sign as text: write e.g. 5.0e+7)"
            ctx.fail(path, f"must be a number, got {_type_name(v)} {v!r}{hint}")
        f = float(v)
        if not math.isfinite(f):
            ctx.fail(path, f"must be finite, got {v!r}")
        return f
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            ctx.fail(path, f"must be an integer, got {_type_name(v)} {v!r}")
        return int(v)
    if tp is bool:
        if not isinstance(v, bool):
            ctx.fail(path, f"must be true or false, got {v!r}")
        return v
    if tp is str:
        if not isinstance(v, str):
            ctx.fail(path, f"must be a string, got {_type_name(v)} {v!r}")
        return v
    raise TypeError(f"unsupported schema type {tp!r}")


def _array(ctx: _Ctx, path: str, shape: tuple[int, ...], v: Any) -> tuple:
    if not isinstance(v, (list, tuple)):
        ctx.fail(path, f"must be a list of {shape[0]}, got {_type_name(v)} {v!r}")
    if len(v) != shape[0]:
        dims = "x".join(str(s) for s in shape)
        ctx.fail(path, f"must have shape {dims}, got {len(v)} entries")
    if len(shape) == 1:
        return tuple(_scalar(ctx, _join(path, i), float, x) for i, x in enumerate(v))
    return tuple(_array(ctx, _join(path, i), shape[1:], x) for i, x in enumerate(v))


def _value(ctx: _Ctx, path: str, tp: Any, md: Mapping[str, Any], v: Any) -> Any:
    origin = typing.get_origin(tp)
    if isinstance(tp, _Tagged):
        if not isinstance(v, dict):
            ctx.fail(path, f"must be a mapping, got {_type_name(v)}")
        tag = v.get(tp.key, tp.default)
        if not isinstance(tag, str) or tag not in tp.variants:
            ctx.fail(_join(path, tp.key), f"must be one of {', '.join(tp.variants)}; got {tag!r}")
        return _build(ctx, path, tp.variants[tag], v)
    if dataclasses.is_dataclass(tp):
        return _build(ctx, path, tp, v)
    if origin is dict:
        _, vt = typing.get_args(tp)
        if not isinstance(v, dict):
            ctx.fail(path, f"must be a mapping of named entries, got {_type_name(v)}")
        if not v:
            ctx.fail(path, "must name at least one entry")
        out = {}
        for k, item in v.items():
            if not isinstance(k, str):
                ctx.fail(path, f"entry names must be strings, got {k!r}")
            out[k] = _value(ctx, _join(path, k), vt, {}, item)
        return types.MappingProxyType(out)
    if origin is tuple:
        shape = md.get("shape")
        if shape is None:
            raise TypeError(f"{path}: tuple field needs a shape")
        val = _array(ctx, path, shape, v)
    else:
        val = _scalar(ctx, path, tp, v)
    choices = md.get("choices")
    if choices and val not in choices:
        ctx.fail(path, f"must be one of {', '.join(choices)}; got {val!r}")
    rule = md.get("rule")
    if rule is not None:
        msg = rule(val)
        if msg:
            ctx.fail(path, msg)
    return val


def _build(ctx: _Ctx, path: str, cls: type[T], data: Any) -> T:
    if not isinstance(data, dict):
        ctx.fail(path or "(top level)", f"must be a mapping, got {_type_name(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in fields:
            near = ", ".join(sorted(fields))
            ctx.fail(_join(path, str(key)), f"unknown key {key!r} (expected one of: {near})")
    kwargs = {}
    for name, f in fields.items():
        if name not in data:
            if f.default is not dataclasses.MISSING:
                continue
            ctx.fail(_join(path, name), "missing required key")
        kwargs[name] = _value(ctx, _join(path, name), hints[name], f.metadata, data[name])
    obj = cls(**kwargs)
    check = getattr(obj, "_check", None)
    if check is not None:
        check(lambda key, rule: ctx.fail(_join(path, key) if key else path, rule))
    return obj


def build(cls: type[T], data: Any, file: str) -> T:
    """Validate ``data`` (parsed YAML) against the dataclass ``cls``; ``file`` names the source."""
    return _build(_Ctx(file), "", cls, data)


def describe(cls: type, prefix: str = "") -> list[tuple[str, str, str]]:
    """(key path, unit, doc) for every field: the schema as documentation."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        key = _join(prefix, f.name)
        if dataclasses.is_dataclass(tp):
            rows.extend(describe(tp, key))  # type: ignore[arg-type]
        else:
            rows.append((key, f.metadata.get("unit", ""), f.metadata.get("doc", "")))
    return rows
