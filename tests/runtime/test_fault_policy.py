"""The fault policy on fake clocks (docs/fault-policy.md): encoder data judged by its age in time,
not in cycles; stale data while DISABLED is a not-ready condition that clears by itself; while a
mode drives the motors it is ENCODER_STALE at the bound; a gap the daemon's own loop caused is not
blamed on the encoder; LOOP_OVERRUN counts late cycles, not skipped periods."""

from __future__ import annotations

import numpy as np
import pytest
from test_runtime_controller import Q0, FirmwareDouble, reading_of
from test_runtime_loop import FakeClock

from cpmctl.config.control import load_control
from cpmctl.config.runtime import RuntimeSections
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.loop import FixedRateLoop
from cpmctl.runtime.modes import Mode

T = 1e-3


@pytest.fixture(scope="module")
def control(repo):
    return load_control(str(repo / "config" / "controller.yaml"))


@pytest.fixture()
def rig(control):
    """The shipped runtime defaults (stale_timeout 20 ms) against the firmware double."""
    fw = FirmwareDouble(reading_of(control.model, Q0))
    fw.open()
    ctl = Controller(control, RuntimeSections(), fw)
    ctl.handshake(sleep=lambda s: None)
    clock = {"t": 0.0}

    def run(n, step=T):
        for _ in range(n):
            clock["t"] += step
            fw.cycle += 1
            ctl.cycle(clock["t"])

    return ctl, fw, run


def _silence(fw):
    """The firmware stops answering from now on, and what it had sent is lost with it."""
    fw.silent = True
    fw.inbox.clear()


def test_the_default_bound_is_below_the_firmware_watchdog():
    rt = RuntimeSections()
    assert 2 * rt.loop.period < rt.safety.stale_timeout < rt.transport.watchdog_timeout


def test_stale_data_while_disabled_is_not_ready_refuses_commands_and_clears_by_itself(rig):
    ctl, fw, run = rig
    fw.silent = True  # the firmware stops answering while nothing is commanded
    run(100)  # 100 ms: five times the bound
    assert ctl.modes.mode == Mode.DISABLED and not ctl.faults  # not a latched fault
    s = ctl.status()
    assert s["ready"] is False and "no fresh encoder data" in s["not_ready"] and "limit 20 ms" in s["not_ready"]
    for req in ({"cmd": "start", "path": "paper-fig3"}, {"cmd": "jog", "joint": 2, "velocity": 0.1},
                {"cmd": "hold"}):
        r = ctl.request(req)
        assert not r["ok"] and r["kind"] == "refused" and "not ready" in r["error"], r
    assert ctl.modes.mode == Mode.DISABLED and all(abs(x) == 0.0 for x in ctl.u)
    fw.silent = False
    run(2)  # the next answered command brings fresh data
    s = ctl.status()
    assert s["ready"] is True and s["not_ready"] is None
    assert ctl.request({"cmd": "hold"})["ok"]
    run(5)
    assert ctl.modes.mode == Mode.HOLD and not ctl.faults


def test_stale_data_while_driving_faults_at_the_bound_with_zero_volts(rig):
    ctl, fw, run = rig
    assert ctl.request({"cmd": "hold"})["ok"]
    run(20)
    _silence(fw)
    run(19)  # 19 ms without an answer: below the 20 ms bound
    assert ctl.modes.mode == Mode.HOLD and not ctl.faults
    run(1)  # 20 ms
    assert ctl.modes.mode == Mode.FAULT and ctl.faults[0].code.name == "ENCODER_STALE"
    assert "20.0 ms (limit 20 ms)" in ctl.faults[0].reason
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]
    fw.silent = False
    run(10)
    assert ctl.modes.mode == Mode.FAULT  # latched: fresh data does not clear it


def test_a_gap_the_loop_caused_itself_is_not_blamed_on_the_encoder(rig):
    ctl, fw, run = rig
    assert ctl.request({"cmd": "hold"})["ok"]
    run(20)
    # The whole host stops for 100 ms (daemon and emulator together): the daemon's next cycle
    # comes 100 ms after the previous one and finds no answer yet; the emulator answers again a
    # few cycles later. 100 ms of wall time without data, but only 7 periods of it the
    # encoder's: no fault.
    _silence(fw)
    run(1, step=0.100)
    run(5)
    fw.silent = False
    run(5)
    assert ctl.modes.mode == Mode.HOLD and not ctl.faults
    # 1 ms for the late cycle + 5 silent ones + the cycle that waits for the first answer again
    assert ctl.status()["estimator"]["max_stale_ms"] == pytest.approx(7.0, abs=1e-6)
    # the same 100 ms without data while the loop runs on time is the encoder's: ENCODER_STALE
    _silence(fw)
    run(100)
    assert ctl.faults and ctl.faults[0].code.name == "ENCODER_STALE"


def test_a_self_inflicted_gap_is_named_in_the_stale_reason(rig):
    ctl, fw, run = rig
    assert ctl.request({"cmd": "hold"})["ok"]
    run(5)
    _silence(fw)
    run(1, step=0.030)  # the loop itself was 29 ms late ...
    run(19)  # ... and then the encoder stays silent for the whole bound
    assert ctl.faults[0].code.name == "ENCODER_STALE"
    assert "20.0 ms (limit 20 ms)" in ctl.faults[0].reason and "29.0 ms more" in ctl.faults[0].reason


# --- the stale bound scales with the drive (safety.stale_timeout_max) -----------------------------
def _stretching_supervisor(control):
    from cpmctl.config.physics import joint_top_speeds
    from cpmctl.config.runtime import SafetyConfig
    from cpmctl.runtime.supervisor import Supervisor

    m = control.model
    top = joint_top_speeds(m.params)[0]
    cfg = SafetyConfig(stale_timeout=0.020, stale_timeout_max=0.045)
    return Supervisor(cfg, m.P, m.joint_limits, T, voltage_limit=m.voltage_limit, top_speeds=top), top


def test_the_stale_bound_keeps_the_blind_travel_of_the_base_bound_at_top_speed(control):
    """Blind travel = speed x age. At a fraction f of the top speed the bound is 20 ms / f, so
    f x top x bound = top x 20 ms: the same travel as 20 ms at full speed, up to the 45 ms cap."""
    sup, top = _stretching_supervisor(control)
    V = control.model.voltage_limit
    z = np.zeros(4)
    assert sup.stale_bound(np.array([0.0, V, 0.0, 0.0]), z) == pytest.approx(0.020)  # full voltage
    assert sup.stale_bound(np.array([0.0, 0.0, -V / 2, 0.0]), z) == pytest.approx(0.040)  # half: twice as long
    assert sup.stale_bound(np.array([V / 8, 0.0, 0.0, 0.0]), z) == pytest.approx(0.045)  # slow: the cap
    # a joint already moving fast counts even with little voltage (e.g. under gravity)
    qd = np.zeros(4)
    qd[1] = 0.8 * top[1]
    assert sup.stale_bound(np.full(4, 0.1), qd) == pytest.approx(0.020 / 0.8)
    for f in (0.3, 0.5, 0.9, 1.0):  # the travel at the bound never exceeds the base bound's
        u = np.array([0.0, f * V, 0.0, 0.0])
        assert f * sup.stale_bound(u, z) <= 0.020 + 1e-12


def test_stale_while_driving_slowly_faults_at_the_stretched_bound_and_at_full_voltage_at_the_base(control):
    sup, _ = _stretching_supervisor(control)
    V = control.model.voltage_limit

    def cycles_to_fault(u):
        sup.sample(True, 0.0, T, True, u, np.zeros(4))
        for k in range(1, 100):
            f = sup.sample(False, k * T, T, True, u, np.zeros(4))
            if f is not None:
                return k, f
        return None, None

    k, f = cycles_to_fault(np.array([V, 0.0, 0.0, 0.0]))
    assert k == 20 and f.code.name == "ENCODER_STALE" and "(limit 20 ms)" in f.reason
    k, f = cycles_to_fault(np.array([0.0, 3.0, 0.0, 0.0]))
    assert k == 45 and "(limit 45 ms)" in f.reason
    # while DISABLED (0 V) the base bound makes the daemon not ready, as before
    sup.sample(True, 0.0, T, False, np.zeros(4), np.zeros(4))
    for k in range(1, 21):
        assert sup.sample(False, k * T, T, False, np.zeros(4), np.zeros(4)) is None
    assert sup.not_ready and "limit 20 ms" in sup.not_ready


def test_the_stretched_bound_stays_below_the_firmware_watchdog(tmp_path, repo):
    from cpmctl.config.controller import load_controller
    from cpmctl.errors import ConfigError

    text = (repo / "config" / "controller.yaml").read_text()
    assert "stale_timeout_max: 0.045" in text
    for cfg in repo.glob("config/*.yaml"):
        (tmp_path / cfg.name).write_text(cfg.read_text())
    bad = tmp_path / "controller.yaml"
    bad.write_text(text.replace("stale_timeout_max: 0.045", "stale_timeout_max: 0.05"))
    with pytest.raises(ConfigError) as e:
        load_controller(str(bad))
    assert "safety.stale_timeout_max" in str(e.value) and "watchdog" in str(e.value)


def _late_counts(work_ns, wake_delay):
    """Run 30 cycles of the real loop on a fake clock; returns late_cycles after each."""
    clock = FakeClock()
    loop = FixedRateLoop(1000.0, spin_us=200.0, clock=clock, sleep=clock.sleep)
    seen = []

    def body(tm):
        seen.append(tm.late_cycles)
        clock.t += work_ns(tm.cycle)
        return tm.cycle < 29

    clock.extra_sleep = wake_delay
    loop.run(body)
    seen.append(loop.timing.late_cycles)
    return loop, seen


def test_one_long_host_stall_is_one_late_cycle_not_a_hundred_overruns():
    loop, seen = _late_counts(lambda k: 300_000, {10: 100_000_000})  # sleep no. 10 returns 100 ms late
    assert loop.timing.missed >= 99  # the periods it skipped are still counted ...
    assert max(seen) == 1 and seen[-1] == 0  # ... but it is one late cycle, then on time again


def test_a_cycle_that_always_overruns_counts_one_late_cycle_each():
    loop, seen = _late_counts(lambda k: 1_300_000, {})  # every cycle takes 1.3 periods
    assert seen[-1] == 30 and seen == list(range(31))


def test_a_rate_across_a_self_inflicted_gap_uses_the_real_elapsed_time(control):
    from cpmctl.runtime.estimator import EST_OK, EST_RATE, Estimator

    rt = RuntimeSections()
    raw0 = reading_of(control.model, Q0)
    moved = (raw0[0], raw0[1] + 0.008, raw0[2], raw0[3])  # 8 mm of shoulder extension
    # the daemon stalled 100 ms between two commands: 8 mm in 100 ms is 0.08 m/s, a real motion
    est = Estimator(control.model.P, rt.estimator, rt.loop.period)
    assert est.update(0, raw0, 0.0) == EST_OK
    assert est.update(1, moved, 0.100) == EST_OK
    # the same 8 mm between two commands 1 ms apart is 8 m/s: implausible
    est = Estimator(control.model.P, rt.estimator, rt.loop.period)
    assert est.update(0, raw0, 0.0) == EST_OK
    assert est.update(1, moved, 0.001) == EST_RATE
    assert "shoulder extension rate 8 m/s exceeds 0.25 m/s" in est.describe_rejection()


def test_status_text_shows_why_the_daemon_is_not_ready():
    from cpmctl.cli.client_cmd import format_status

    s = {"mode": "DISABLED", "faults": [], "not_ready": "no fresh encoder data for 20.0 ms (limit 20 ms)",
         "loop": {"rate_hz": 1000.0, "missed_cycles": 0}, "firmware": {}, "saturation": {}}
    text = format_status(s)
    assert "NOT READY          no fresh encoder data for 20.0 ms (limit 20 ms)" in text
    assert "NOT READY" not in format_status({**s, "not_ready": None})


def test_overruns_fault_only_while_driving(rig):
    from cpmctl.runtime.loop import LoopTiming

    ctl, fw, run = rig
    ctl.timing = LoopTiming()
    ctl.timing.late_cycles = ctl.rt.loop.max_consecutive_misses  # a loop that cannot keep its rate ...
    run(5)
    assert ctl.modes.mode == Mode.DISABLED and not ctl.faults  # ... at 0 V endangers nothing
    assert ctl.request({"cmd": "hold"})["ok"]
    run(1)
    assert ctl.modes.mode == Mode.FAULT and ctl.faults[0].code.name == "LOOP_OVERRUN"
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]


def test_a_late_write_is_stamped_when_it_was_written_not_at_its_deadline(control):
    """A cycle preempted before its write sends 2.6 ms after its deadline. The firmware samples
    the arm when the command arrives, so the reply shows 3.6 ms of motion since the previous one.
    Stamped with the deadline (1 ms apart) the estimator saw 0.1 m/s x 3.6 = 0.36 m/s, above its
    0.25 m/s bound: ENCODER_IMPLAUSIBLE during normal motion. Stamped at the write it is 0.1 m/s."""
    from cpmctl.runtime.estimator import EST_OK, EST_RATE, Estimator
    from cpmctl.runtime.firmware_session import FirmwareSession

    rt = RuntimeSections()
    raw0 = reading_of(control.model, Q0)
    moved = (raw0[0], raw0[1] + 0.1 * 0.0036, raw0[2], raw0[3])  # 3.6 ms at 0.1 m/s (the top speed)

    def replay(session) -> int:
        est = Estimator(control.model.P, rt.estimator, rt.loop.period)
        session.send_cycle([0.0] * 4, now=0.000)  # seq 0, on time
        code0 = est.update(0, raw0, session.sent_at[0])
        write_clock[0] = 0.0036  # the next write runs 2.6 ms after its 1 ms deadline
        session.send_cycle([0.0] * 4, now=0.001)  # seq 1
        assert code0 == EST_OK
        return est.update(1, moved, session.sent_at[1])

    write_clock = [0.0]
    fw = FirmwareDouble(raw0)
    fw.open()
    stamped_at_write = FirmwareSession(fw)
    stamped_at_write.send_clock = lambda: write_clock[0]
    assert replay(stamped_at_write) == EST_OK
    write_clock[0] = 0.0
    at_deadline = FirmwareSession(fw)  # the lock-step stamp: the cycle's now
    assert replay(at_deadline) == EST_RATE
