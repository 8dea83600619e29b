"""The loop's spin budget is chosen by its body cycle by cycle, on a simulated clock: the next wait
sleeps until that budget before the deadline; the cycles are booked as spinning (full budget) or
sleeping; the daemon's choice comes from Controller.drives_motors (active modes and a
controlled-stop fault still holding spin, DISABLED and a zeroed FAULT sleep)."""

from __future__ import annotations

import pytest
from test_runtime_controller import make, run  # the controller tests' firmware double
from test_runtime_loop import FakeClock

from cpmctl.errors import ConfigError
from cpmctl.runtime.loop import FixedRateLoop
from cpmctl.runtime.modes import Mode

T = 1_000_000  # ns
WORK = 100_000  # ns of work per cycle


def test_the_body_sets_the_spin_of_the_next_wait_and_the_cycles_are_booked_by_it():
    clock = FakeClock()
    clock.overshoot = 400_000  # a sleeping thread on a VM wakes ~0.4 ms late
    loop = FixedRateLoop(1000.0, spin_us=950.0, clock=clock, sleep=clock.sleep)
    idle = range(10, 20)  # cycles after which the body asks for no spin

    def body(tm):
        clock.t += WORK
        tm.spin_ns = 0 if tm.cycle in idle else loop.spin_ns
        return tm.cycle < 29

    loop.run(body, start_ns=clock.t)
    st = loop.stats
    assert st.cycles == 30
    # cycles 11..20 were waited for with spin 0: a plain sleep to the deadline, 0.4 ms late
    assert st.sleeping[0].count == 10 and st.spinning[0].count == 20
    assert st.sleeping[0].min_us >= 400.0
    # the spinning cycles: 900 us remain after the work, inside the 950 us spin: no sleep at
    # all, the spin wakes on the deadline
    assert st.spinning[0].max_us < 2.0
    assert st.period_error.count == 30  # the totals hold every cycle
    status = st.status()
    assert status["sleeping"]["cycles"] == 10 and status["spinning"]["cycles"] == 20
    assert status["spinning"]["period_error_us_p99"] < 2.0
    assert status["sleeping"]["period_error_us_p50"] >= 400.0


def test_a_spin_smaller_than_the_overshoot_of_a_sleep_is_late_by_the_difference():
    clock = FakeClock()
    clock.overshoot = 300_000
    loop = FixedRateLoop(1000.0, spin_us=950.0, clock=clock, sleep=clock.sleep)

    def body(tm):
        clock.t += WORK
        tm.spin_ns = 200_000  # sleeps until 0.2 ms before the deadline, oversleeps 0.3 ms
        return tm.cycle < 9

    loop.run(body, start_ns=clock.t)
    errs = loop.stats.sleeping[0]
    assert errs.count == 9  # every cycle after the first (which had the loop's own 950 us)
    assert 99.0 <= errs.min_us <= errs.max_us <= 102.0  # 0.3 ms overshoot - 0.2 ms spin


def test_idle_spin_us_may_not_exceed_spin_us(tmp_path, repo):
    import yaml

    from cpmctl.config.controller import load_controller
    from cpmctl.config.yamlio import resolve_relative

    src = repo / "config" / "controller.yaml"
    data = yaml.safe_load(src.read_text())
    data["model"] = resolve_relative(str(src), data["model"])
    data["loop"].update(spin_us=200.0, idle_spin_us=300.0)
    path = tmp_path / "controller.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"loop\.idle_spin_us: must be at most spin_us \(200 us\), got 300"):
        load_controller(str(path))


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def test_the_controller_drives_the_motors_only_in_active_modes_and_a_holding_fault(control):
    ctl, fw = make(control)
    assert ctl.modes.mode == Mode.DISABLED and not ctl.drives_motors
    assert ctl.request({"cmd": "hold"})["ok"]
    run(ctl, fw, 3)
    assert ctl.modes.mode == Mode.HOLD and ctl.drives_motors
    assert ctl.request({"cmd": "estop"})["ok"]
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.ESTOP and not ctl.drives_motors  # latched until reset (issue 10)
    assert ctl.request({"cmd": "reset"})["ok"]
    run(ctl, fw, 1)
    assert ctl.request({"cmd": "hold"})["ok"]
    run(ctl, fw, 3)
    fw.silent = True  # the cable is cut while holding: ENCODER_STALE, an immediate fault, 0 V at once
    run(ctl, fw, 40)  # > safety.stale_timeout (20 ms)
    assert ctl.modes.mode == Mode.FAULT and ctl.fault_zeroed and not ctl.drives_motors


def test_the_cycle_cpu_time_is_measured_on_the_cpu_clock_apart_from_the_wall_time():
    clock = FakeClock()
    cpu = [0]

    def cpu_clock():
        return cpu[0]

    loop = FixedRateLoop(1000.0, spin_us=950.0, clock=clock, sleep=clock.sleep, cpu_clock=cpu_clock)

    def body(tm):
        clock.t += 300_000  # 0.3 ms of wall time, of which the thread ran 40 us (preempted the rest)
        cpu[0] += 40_000
        return tm.cycle < 9

    loop.run(body, start_ns=clock.t)
    st = loop.stats.status()
    assert 40.0 <= st["exec_cpu_us_p50"] <= 41.0 and 40.0 <= st["exec_cpu_us_p99"] <= 41.0
    assert st["exec_us_p50"] >= 300.0  # the wall time includes the time the thread did not run
    assert st["spinning"]["exec_cpu_us_p99"] == st["exec_cpu_us_p99"]
