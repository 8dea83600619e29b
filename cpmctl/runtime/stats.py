"""Loop statistics: period error and execution time, accumulated without allocation.

:class:`LatencyStats` keeps a fixed histogram (preallocated at construction) plus exact count,
sum, min and max. Adding a sample is a few integer operations and two counter increments
(about 0.5 us); :meth:`LatencyStats.snapshot` costs about 10 us (it scans only the fine bins of
the coarse bin that holds each percentile), fine for the status thread or the loop's periodic
status publication.

Bins, for the magnitude |x| in microseconds, mirrored for negative values:

* ``0 <= |x| < 2000 us``: 1 us wide (``[k, k + 1)``);
* ``2000 us <= |x| < 2000 * 2**13 us`` (16.4 s): 16 log-spaced bins per octave (4.4 % wide);
* beyond: one overflow bin.

Precision of the percentiles: ``percentile(p)`` is the p-quantile of the samples as the order
statistic of rank ``ceil(p * n)`` (NumPy's ``method="inverted_cdf"``), reported as the UPPER
edge of the bin that holds it, clamped to the exact max. So the reported value is never below
the true one, and above it by less than 1 us below 2 ms, by less than 4.4 % up to 16 s, and
exactly the max in the overflow bin.
"""

from __future__ import annotations

import bisect
import itertools
import math

import numpy as np

LINEAR_LIMIT_US = 2000  # 1 us bins below this
LOG_BINS_PER_OCTAVE = 16
LOG_OCTAVES = 13
_N_LOG = LOG_BINS_PER_OCTAVE * LOG_OCTAVES
BINS_PER_SIGN = LINEAR_LIMIT_US + _N_LOG + 1  # + overflow
N_BINS = 2 * BINS_PER_SIGN
_LOG_SCALE = LOG_BINS_PER_OCTAVE / math.log(2.0)

# Coarse bins for display (status): counts of x < 0, then [e_k, e_k+1) us, then >= the last edge.
# Every edge is a fine-bin edge, so the coarse counts are exact.
DISPLAY_EDGES_US = (0, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 4000, 8000, 16000)


def _magnitude_bin(a_us: float) -> int:
    """Fine bin of a magnitude |x| >= 0 [us] within one sign."""
    if a_us < LINEAR_LIMIT_US:
        return int(a_us)
    # + 1e-9: a value exactly on a log edge (2000 * 2**j) lands in the bin above it despite rounding
    k = int(math.log(a_us / LINEAR_LIMIT_US) * _LOG_SCALE + 1e-9)
    return LINEAR_LIMIT_US + k if k < _N_LOG else BINS_PER_SIGN - 1


def bin_index(x_us: float) -> int:
    """Index into the histogram of a value x [us]; monotone non-decreasing in x."""
    if x_us >= 0.0:
        return BINS_PER_SIGN + _magnitude_bin(x_us)
    return BINS_PER_SIGN - 1 - _magnitude_bin(-x_us)


def _magnitude_edges() -> np.ndarray:
    """Lower edges of the magnitude bins [us], plus the overflow bin's lower edge."""
    lin = np.arange(LINEAR_LIMIT_US, dtype=np.float64)
    logs = LINEAR_LIMIT_US * 2.0 ** (np.arange(_N_LOG + 1) / LOG_BINS_PER_OCTAVE)
    return np.concatenate([lin, logs])  # BINS_PER_SIGN lower edges, the last one = overflow's


_MAG_LO = _magnitude_edges()
_MAG_HI = np.append(_MAG_LO[1:], np.inf)
# Upper edge (towards +inf) of every fine bin over the signed axis.
UPPER_EDGES_US = np.concatenate([-_MAG_LO[::-1], _MAG_HI])
# The coarse (display) bins: 0 = below the first edge, k = [edge_k-1, edge_k), last = above.
_DISPLAY_CUTS = [bin_index(float(e)) for e in DISPLAY_EDGES_US]  # first fine bin of each edge
_COARSE_LO = [0, *_DISPLAY_CUTS]  # fine-bin range [lo, hi) of each coarse bin
_COARSE_HI = [*_DISPLAY_CUTS, N_BINS]
_COARSE_OF = np.searchsorted(np.array(_DISPLAY_CUTS), np.arange(N_BINS), side="right").tolist()


class LatencyStats:
    """Accumulator of one timing quantity (e.g. period error) in seconds or nanoseconds.

    Two levels: the fine bins (a preallocated NumPy array) and the coarse display bins (a short
    list). A percentile finds its coarse bin first, then scans only that bin's fine bins, so a
    snapshot costs a few microseconds. Not locked: one thread adds, others may snapshot.
    """

    __slots__ = ("name", "_counts", "_coarse", "count", "sum_us", "min_us", "max_us")

    def __init__(self, name: str = ""):
        self.name = name
        self._counts = np.zeros(N_BINS, dtype=np.int64)
        self._coarse = [0] * (len(DISPLAY_EDGES_US) + 1)
        self.reset()

    def reset(self) -> None:
        self._counts[:] = 0
        self._coarse[:] = [0] * len(self._coarse)
        self.count = 0
        self.sum_us = 0.0
        self.min_us = math.inf
        self.max_us = -math.inf

    def add_us(self, x_us: float) -> None:
        """Add one sample [us]. Non-finite samples are ignored."""
        if not math.isfinite(x_us):
            return
        i = bin_index(x_us)
        self._counts[i] += 1
        self._coarse[_COARSE_OF[i]] += 1
        self.count += 1
        self.sum_us += x_us
        if x_us > self.max_us:
            self.max_us = x_us
        if x_us < self.min_us:
            self.min_us = x_us

    def add(self, seconds: float) -> None:
        """Add one sample [s]."""
        self.add_us(seconds * 1e6)

    def add_ns(self, ns: int) -> None:
        """Add one sample [ns] (from ``time.monotonic_ns()`` differences)."""
        self.add_us(ns * 1e-3)

    @classmethod
    def merged(cls, name: str, parts) -> LatencyStats:
        """A new accumulator holding every sample of ``parts`` (exact: the bins are the same)."""
        m = cls(name)
        m._coarse[:] = _group_coarse(parts)
        for p in parts:
            m._counts += p._counts
            m.count += p.count
            m.sum_us += p.sum_us
            m.min_us = min(m.min_us, p.min_us)
            m.max_us = max(m.max_us, p.max_us)
        return m

    def histogram(self) -> np.ndarray:
        """A copy of the fine histogram (N_BINS counts; bin i covers up to UPPER_EDGES_US[i])."""
        return self._counts.copy()

    def percentiles(self, ps: tuple[float, ...]) -> list[float]:
        """Percentiles [us] for fractions ``ps`` in (0, 1]; NaN when empty. See the module doc."""
        return group_percentiles((self,), ps)

    def display_histogram(self) -> dict:
        """Coarse histogram: ``{"edges_us": [...], "counts": [...]}`` with len(counts) = len(edges) + 1."""
        return {"edges_us": list(DISPLAY_EDGES_US), "counts": list(self._coarse)}

    def snapshot(self) -> dict:
        """p50, p99, max, mean, min [us], count and the coarse histogram, as plain JSON types.

        Statistics of an empty accumulator are None (JSON null), never NaN. Costs a few
        microseconds: safe to call from the status thread or, now and then, from the loop.
        """
        return group_snapshot((self,))


def _group_coarse(parts) -> list[int]:
    """The coarse (display) counts of the accumulators ``parts`` together."""
    coarse = [0] * (len(DISPLAY_EDGES_US) + 1)
    for q in parts:
        for i, c in enumerate(q._coarse):
            coarse[i] += c
    return coarse


def group_percentiles(parts, ps: tuple[float, ...], coarse: list[int] | None = None) -> list[float]:
    """Percentiles [us] of every sample of the accumulators ``parts`` together (NaN when empty),
    exactly those of :meth:`LatencyStats.merged` (the bins are the same) without building the
    merge: the coarse counts say which coarse bin holds the rank, and only that bin's fine
    counts are summed and scanned. The status thread reads the loop's totals this way, in tens of
    microseconds instead of three full-histogram merges."""
    if coarse is None:
        coarse = _group_coarse(parts)
    cum_coarse = list(itertools.accumulate(coarse))
    n = cum_coarse[-1]
    top = max(q.max_us for q in parts)
    out = []
    for p in ps:
        if not 0.0 < p <= 1.0:
            raise ValueError(f"percentile fraction must be in (0, 1], got {p}")
        if n == 0:
            out.append(math.nan)
            continue
        rank = max(1, math.ceil(p * n - 1e-9))
        c = bisect.bisect_left(cum_coarse, rank)  # the first coarse bin whose running count reaches rank
        below = cum_coarse[c - 1] if c else 0
        lo, hi = _COARSE_LO[c], _COARSE_HI[c]
        counts = parts[0]._counts[lo:hi]
        for q in parts[1:]:
            counts = counts + q._counts[lo:hi]
        j = lo + min(int(counts.cumsum().searchsorted(rank - below, side="left")), hi - lo - 1)
        out.append(float(min(UPPER_EDGES_US[j], top)))  # clamp: never above the exact max
    return out


def group_snapshot(parts) -> dict:
    """:meth:`LatencyStats.snapshot` of the accumulators ``parts`` together (see
    :func:`group_percentiles`)."""
    coarse = _group_coarse(parts)
    p50, p99 = group_percentiles(parts, (0.5, 0.99), coarse)
    count = sum(q.count for q in parts)
    return {
        "count": sum(coarse),
        "p50_us": _json_num(p50),
        "p99_us": _json_num(p99),
        "max_us": _json_num(max(q.max_us for q in parts)),
        "min_us": _json_num(min(q.min_us for q in parts)),
        "mean_us": _json_num(sum(q.sum_us for q in parts) / count) if count else None,
        "histogram": {"edges_us": list(DISPLAY_EDGES_US), "counts": coarse},
    }


def _json_num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


class LoopStats:
    """Statistics of the fixed-rate loop: period error, execution time, missed cycles.

    The loop calls :meth:`add_cycle` once per executed cycle and :meth:`add_missed` for the
    periods it skipped; the status thread calls :meth:`status`. A cycle's samples go into the
    accumulators of its kind of wait only (``spinning`` or ``sleeping``: 3 samples per cycle); the
    totals (:attr:`period_error`, :attr:`exec_time`, :attr:`exec_cpu`) are their exact merge,
    built when read (by the status thread, never the loop).
    """

    def __init__(self, rate_hz: float):
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.rate_hz = float(rate_hz)
        # per kind of wait: the full spin budget, or less (see runtime/loop.py); exec_cpu is the
        # thread's CPU time of the cycle
        self.spinning = (LatencyStats("period_error_spinning"), LatencyStats("exec_time_spinning"),
                         LatencyStats("exec_cpu_spinning"))
        self.sleeping = (LatencyStats("period_error_sleeping"), LatencyStats("exec_time_sleeping"),
                         LatencyStats("exec_cpu_sleeping"))
        self.cycles = 0
        self.missed_cycles = 0
        self.overruns = 0  # cycles whose execution ran past the next deadline

    def add_cycle(self, period_error_ns: int, exec_ns: int, spun: bool = True, cpu_ns: int | None = None) -> None:
        """One executed cycle: wake-up minus deadline, and its execution time [ns]; ``spun``:
        it was waited for with the loop's full spin budget (else it mostly slept); ``cpu_ns``:
        the CPU time the thread spent on it, if measured."""
        self.cycles += 1
        pe, ex, cpu = self.spinning if spun else self.sleeping
        pe.add_ns(period_error_ns)
        ex.add_ns(exec_ns)
        if cpu_ns is not None:
            cpu.add_ns(cpu_ns)

    @property
    def period_error(self) -> LatencyStats:
        """Wake-up minus deadline of every cycle (a merge: read it from the status thread)."""
        return LatencyStats.merged("period_error", (self.spinning[0], self.sleeping[0]))

    @property
    def exec_time(self) -> LatencyStats:
        """Execution time of every cycle, wall clock."""
        return LatencyStats.merged("exec_time", (self.spinning[1], self.sleeping[1]))

    @property
    def exec_cpu(self) -> LatencyStats:
        """The thread's CPU time of every cycle that measured it."""
        return LatencyStats.merged("exec_cpu", (self.spinning[2], self.sleeping[2]))

    def add_missed(self, n: int) -> None:
        """``n`` periods skipped by the overrun policy (one overrun event)."""
        if n > 0:
            self.missed_cycles += n
            self.overruns += 1

    def reset(self) -> None:
        for acc in (*self.spinning, *self.sleeping):
            acc.reset()
        self.cycles = self.missed_cycles = self.overruns = 0

    def status(self) -> dict:
        """The ``loop`` object of the daemon's status (interface contract keys first)."""
        sp, sl = self.spinning, self.sleeping
        pe = group_snapshot((sp[0], sl[0]))  # the totals, without merging the histograms
        ex = group_snapshot((sp[1], sl[1]))
        cpu50, cpu99 = group_percentiles((sp[2], sl[2]), (0.5, 0.99))
        return {
            "rate_hz": self.rate_hz,
            "period_error_us_p99": pe["p99_us"],
            "exec_us_p99": ex["p99_us"],
            "missed_cycles": self.missed_cycles,
            "period_error_us_p50": pe["p50_us"],
            "period_error_us_max": pe["max_us"],
            "exec_us_p50": ex["p50_us"],
            "exec_us_max": ex["max_us"],
            "exec_cpu_us_p50": _json_num(cpu50),
            "exec_cpu_us_p99": _json_num(cpu99),
            "cycles": self.cycles,
            "overruns": self.overruns,
            "period_error": pe,
            "exec": ex,
            "spinning": _summary(*self.spinning),
            "sleeping": _summary(*self.sleeping),
        }


def _summary(pe: LatencyStats, ex: LatencyStats, cpu: LatencyStats) -> dict:
    """The headline figures of one kind of cycle (``spinning`` / ``sleeping`` in the status)."""
    (pe50, pe99), (ex50, ex99) = pe.percentiles((0.5, 0.99)), ex.percentiles((0.5, 0.99))
    cpu50, cpu99 = cpu.percentiles((0.5, 0.99))
    return {"cycles": pe.count, "period_error_us_p50": _json_num(pe50), "period_error_us_p99": _json_num(pe99),
            "period_error_us_max": _json_num(pe.max_us), "exec_us_p50": _json_num(ex50),
            "exec_us_p99": _json_num(ex99), "exec_us_max": _json_num(ex.max_us),
            "exec_cpu_us_p50": _json_num(cpu50), "exec_cpu_us_p99": _json_num(cpu99)}
