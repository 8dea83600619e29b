"""The vocabulary of the message table: signals, fields and message specifications.

A *signal* is one bit field of a frame, exactly as a DBC file describes it: start bit, length,
Intel (little-endian) byte order, signedness, scale (SI units per LSB), unit, and the raw range
the encoder saturates to. Bit ``n`` is bit ``n % 8`` of data byte ``n // 8``; a signal starting
at bit ``s`` of length ``L`` is bits ``s .. s+L-1`` of the frame read as one little-endian
integer. A *field* maps one attribute of a message dataclass to one signal, or to a tuple of
signals for an array attribute such as ``VoltageCommand.u``.

Signal kinds:

``physical``  a real number in SI units; raw = round(value / scale). ``encode`` saturates
              out-of-range and non-finite values (NaN -> raw 0, +-inf -> the nearest limit)
              and reports it; ``encode(strict=True)`` raises instead.
``int``       a counter or sequence number; out of range is always an error (never wrapped).
``bool``      one bit.
``enum``      an IntEnum; undefined values are an error.
``flags``     an IntFlag bit field; undefined bits are kept (a newer minor version may use them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

KINDS = ("physical", "int", "bool", "enum", "flags")


@dataclass(frozen=True)
class Signal:
    """One bit field of a frame (one DBC ``SG_`` line)."""

    name: str
    start: int  # LSB position, Intel byte order
    length: int  # bits
    kind: str = "int"
    signed: bool = False
    scale: float = 1.0  # SI units per LSB
    unit: str = ""
    raw_min: int | None = None  # defaults to the full range of (length, signed)
    raw_max: int | None = None
    enum: type[IntEnum] | type[IntFlag] | None = None
    comment: str = ""
    mask: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"signal {self.name}: kind must be one of {KINDS}, got {self.kind!r}")
        if self.length < 1 or self.start < 0:
            raise ValueError(f"signal {self.name}: bad start/length {self.start}/{self.length}")
        if self.kind in ("enum", "flags") and self.enum is None:
            raise ValueError(f"signal {self.name}: kind {self.kind} needs an enum class")
        if self.kind == "bool" and (self.length != 1 or self.signed):
            raise ValueError(f"signal {self.name}: a bool is one unsigned bit")
        if self.kind != "physical" and self.scale != 1.0:
            raise ValueError(f"signal {self.name}: only physical signals are scaled")
        full_min = -(1 << (self.length - 1)) if self.signed else 0
        full_max = (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1
        lo = full_min if self.raw_min is None else self.raw_min
        hi = full_max if self.raw_max is None else self.raw_max
        if not full_min <= lo <= hi <= full_max:
            raise ValueError(f"signal {self.name}: raw range {lo}..{hi} exceeds the bit field")
        object.__setattr__(self, "raw_min", lo)
        object.__setattr__(self, "raw_max", hi)
        object.__setattr__(self, "mask", (1 << self.length) - 1)

    @property
    def physical_min(self) -> float:
        return self.raw_min * self.scale

    @property
    def physical_max(self) -> float:
        return self.raw_max * self.scale


@dataclass(frozen=True)
class Field:
    """One attribute of a message dataclass and the signal(s) that carry it on the wire."""

    attr: str
    signals: tuple[Signal, ...]
    array: bool = False  # True: the attribute is a tuple, one element per signal


def scalar(attr: str, signal: Signal) -> Field:
    return Field(attr, (signal,))


def array(attr: str, signals: tuple[Signal, ...] | list[Signal]) -> Field:
    return Field(attr, tuple(signals), array=True)


@dataclass(frozen=True)
class MessageSpec:
    """Everything the protocol says about one message: the single source of truth."""

    msg_id: IntEnum  # MsgId member: CAN id and name
    cls: type  # the frozen dataclass the codec builds
    length: int  # data length code (bytes); frames of any other length are refused
    sender: str  # DBC node: "CPM_HOST" (controller) or "CPM_FW" (firmware)
    rate: str  # when it is sent, for SPEC.md and the DBC comment
    comment: str
    fields: tuple[Field, ...]
    cycle_time_ms: int = 0  # period of a cyclic message [ms] (DBC GenMsgCycleTime); 0 = event-driven

    def __post_init__(self) -> None:
        used = 0
        for sig in self.signals:
            bits = ((1 << sig.length) - 1) << sig.start
            if used & bits:
                raise ValueError(f"{self.name}: signal {sig.name} overlaps another signal")
            if sig.start + sig.length > 8 * self.length:
                raise ValueError(f"{self.name}: signal {sig.name} does not fit {self.length} bytes")
            used |= bits
        object.__setattr__(self, "_used_bits", used)

    @property
    def name(self) -> str:
        return self.msg_id.name

    @property
    def can_id(self) -> int:
        return int(self.msg_id)

    @property
    def signals(self) -> tuple[Signal, ...]:
        return tuple(sig for f in self.fields for sig in f.signals)

    @property
    def receiver(self) -> str:
        return "CPM_FW" if self.sender == "CPM_HOST" else "CPM_HOST"
