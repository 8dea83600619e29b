"""The soak benchmark's operator session: every request of its timeline is a valid control-socket
command for the shipped controller.yaml, the session's shape is the one issue 10 asks for, and
(slow) a short session against the README topology with the shipped configs ends without a fault."""

from __future__ import annotations

import pytest
from test_runtime_controller import make  # the controller tests' firmware double

from cpmctl.bench.soak import SHORT_TIMELINE, TIMELINE, run_soak
from cpmctl.bench.topology import cpu_seconds


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


@pytest.mark.parametrize("timeline", [TIMELINE, SHORT_TIMELINE], ids=["full", "short"])
def test_every_request_of_the_timeline_parses_against_the_shipped_config(control, timeline):
    ctl, _ = make(control)
    for step in timeline:
        if step.request is not None:
            cmd = ctl.parser.parse(step.request)  # raises CommandError naming what is wrong
            assert cmd.name == step.request["cmd"]


def test_the_session_is_the_one_of_the_issue():
    # idle 15 s; fig3 60 s; stop; fig4 40 s; stop; 2 s jog; estop; 15 s disabled; reset; fig3 25 s; stop
    shape = [(s.request or {}).get("cmd") for s in TIMELINE]
    assert shape == [None, "start", "stop", "start", "stop", "jog", "estop", "reset", "start", "stop"]
    holds = {i: TIMELINE[i].hold_s for i in (0, 1, 3, 5, 6, 8)}
    assert holds == {0: 15.0, 1: 60.0, 3: 40.0, 5: 2.0, 6: 15.0, 8: 25.0}
    starts = [s for s in TIMELINE if s.judge_after_s is not None]
    assert [s.request.get("path") for s in starts] == ["paper-fig3", "paper-fig4", "paper-fig3"]
    assert all(s.judge_after_s == 15.0 for s in starts)
    assert TIMELINE[1].request["speed"] == pytest.approx(0.1)  # 100 mm/s, in m/s on the socket


def test_cpu_seconds_reads_this_process_like_the_kernel_counts_it():
    import os
    import time

    t_end = time.process_time() + 0.05
    while time.process_time() < t_end:  # burn a little CPU so the tick counters move
        pass
    mine = cpu_seconds(os.getpid())
    assert mine is not None and mine <= time.process_time() + 0.02  # ticks are 10 ms coarse
    assert mine >= time.process_time() - 0.05
    assert cpu_seconds(2**22 + 12345) is None  # above pid_max: no such process


@pytest.mark.slow
def test_a_short_session_on_the_shipped_configs_ends_without_a_fault():
    result = run_soak(runs=1, timeline=SHORT_TIMELINE)
    run = result["soak_runs"][0]
    assert run["defects"] == [], run["defects"]
    assert run["fault_count"] == 0 and run["refused"] == []
    approach = run["approaches"][0]
    assert approach["samples"] > 0 and approach["mode_at_end"] == "PATH"  # it followed the path
    assert [s["mode_at_end"] for s in run["steps"]][-1] == "HOLD"  # and stopped on it


def test_the_medians_and_goals_are_taken_over_the_runs(monkeypatch):
    import cpmctl.bench.soak as soak

    def run_result(faults, worst, pe99, ex99):
        return {"fault_count": faults, "estops": 1, "transversal_max_mm": worst,
                "loop": {"period_error_us_p99": 900.0, "missed_cycles": 3, "cycles": 1000},
                "loop_spinning": {"period_error_us_p99": pe99, "exec_us_p50": 50.0, "exec_us_p99": ex99,
                                  "exec_cpu_us_p50": 30.0, "exec_cpu_us_p99": 60.0, "cycles": 800},
                "cpu": {"daemon_idle_pct": 5.0}, "defects": ["a fault"] if faults else []}

    runs = iter([run_result(0, 0.4, 20.0, 300.0), run_result(2, 3.0, 40.0, 100.0), run_result(0, 1.0, 30.0, 200.0)])

    class NoProcesses:
        def __init__(self, *a, **k):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return None

    class Played:
        def __init__(self, *a):
            pass

        def play(self):
            return next(runs)

    monkeypatch.setattr(soak, "Topology", NoProcesses)
    monkeypatch.setattr(soak, "_Session", Played)
    out = soak.run_soak(runs=3)
    assert out["soak_faults"] == 0.0 and out["soak_transversal_max_mm"] == 1.0  # medians, not worst or mean
    assert out["soak_period_error_us_p99"] == 30.0 and out["soak_exec_us_p99"] == 200.0  # the spinning cycles
    assert out["soak_loop_all_cycles"]["period_error_us_p99"] == 900.0
    assert out["soak_runs_with_defects"] == 1 and len(out["soak_runs"]) == 3
    goals = out["soak_goals"]
    assert goals["faults"]["met"] and goals["transversal_max_mm"]["met"] and goals["period_error_us_p99"]["met"]
    assert goals["exec_us_p99"] == {"goal": 250.0, "median": 200.0, "met": True}


def test_the_benchmarks_refuse_a_bad_transport_or_run_count_before_starting_anything():
    from cpmctl.bench.realtime import run_realtime
    from cpmctl.bench.topology import median_of

    for run in (run_soak, run_realtime):
        with pytest.raises(ValueError, match="transport must be serial or slcan, got 'virtual'"):
            run(transport="virtual")
        with pytest.raises(ValueError, match="runs must be >= 1, got 0"):
            run(runs=0)
    assert median_of([3.0, None, 1.0, 2.0]) == 2.0 and median_of([None]) is None  # a run without the figure


def test_an_approach_is_judged_on_every_window_that_ends_after_its_judging_time_each_once():
    from cpmctl.bench.soak import Step, _Session

    step = Step("start paper-fig3", {"cmd": "start", "path": "paper-fig3"}, 60.0, judge_after_s=15.0)
    errs: dict[float, float] = {}
    t0 = 1000.0
    first = {"path_error_windows": [[t0 + 14.9, 9.0], [t0 + 15.0, 0.3], [t0 + 15.1, 0.4]]}
    second = {"path_error_windows": [[t0 + 15.1, 0.4], [t0 + 15.2, 0.2]]}  # polls overlap
    _Session._judge(step, t0, first, errs)
    _Session._judge(step, t0, second, errs)
    assert errs == {t0 + 15.0: 0.3, t0 + 15.1: 0.4, t0 + 15.2: 0.2}  # the 9 mm of the approach is before it
    not_judged: dict[float, float] = {}
    _Session._judge(Step("stop", {"cmd": "stop"}, 5.0), t0, first, not_judged)
    assert not_judged == {}


def test_a_fault_is_matched_with_a_gap_of_the_emulator_just_before_it():
    from cpmctl.bench.soak import emulator_gap_before

    recent = [[10.000, 0.012], [20.040, 0.038], [20.050, 0.011], [30.5, 0.5]]
    # ENCODER_STALE at 20.041: the emulator had not run from 20.002 to 20.040 (and 20.039-20.050
    # ends after the fault but began before it)
    assert emulator_gap_before(20.041, recent) == 38.0
    assert emulator_gap_before(15.0, recent) is None  # nothing in the 0.1 s before
    assert emulator_gap_before(29.9, recent) is None  # a gap that began after the fault
    assert emulator_gap_before(30.2, recent) == 500.0  # inside a long one
    assert emulator_gap_before(None, recent) is None and emulator_gap_before(20.041, None) is None
