"""`cpmctl bench`: the JSON it prints has the documented keys and types. No timing is asserted."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from cpmctl.cli import main

NUMBERS = (
    "law_us_median",
    "law_numpy_us_median",
    "law_speedup",
    "jit_compile_cold_s",
    "jit_load_warm_s",
    "cycle_us_median",
    "cycle_us_p99",
    "period_error_us_p99",
)
NOT_LANDED = ("No module named", "invalid choice")  # a part whose module or subcommand does not exist yet


@pytest.mark.slow
def test_bench_json_quick_reports_every_key():
    proc = subprocess.run(
        [sys.executable, "-m", "cpmctl", "bench", "--json", "--quick"], capture_output=True, text=True, timeout=300
    )
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, f"stdout must be one JSON object, got {proc.stdout!r}"
    result = json.loads(lines[0])
    missing = result.get("unavailable", {})
    if missing and all(any(s in why for s in NOT_LANDED) for why in missing.values()):
        pytest.skip(f"bench parts not built yet: {missing}")
    assert missing == {} and proc.returncode == 0, proc.stderr[-2000:]
    for key in NUMBERS:
        if key.startswith("jit_"):  # --quick skips the cold compile
            assert result[key] is None, key
            continue
        assert isinstance(result[key], float) and result[key] >= 0, key
    assert isinstance(result["missed_cycles"], int) and result["missed_cycles"] >= 0
    runs = result["realtime_runs"]  # --quick: one run; the headline numbers are the runs' medians
    assert len(runs) == 1 and runs[0]["period_error_us_p99"] == result["period_error_us_p99"]
    assert runs[0]["mode_at_end"] in ("PATH", "FAULT") and isinstance(runs[0]["faults"], list)
    assert runs[0]["start_refused"] is None or "in FAULT" in runs[0]["start_refused"]  # a loaded host
    prof = result["realtime_profile"]
    assert prof["spin_us_from"] == "config" and prof["emulator_busy_poll"] is False
    floor = result["host_floor"]
    assert floor["floor_spin_us"] == prof["spin_us"] and floor["floor_missed_cycles"] >= 0
    assert floor["host_gap_max_us"] >= 0 and 0 <= floor["host_time_lost_fraction"] <= 1
    cf = result["cycle_floor"]  # --quick: 0.5 s of it, at the loop's rate, on the loop's CPU
    assert cf["cycle_floor_cycles"] == 500 and 0.0 < cf["cycle_floor_us_p50"] <= cf["cycle_floor_us_p99"]
    assert result["cycle_us_p99"] >= result["cycle_us_median"]
    assert set(result["goals"]) == {"cycle_us_median", "period_error_us_p99"}
    m = result["machine"]
    assert m["cpu_count"] >= 1 and m["python"].count(".") == 2 and m["numba"]
    assert "bench:" in proc.stderr  # progress on stderr, not stdout


def test_bench_rejects_unknown_parts(capsys):
    assert main(["bench", "--json", "--only", "law,warp"]) == 2
    err = capsys.readouterr().err
    assert "unknown part warp" in err and err.count("\n") == 1


def test_bench_rejects_a_non_positive_run_length(capsys):
    assert main(["bench", "--only", "realtime", "--seconds", "0"]) == 2
    assert "--seconds must be > 0" in capsys.readouterr().err
    assert main(["bench", "--only", "realtime", "--runs", "0"]) == 2
    assert "--runs must be >= 1" in capsys.readouterr().err


def test_bench_names_a_spin_that_does_not_fit_the_period(capsys):
    assert main(["bench", "--only", "realtime", "--spin-us", "1000"]) == 2
    err = capsys.readouterr().err
    assert "--spin-us must be >= 0 and shorter than the period (1000 us" in err and err.count("\n") == 1
