"""The cycle floor (cpmctl/bench/cycle_floor.py): what the machine adds to a cycle of fixed work, a
pty write and a poll, measured the way the daemon's loop waits. A benchmark, so nothing here
judges the numbers; it checks that each part is measured, cycle by cycle, and that the bench
leaves its process as it found it."""

from __future__ import annotations

import os

import pytest

from cpmctl.bench.cycle_floor import measure_cycle_floor


def test_the_cycle_floor_measures_each_part_and_restores_the_affinity():
    before = os.sched_getaffinity(0)
    last = {max(before)}
    out = measure_cycle_floor(0.3, 1000.0, 950.0, last)
    assert os.sched_getaffinity(0) == before  # pinned for the measurement only
    assert out["cycle_floor_cycles"] == 300 and out["cycle_floor_cpus"] == sorted(last)
    for part in ("work", "write", "poll"):
        p50, p99 = out[f"cycle_floor_{part}_us_p50"], out[f"cycle_floor_{part}_us_p99"]
        assert 0.0 < p50 <= p99, (part, p50, p99)
    # the whole is measured per cycle, not summed from the parts' percentiles
    parts_p50 = sum(out[f"cycle_floor_{p}_us_p50"] for p in ("work", "write", "poll"))
    assert out["cycle_floor_us_p50"] == pytest.approx(parts_p50, rel=0.5)
    assert out["cycle_floor_us_p99"] >= out["cycle_floor_us_p50"]
