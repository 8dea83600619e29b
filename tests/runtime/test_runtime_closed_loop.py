"""The Controller lock-step against the in-process emulator with the DEFAULT uncertain plant
(masses +25 %, K -15 %, friction, 2 um quantisation, one period of latency): start converges onto
the circle and traverses it, stop ramps down and holds on the path, a cable pull latches FAULT
with 0 V commanded and a flight-recorder dump, reset + start work again. Path errors are
measured on the TRUE wrist (the emulator's plant), with the circle's geometry written out here."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.config.control import load_control
from cpmctl.config.controller import load_controller
from cpmctl.config.emulator import FaultSpec, load_emulator
from cpmctl.config.physics import joint_top_speeds
from cpmctl.config.runtime import runtime_sections
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.modes import Mode
from cpmctl.runtime.recorder import FlightRecorder, list_dumps

pytestmark = pytest.mark.slow


def circle_distance(p, centre, normal, radius):
    """Distance of point p from the circle (centre, unit normal, radius)."""
    d = np.asarray(p) - centre
    axial = d @ normal
    radial = np.linalg.norm(d - axial * normal)
    return float(np.hypot(axial, radial - radius))


FIG3 = dict(centre=np.array([0.5, 0.0, 0.0]), normal=np.array([0.0, -1.0, 0.0]), radius=0.1)


@pytest.fixture(scope="module")
def rig(repo, tmp_path_factory):
    cfg = str(repo / "config" / "controller.yaml")
    rt = runtime_sections(load_controller(cfg))
    emu = InProcessEmulator(load_emulator(str(repo / "config" / "emulator.yaml")))
    state = tmp_path_factory.mktemp("state")
    rec = FlightRecorder(2.0, rt.loop.rate_hz, state_dir=state, post_seconds=0.05)
    ctl = Controller(load_control(cfg), rt, emu.host_link, recorder=rec)
    ctl.handshake(sleep=emu.sleep)
    clock = {"k": 0}

    def run(seconds, probe=None):
        out = []
        for _ in range(int(round(seconds / ctl.period))):
            ctl.cycle(clock["k"] * ctl.period)
            emu.service()  # lock-step: the device's turn
            clock["k"] += 1
            if probe is not None:
                out.append(probe())
        return out

    yield ctl, emu, run, state, rec
    emu.close()


def test_start_converges_onto_the_circle_and_traverses_it(rig):
    ctl, emu, run, *_ = rig
    assert ctl.request({"cmd": "start", "path": "paper-fig3", "controller": "robust"})["ok"]
    run(3.0)  # approach
    assert ctl.modes.mode == Mode.PATH and not ctl.faults
    arc0 = ctl.diag[6]  # eta_2^1, unwrapped arc position
    err = run(2.0, lambda: circle_distance(emu.wrist_output()[:3], **FIG3))
    print(f"true transversal error over 2 s: max {max(err) * 1e3:.3f} mm, rms "
          f"{np.sqrt(np.mean(np.square(err))) * 1e3:.3f} mm")
    assert max(err) < 2e-3
    assert ctl.diag[6] - arc0 == pytest.approx(0.2, rel=0.05)  # 2 s at 100 mm/s along the path
    s = ctl.status()
    assert s["mode"] == "PATH" and abs(s["speed_mm_s"] - 100.0) < 5.0
    assert s["transversal_error_mm"] < 2.0 and s["path_check_armed"]


def test_stop_ramps_down_and_holds_on_the_path(rig):
    ctl, emu, run, *_ = rig
    assert ctl.request({"cmd": "stop"})["ok"]
    assert ctl.modes.mode == Mode.STOPPING
    run(1.5)
    assert ctl.modes.mode == Mode.HOLD
    stop = [t for t in ctl.modes.history if t.old == Mode.STOPPING][-1]
    assert 0.35 < stop.time - [t for t in ctl.modes.history if t.new == Mode.STOPPING][-1].time < 1.0  # 0.4 s ramp
    y0 = emu.wrist_output().copy()
    err = run(1.0, lambda: circle_distance(emu.wrist_output()[:3], **FIG3))
    assert max(err) < 2e-3  # held on the path
    assert np.linalg.norm(emu.wrist_output()[:3] - y0[:3]) < 0.5e-3  # and still


def test_cable_pull_faults_with_zero_volts_and_a_dump_then_reset_and_start_again(rig):
    ctl, emu, run, state, rec = rig
    assert ctl.request({"cmd": "start", "path": "paper-fig3"})["ok"]
    run(1.0)
    cycle0 = ctl.cycles
    emu.inject(FaultSpec(kind="silent", at_cycle=0, count=300))
    seen = run(0.05, lambda: (ctl.modes.mode, ctl.u.copy()))
    modes = [m for m, _ in seen]
    first = modes.index(Mode.FAULT)
    # FAULT at the configured age, stretched by the drive fraction of the voltage still applied
    # (the last command before the fault; the estimate froze at the pull)
    safety = ctl.rt.safety
    f = max(float(np.max(np.abs(seen[first - 1][1]))) / ctl.vlim,
            float(np.max(np.abs(ctl.est.qd) / np.array(joint_top_speeds(ctl.model.params)[0]))))
    limit = min(safety.stale_timeout_max, safety.stale_timeout / f)
    assert safety.stale_timeout < limit < safety.stale_timeout_max  # following Fig. 3 at 0.1 m/s: stretched
    assert limit - 1e-9 <= (first + 1) * ctl.period <= limit + 2 * ctl.period
    assert ctl.faults[0].code.name == "ENCODER_STALE"
    assert np.all(ctl.u == 0.0)
    assert ctl.cycles - cycle0 == 50
    rec.flush(5.0)
    dumps = list_dumps(state)
    assert dumps and "encoder_stale" in dumps[-1].name
    run(0.4)  # the cable is plugged back in after 300 cycles
    assert ctl.modes.mode == Mode.FAULT  # latched
    assert ctl.request({"cmd": "reset"})["ok"]
    run(0.2)
    assert ctl.modes.mode == Mode.DISABLED and emu.status()["state"] == "DISABLED"
    assert ctl.request({"cmd": "start", "path": "paper-fig3"})["ok"]
    run(2.0)
    assert ctl.modes.mode == Mode.PATH and not ctl.faults
    assert circle_distance(emu.wrist_output()[:3], **FIG3) < 2e-3


def test_estop_is_zero_volts_at_the_plant_in_the_next_plant_cycle(rig):
    ctl, emu, run, *_ = rig
    assert ctl.modes.mode == Mode.PATH
    assert np.any(np.abs(emu.applied_voltage) > 0.1)
    ctl.request({"cmd": "estop"})
    run(ctl.period * 2)
    assert ctl.modes.mode == Mode.ESTOP
    np.testing.assert_array_equal(emu.applied_voltage, 0.0)
    assert emu.status()["state"] == "DISABLED"


def test_the_pid_baseline_runs_in_trajectory_mode_and_stops_into_hold(repo):
    cfg = str(repo / "config" / "controller.yaml")
    rt = runtime_sections(load_controller(cfg))
    with InProcessEmulator(load_emulator(str(repo / "config" / "emulator.yaml"))) as emu:
        ctl = Controller(load_control(cfg), rt, emu.host_link)
        ctl.handshake(sleep=emu.sleep)
        assert ctl.request({"cmd": "start", "path": "paper-fig3", "controller": "pid"})["ok"]
        assert ctl.modes.mode == Mode.TRAJECTORY
        for k in range(5000):
            ctl.cycle(k * ctl.period)
            emu.service()
        err = circle_distance(emu.wrist_output()[:3], **FIG3)
        assert ctl.modes.mode == Mode.TRAJECTORY and not ctl.faults and err < 5e-3, err
        s = ctl.status()
        assert s["controller"] == "pid" and s["margin"] > 0.0
        assert ctl.request({"cmd": "stop"})["ok"] and ctl.modes.mode == Mode.STOPPING
        for k in range(5000, 6500):
            ctl.cycle(k * ctl.period)
            emu.service()
        assert ctl.modes.mode == Mode.HOLD
