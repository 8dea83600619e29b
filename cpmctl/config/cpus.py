"""CPU sets as the config writes them: '' (leave the affinity alone), '1', '2,3', '0-3', or one of
the words 'first' / 'last' (the lowest / highest CPU this process may use).

The words let one shipped config pin the daemon's loop thread and the emulator apart on any
machine (docs/realtime.md): 'last' for the loop, 'first' for the emulator; on a one-CPU machine
both are CPU 0, which is the same as not pinning. Pure functions: the caller supplies the CPUs
the process may use (``os.sched_getaffinity(0)``).
"""

from __future__ import annotations

from collections.abc import Iterable

WORDS = ("first", "last")


def cpu_spec_error(spec: object) -> str | None:
    """Why ``spec`` is not a CPU set, or None (the config schema's rule)."""
    try:
        parse_cpus(spec, {0})
    except ValueError as err:
        return str(err)
    return None


def parse_cpus(spec: str | Iterable[int] | None, allowed: Iterable[int]) -> set[int]:
    """The CPUs ``spec`` names; the words resolve against ``allowed``. Raises ValueError."""
    if spec is None:
        return set()
    if isinstance(spec, str):
        text = spec.strip()
        if text in WORDS:
            usable = sorted(allowed)
            if not usable:
                raise ValueError(f"{text!r}: no CPU is available to this process")
            return {usable[0] if text == "first" else usable[-1]}
        out: set[int] = set()
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            lo, sep, hi = part.partition("-")
            if not lo.isdigit() or (sep and not hi.isdigit()):
                raise ValueError(f"must be CPU numbers like '1', '2,3' or '0-3', or 'first' or 'last', got {spec!r}")
            first, last = int(lo), int(hi) if sep else int(lo)
            if last < first:
                raise ValueError(f"range {part!r} is empty")
            out.update(range(first, last + 1))
        return out
    out = set()
    for c in spec:
        if isinstance(c, bool) or not isinstance(c, int) or c < 0:
            raise ValueError(f"CPU numbers must be integers >= 0, got {c!r}")
        out.add(c)
    return out
