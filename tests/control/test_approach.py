"""The approach governor: its plan checked against finite differences of the forward kinematics,
the phase in the controller (stop, estop, hand-over), and the approach from the rest pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_runtime_controller import FirmwareDouble, reading_of, run

from cpmctl.config.control import load_control
from cpmctl.config.runtime import ApproachConfig, RuntimeSections, SafetyConfig
from cpmctl.control.approach import PL_T, plan_move, reference_k, target_pose
from cpmctl.model.kinematics import wrist_output_k
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.modes import Mode

DT = 1e-4  # s, finite-difference step of the plan checks
REST = np.array([0.0, 0.6, -1.6, 1.0])  # config/emulator.yaml plant.initial_q


@pytest.fixture(scope="module")
def control(repo):
    return load_control(str(repo / "config" / "controller.yaml"))


def test_the_target_is_the_nearest_circle_point_by_brute_force(control):
    rng = np.random.default_rng(3)
    for name in ("paper-fig3", "paper-fig4"):
        p = control.path(name)
        Y = np.asarray(p.frame)
        c = np.asarray(p.centre)
        th = np.linspace(0.0, 2 * math.pi, 3600, endpoint=False)
        circle = c + p.radius * (np.cos(th)[:, None] * Y[0] + np.sin(th)[:, None] * Y[1])
        for _ in range(20):
            y = c + rng.uniform(-0.4, 0.4, 3)
            star = p.nearest_point(y, 1e-3)
            assert abs(np.linalg.norm(star - c) - p.radius) < 1e-12 and abs(Y[2] @ (star - c)) < 1e-12
            assert np.linalg.norm(y - star) <= np.linalg.norm(circle - y, axis=1).min() + 1e-9
        on_axis = p.nearest_point(c + 0.05 * Y[2], 1e-3)
        assert np.allclose(on_axis, c + p.radius * Y[0])  # sigma(0) where every point is as near


def _sampled(plan, n_extra=0.2):
    T = plan[PL_T]
    t = np.arange(0.0, T + n_extra, DT)
    q = np.empty((len(t), 4))
    qd = np.empty((len(t), 4))
    qdd = np.empty(4)
    for k, tk in enumerate(t):
        reference_k(plan, tk, 1.0, 0.0, q[k], qd[k], qdd)
    return t, q, qd


@pytest.mark.parametrize("q_from, path", [(REST, "paper-fig4"), (REST, "paper-fig3"),
                                          (np.array([-1.2, 0.9, -1.1, 0.6]), "paper-fig4")])
def test_the_move_ends_on_the_path_within_every_bound(control, q_from, path):
    """Independent facts: the reference's velocity is its finite difference; the wrist speed is the
    finite difference of h(q_ref(t)); the end pose puts the wrist on the circle at the pitch psi."""
    P = control.model.P
    cfg = ApproachConfig()
    p = control.path(path)
    y0 = np.zeros(4)
    wrist_output_k(q_from, P, y0)
    q_star = target_pose(p.nearest_point(y0[:3], 1e-3), p.psi, P, -1.0)
    plan = plan_move(q_from, q_star, P, cfg.max_joint_velocity, cfg.max_joint_acceleration, cfg.max_wrist_speed)
    t, q, qd = _sampled(plan)
    assert np.allclose(q[0], q_from) and np.allclose(q[-1], q_star, atol=1e-12) and not qd[-1].any()
    fd = np.diff(q, axis=0) / DT
    assert np.abs(fd - 0.5 * (qd[1:] + qd[:-1])).max() < 1e-4  # q'_ref is the derivative of q_ref
    assert np.all(np.abs(fd).max(axis=0) <= np.asarray(cfg.max_joint_velocity) * (1 + 1e-6))
    acc = np.diff(fd, axis=0) / DT
    assert np.all(np.abs(acc).max(axis=0) <= np.asarray(cfg.max_joint_acceleration) * 1.001)
    y = np.empty((len(t), 4))
    for k in range(len(t)):
        wrist_output_k(q[k], P, y[k])
    wrist_speed = np.linalg.norm(np.diff(y[:, :3], axis=0), axis=1) / DT
    assert wrist_speed.max() <= cfg.max_wrist_speed * 1.001
    assert wrist_speed.max() >= 0.5 * cfg.max_wrist_speed or plan[PL_T] < 1.0  # not needlessly slow
    yc = np.asarray(p.frame) @ (y[-1, :3] - np.asarray(p.centre))
    assert abs(math.hypot(yc[0], yc[1]) - p.radius) < 1e-9 and abs(yc[2]) < 1e-9 and abs(y[-1, 3] - p.psi) < 1e-9


def test_a_tiny_move_is_short_and_still_within_the_bounds(control):
    cfg = ApproachConfig()
    q1 = REST + np.array([1e-3, 0.0, -2e-3, 0.0])
    plan = plan_move(REST, q1, control.model.P, cfg.max_joint_velocity, cfg.max_joint_acceleration,
                     cfg.max_wrist_speed)
    t, q, qd = _sampled(plan)
    assert plan[PL_T] < 0.5 and np.allclose(q[-1], q1, atol=1e-12)
    acc = np.diff(np.diff(q, axis=0), axis=0) / DT**2
    assert np.all(np.abs(acc).max(axis=0) <= np.asarray(cfg.max_joint_acceleration) * 1.001)


# Following error and stall relaxed: the double's arm never moves, so any approach against it is a
# stall and a growing following error by construction (tests/runtime/test_motion_faults.py tests those).
RELAXED = RuntimeSections(safety=SafetyConfig(stall_time=30.0, following_error_min=10.0))


def _at_rest_pose(control, rt=None):
    fw = FirmwareDouble(reading_of(control.model, REST))
    fw.open()
    ctl = Controller(control, rt or RELAXED, fw)
    ctl.handshake(sleep=lambda s: None)
    return ctl, fw


def test_a_far_start_approaches_first_and_status_shows_the_phase(control):
    ctl, fw = _at_rest_pose(control)
    assert ctl.request({"cmd": "start", "path": "paper-fig4"})["ok"]
    st = ctl.status()
    assert st["mode"] == "PATH" and st["phase"] == "approach"
    assert st["approach"]["start_distance_mm"] > 600 and 3.0 < st["approach"]["duration_s"] < 10.0
    run(ctl, fw, 500)
    # the arm (a double) does not move; the reference does, toward the target, at bounded speed
    moved = ctl.q_ref - REST
    assert np.all(np.sign(moved) == np.sign(ctl.approach.q_target - REST)) and np.any(np.abs(moved) > 0.05)
    assert np.all(np.abs(ctl.qd_ref) <= np.asarray(ctl.rt.approach.max_joint_velocity) + 1e-9)
    assert ctl.status()["phase"] == "approach" and not ctl.faults


def test_a_near_start_follows_at_once(control):
    ctl, fw = _at_rest_pose(control)  # the rest pose is 0.5 mm from the Fig. 3 circle
    assert ctl.request({"cmd": "start", "path": "paper-fig3"})["ok"]
    assert ctl.approach is None and ctl.status()["phase"] == "follow"


def test_stop_during_the_approach_slows_the_move_to_hold(control):
    ctl, fw = _at_rest_pose(control)
    ctl.request({"cmd": "start", "path": "paper-fig4"})
    run(ctl, fw, 1500)  # cruising
    assert np.abs(ctl.qd_ref).max() > 0.1
    stop_time = ctl.approach.stop_time
    assert ctl.request({"cmd": "stop"})["ok"] and ctl.modes.mode == Mode.STOPPING
    q_at_stop = ctl.q_ref.copy()
    speeds = []
    for _ in range(int(stop_time / 1e-3) + 3):
        run(ctl, fw, 1)
        speeds.append(np.abs(ctl.qd_ref).max())
    assert ctl.modes.mode == Mode.HOLD and ctl.approach is None
    assert all(b <= a + 1e-12 for a, b in zip(speeds, speeds[1:], strict=False))  # decelerates, never speeds up
    coast = np.abs(ctl.q_ref - q_at_stop).max()
    assert 0.0 < coast < 0.5 * 0.5 * stop_time + 1e-3  # v t / 2 of a linear ramp from <= 0.5 rad/s
    held = ctl.q_ref.copy()
    run(ctl, fw, 50)
    assert np.array_equal(ctl.q_ref, held) and not ctl.faults


def test_estop_during_the_approach_is_zero_volts_at_once(control):
    ctl, fw = _at_rest_pose(control)
    ctl.request({"cmd": "start", "path": "paper-fig4"})
    run(ctl, fw, 200)
    ctl.request({"cmd": "estop"})
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.ESTOP and ctl.approach is None
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]
    assert ctl.status()["phase"] is None


def test_a_start_whose_nearest_point_is_out_of_reach_is_refused(control):
    import dataclasses

    far = dataclasses.replace(control, paths={**control.paths,
                                              "far": dataclasses.replace(control.path("paper-fig4"),
                                                                         centre=(0.0, 2.0, 0.1))})
    ctl, fw = _at_rest_pose(far)
    reply = ctl.request({"cmd": "start", "path": "far"})
    assert not reply["ok"] and "out of reach" in reply["error"] and ctl.modes.mode == Mode.DISABLED


@pytest.mark.slow
def test_the_approach_from_the_rest_pose_meets_the_issue_goals(repo):
    """Lock-step, the shipped configs: for both paper paths no fault, converged within 10 s,
    <= 0.5 mm after, every joint <= 1 rad/s, the wrist <= 200 mm/s, <= 100 saturated cycles."""
    from cpmctl.experiments.approach import run_approach_experiment

    out = run_approach_experiment(str(repo / "config" / "controller.yaml"), str(repo / "config" / "emulator.yaml"),
                                  duration=9.0, progress=False)
    assert set(out["runs"]) == {"paper-fig3", "paper-fig4"}
    for name, m in out["runs"].items():
        assert m["faults"] == 0, (name, m["fault_reasons"])
        assert m["converge_s"] is not None and m["converge_s"] <= 10.0, name
        assert m["transversal_max_mm"] <= 0.5, name
        assert max(m["joint_speed_max_rad_s"]) <= 1.0, name
        assert m["wrist_speed_max_mm_s"] <= 200.0, name
        assert m["saturated_cycles"] <= 100, name
    assert out["runs"]["paper-fig4"]["governed"] and out["runs"]["paper-fig4"]["approach_s"] is not None


def test_the_approach_experiment_cli_json_contract(repo):
    import json
    import subprocess
    import sys

    def cli(*a):
        return subprocess.run([sys.executable, "-m", "cpmctl", "experiment", "approach", *a], capture_output=True,
                              text=True, cwd=repo, timeout=300)

    res = cli("--duration", "0.5")
    assert res.returncode == 2 and "longer than the settle time" in res.stderr and "Traceback" not in res.stderr
    res = cli("--json", "--quiet", "--duration", "2")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["experiment"] == "approach" and set(out["runs"]) == {"paper-fig3", "paper-fig4"}
    keys = {"faults", "converge_s", "transversal_max_mm", "joint_speed_max_rad_s", "wrist_speed_max_mm_s",
            "saturated_cycles"}
    for m in out["runs"].values():
        assert keys <= set(m) and len(m["joint_speed_max_rad_s"]) == 4 and m["faults"] == 0
    fig4 = out["runs"]["paper-fig4"]
    assert fig4["governed"] and fig4["approach_s"] is None and fig4["converge_s"] is None  # 2 s: still on its way
    assert not out["runs"]["paper-fig3"]["governed"]


def test_status_lines_show_the_phase(control):
    from cpmctl.cli.client_cmd import format_status

    loop = {"rate_hz": 1000.0, "period_error_us_p99": 1.0, "exec_us_p99": 30.0, "missed_cycles": 0}
    ctl, fw = _at_rest_pose(control)
    ctl.request({"cmd": "start", "path": "paper-fig4"})
    run(ctl, fw, 100)
    text = format_status({**ctl.status(), "loop": loop})
    assert "phase              approach: 2 % of 5.7 s, from 641 mm off" in text
    ctl.request({"cmd": "stop"})
    run(ctl, fw, 1)
    assert "(stopping)" in format_status({**ctl.status(), "loop": loop})
    ctl2, _ = _at_rest_pose(control)
    ctl2.request({"cmd": "start", "path": "paper-fig3"})
    assert "phase              follow" in format_status({**ctl2.status(), "loop": loop})


def test_an_arm_that_never_gets_there_is_an_approach_timeout_not_a_far_hand_over(control):
    ctl, fw = _at_rest_pose(control)  # the double's arm never moves: the move "ends" 641 mm off
    ctl.request({"cmd": "start", "path": "paper-fig4"})
    T = ctl.approach.duration
    run(ctl, fw, int((T + ctl.rt.approach.settle_timeout) / 1e-3) - 5)
    assert ctl.modes.mode == Mode.PATH and ctl.approach is not None  # waiting for the arm
    run(ctl, fw, 10)
    assert ctl.modes.mode == Mode.FAULT and ctl.approach is None
    f = ctl.faults[0]
    assert f.code.name == "APPROACH_TIMEOUT" and "640.6 mm from the path" in f.reason and f.controlled_stop
    run(ctl, fw, int(ctl.rt.safety.controlled_stop_time / 1e-3) + 2)
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]


def test_the_metrics_of_a_known_decay():
    """dist = 0.1 exp(-t) m stays under 1 mm from t = ln 100; 1 s later it is 0.1 exp(-ln 100 - 1)."""
    from cpmctl.experiments.approach import approach_metrics

    t = np.arange(0.0, 10.0, 1e-3)
    dist = 0.1 * np.exp(-t)
    qd = np.outer(np.sin(t), [0.1, -0.2, 0.3, -0.4])
    ws = np.where(t < 2.0, 0.15, 0.1)
    m = approach_metrics(t, dist, qd, ws, handover_index=1500)
    assert abs(m["converge_s"] - math.log(100.0)) < 1e-3
    assert abs(m["transversal_max_mm"] - 100.0 * math.exp(-math.log(100.0) - 1.0)) < 1e-3
    assert np.allclose(m["joint_speed_max_rad_s"], [0.1, 0.2, 0.3, 0.4], rtol=1e-6)
    assert m["wrist_speed_max_mm_s"] == pytest.approx(150.0) and m["approach_s"] == pytest.approx(1.5)
    never = approach_metrics(t, np.full_like(t, 0.002), qd, ws, None)
    assert never["converge_s"] is None and never["transversal_max_mm"] is None


def test_a_far_pid_start_approaches_its_trajectory_start_first(control):
    ctl, fw = _at_rest_pose(control)
    assert ctl.request({"cmd": "start", "path": "paper-fig4", "controller": "pid", "trajectory_start": 0.0})["ok"]
    p = control.path("paper-fig4")
    sigma0 = np.asarray(p.centre) + p.radius * np.asarray(p.frame)[0]  # sigma(0) of (17)
    assert ctl.modes.mode == Mode.TRAJECTORY and ctl.status()["phase"] == "approach"
    assert np.allclose(ctl.approach.y_target, sigma0, atol=1e-12) and ctl.approach.arc0 == 0.0
    ctl2, _ = _at_rest_pose(control)  # without trajectory_start: the nearest point, like PATH
    ctl2.request({"cmd": "start", "path": "paper-fig4", "controller": "pid"})
    y0 = np.zeros(4)
    wrist_output_k(REST, control.model.P, y0)
    assert np.allclose(ctl2.approach.y_target, p.nearest_point(y0[:3], 1e-3))


def test_a_pid_trajectory_starts_where_and_when_the_approach_hands_over(repo, control):
    """Lock-step against the emulator: the PID reference starts at sigma(0) at the hand-over."""
    from cpmctl.config.controller import load_controller
    from cpmctl.config.emulator import load_emulator
    from cpmctl.config.runtime import runtime_sections
    from cpmctl.control import layout as CL
    from cpmctl.emulator.inprocess import InProcessEmulator

    rt = runtime_sections(load_controller(str(repo / "config" / "controller.yaml")))
    emu = InProcessEmulator(load_emulator(str(repo / "config" / "emulator.yaml")))
    try:
        ctl = Controller(control, rt, emu.host_link)
        ctl.handshake(sleep=emu.sleep)
        assert ctl.request({"cmd": "start", "path": "paper-fig4", "controller": "pid", "trajectory_start": 0.0})["ok"]
        qd_max = np.zeros(4)
        while ctl.approach is not None and ctl.now < 10.0:
            ctl.cycle(ctl.now + ctl.period)
            emu.service()
            qd_max = np.maximum(qd_max, np.abs(emu.qd))
        assert ctl.approach is None and ctl.modes.mode == Mode.TRAJECTORY and not ctl.faults
        assert ctl.last_approach["handover_distance_mm"] < ctl.rt.approach.handover_distance * 1e3
        assert np.all(qd_max <= 0.5)
        ctl.cycle(ctl.now + ctl.period)
        emu.service()
        assert abs(ctl.run.holder.state[CL.PS_ARC_REF] - ctl.speed_ref * ctl.period) < 1e-9  # one step from 0
    finally:
        emu.close()
