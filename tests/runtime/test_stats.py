"""Loop statistics against NumPy's percentiles and histogram on known data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.runtime.stats import DISPLAY_EDGES_US, LINEAR_LIMIT_US, LatencyStats, LoopStats


def _filled(values_us) -> LatencyStats:
    s = LatencyStats()
    for v in values_us:
        s.add_us(float(v))
    return s


def _bin_width_bound(x_us: float) -> float:
    """The documented precision: < 1 us below 2 ms, < 4.4 % of |x| above (2**(1/16) - 1)."""
    return 1.0 if abs(x_us) < LINEAR_LIMIT_US else abs(x_us) * (2.0 ** (1 / 16) - 1.0) + 1e-9


DATASETS = {
    "exponential period error": np.random.default_rng(1).exponential(25.0, 20000),
    "execution time with a slow tail": np.concatenate(
        [np.random.default_rng(2).normal(35.0, 4.0, 9800), np.random.default_rng(3).uniform(2500, 40000, 200)]
    ),
    "signed jitter around 0": np.random.default_rng(4).normal(0.0, 80.0, 5000),
    "negative and far overruns": np.array([-3000.0, -12.5, 0.0, 0.25, 999.9, 1999.99, 2000.0, 7777.0, 5e7]),
}


@pytest.mark.parametrize("name", list(DATASETS))
@pytest.mark.parametrize("p", [0.5, 0.9, 0.99, 1.0])
def test_percentiles_bound_numpys_inverted_cdf_from_above(name, p):
    x = DATASETS[name]
    s = _filled(x)
    truth = float(np.percentile(x, 100 * p, method="inverted_cdf"))
    (got,) = s.percentiles((p,))
    assert truth <= got <= truth + _bin_width_bound(truth)
    assert got <= x.max()  # clamped to the exact max


@pytest.mark.parametrize("name", list(DATASETS))
def test_exact_max_min_mean_count(name):
    x = DATASETS[name]
    snap = _filled(x).snapshot()
    assert snap["count"] == len(x)
    assert snap["max_us"] == pytest.approx(x.max(), rel=0, abs=0)
    assert snap["min_us"] == x.min()
    assert snap["mean_us"] == pytest.approx(x.mean(), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("name", list(DATASETS))
def test_display_histogram_matches_numpy_histogram(name):
    x = DATASETS[name]
    h = _filled(x).snapshot()["histogram"]
    edges = np.array([-np.inf, *DISPLAY_EDGES_US, np.inf])
    # numpy's bins are [a, b) except the last; our coarse bins are [a, b) throughout
    expected = [int(((x >= lo) & (x < hi)).sum()) for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    assert h["edges_us"] == list(DISPLAY_EDGES_US)
    assert h["counts"] == expected
    assert sum(h["counts"]) == len(x)


def test_seconds_and_nanoseconds_are_microseconds():
    s = LatencyStats()
    s.add(12e-6)
    s.add_ns(30_000)
    s.add_ns(-4_000)
    snap = s.snapshot()
    assert (snap["min_us"], snap["max_us"], snap["count"]) == (-4.0, 30.0, 3)
    assert s.percentiles((0.5,)) == [12.0 + 1.0]  # 12 us lies in the bin [12, 13)


def test_empty_statistics_are_null_not_nan():
    snap = LatencyStats().snapshot()
    assert snap["count"] == 0
    assert snap["p50_us"] is None and snap["p99_us"] is None and snap["max_us"] is None and snap["mean_us"] is None
    assert sum(snap["histogram"]["counts"]) == 0


def test_non_finite_samples_are_ignored_and_bad_fractions_refused():
    s = _filled([1.0, math.nan, math.inf, 2.0])
    assert s.snapshot()["count"] == 2
    with pytest.raises(ValueError, match="fraction"):
        s.percentiles((99.0,))


def test_reset_forgets_everything():
    s = _filled([5.0, 6.0])
    s.reset()
    assert s.snapshot()["count"] == 0 and s.snapshot()["max_us"] is None


def test_loop_status_has_the_interface_contract_keys():
    ls = LoopStats(1000.0)
    for k in range(1000):
        ls.add_cycle(period_error_ns=1000 * (k % 10), exec_ns=20_000 + 10 * k)
    ls.add_missed(3)
    ls.add_missed(0)
    st = ls.status()
    assert st["rate_hz"] == 1000.0
    assert st["missed_cycles"] == 3 and st["overruns"] == 1 and st["cycles"] == 1000
    # period errors 0..9 us, 100 each: the 99th percentile is 9 us, reported as its bin's upper edge
    assert 9.0 <= st["period_error_us_p99"] <= 9.0 + 1.0
    assert st["period_error_us_max"] == 9.0
    exec_us = 20.0 + 0.01 * np.arange(1000)
    truth = float(np.percentile(exec_us, 99, method="inverted_cdf"))
    assert truth <= st["exec_us_p99"] <= truth + 1.0
    assert st["exec"]["count"] == 1000


def test_loop_stats_reject_a_bad_rate():
    with pytest.raises(ValueError, match="rate_hz"):
        LoopStats(0.0)


def test_loop_totals_are_the_percentiles_of_spinning_and_sleeping_cycles_together():
    # the status reads the totals without merging the histograms (stats.group_percentiles): the
    # figures must be those of all samples together, checked against NumPy on the concatenation
    rng = np.random.default_rng(7)
    spin_pe, sleep_pe = rng.exponential(8.0, 3000), rng.uniform(150.0, 900.0, 700)  # us
    spin_ex, sleep_ex = rng.normal(180.0, 20.0, 3000), np.concatenate([rng.normal(60.0, 5.0, 690), [3500.0] * 10])
    ls = LoopStats(1000.0)
    for pe, ex in zip(spin_pe, spin_ex, strict=True):
        ls.add_cycle(int(pe * 1e3), int(ex * 1e3), True, int(ex * 1e3))
    for pe, ex in zip(sleep_pe, sleep_ex, strict=True):
        ls.add_cycle(int(pe * 1e3), int(ex * 1e3), False, int(ex * 1e3))
    st = ls.status()
    for key, spin, sleep in (("period_error_us", spin_pe, sleep_pe), ("exec_us", spin_ex, sleep_ex),
                             ("exec_cpu_us", spin_ex, sleep_ex)):
        x = np.floor(np.concatenate([spin, sleep]) * 1e3) / 1e3  # the ns the loop passed
        for p in (50, 99):
            truth = float(np.percentile(x, p, method="inverted_cdf"))
            assert truth <= st[f"{key}_p{p}"] <= truth + _bin_width_bound(truth), (key, p)
    assert st["exec"]["count"] == 3700 and st["exec"]["max_us"] == pytest.approx(3500.0)
    assert st["period_error"]["mean_us"] == pytest.approx(np.concatenate([spin_pe, sleep_pe]).mean(), rel=1e-4)
    merged = ls.exec_time  # the explicit merge agrees
    assert merged.percentiles((0.5, 0.99)) == [st["exec_us_p50"], st["exec_us_p99"]]
