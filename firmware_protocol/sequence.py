"""Sequence numbers mod 2^k: "newest wins"; stale, duplicate and reordered frames are dropped and
counted. Pure, no I/O, no clock (SPEC.md, "Sequence numbers").

``b`` is newer than ``a`` when ``0 < (b - a) mod 2^k < 2^(k-1)``: at most 127 cycles ahead for
k = 8. A distance of exactly 2^(k-1) is ambiguous and treated as not newer.
"""

from __future__ import annotations

from .messages import SEQ_BITS


def next_seq(seq: int, bits: int = SEQ_BITS) -> int:
    """The sequence number after ``seq``."""
    return (seq + 1) & ((1 << bits) - 1)


def seq_distance(newer: int, older: int, bits: int = SEQ_BITS) -> int:
    """(newer - older) mod 2^bits."""
    return (newer - older) & ((1 << bits) - 1)


def is_newer(seq: int, than: int, bits: int = SEQ_BITS) -> bool:
    """True if ``seq`` comes after ``than`` in mod-2^bits order."""
    return 0 < seq_distance(seq, than, bits) < (1 << (bits - 1))


class SequenceTracker:
    """Accept a frame only if its sequence number is newer than the newest accepted one.

    Counters: ``accepted``; ``duplicate`` (same seq again); ``stale`` (older than the newest:
    a late or reordered frame); ``lost`` (sequence numbers skipped between accepted frames);
    ``resync`` (see below).

    Resynchronisation: if the sender restarts, its numbers may look old. After ``resync_after``
    consecutive rejected frames whose numbers are themselves strictly increasing (a new stream,
    not a replay of one old frame), the tracker adopts the new stream. ``reset()`` forgets the
    history; the next frame is then accepted whatever its number.
    """

    __slots__ = ("bits", "resync_after", "last", "counters", "_run_last", "_run")

    def __init__(self, bits: int = SEQ_BITS, resync_after: int = 16):
        if not 2 <= bits <= 32:
            raise ValueError(f"SequenceTracker.bits: must be in 2..32 ({bits!r})")
        if resync_after < 1:
            raise ValueError(f"SequenceTracker.resync_after: must be >= 1 ({resync_after!r})")
        self.bits = bits
        self.resync_after = resync_after
        self.last: int | None = None
        self.counters = {"accepted": 0, "duplicate": 0, "stale": 0, "lost": 0, "resync": 0}
        self._run_last: int | None = None
        self._run = 0

    def reset(self) -> None:
        self.last = None
        self._run_last = None
        self._run = 0

    def accept(self, seq: int) -> bool:
        """True: ``seq`` is the newest; use the frame. False: drop it (counted)."""
        mask = (1 << self.bits) - 1
        if not 0 <= seq <= mask:
            raise ValueError(f"SequenceTracker.accept: seq must be in 0..{mask} ({seq!r})")
        c = self.counters
        last = self.last
        if last is None:
            self._take(seq)
            return True
        d = (seq - last) & mask
        if 0 < d < (1 << (self.bits - 1)):
            c["lost"] += d - 1
            self._take(seq)
            return True
        if d == 0:
            c["duplicate"] += 1
            self._run = 0
            return False
        if self._run_last is not None and is_newer(seq, self._run_last, self.bits):
            self._run += 1
        else:
            self._run = 1
        self._run_last = seq
        if self._run >= self.resync_after:
            c["resync"] += 1
            self._take(seq)
            return True
        c["stale"] += 1
        return False

    def _take(self, seq: int) -> None:
        self.counters["accepted"] += 1
        self.last = seq
        self._run_last = None
        self._run = 0
