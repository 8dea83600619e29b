"""PID trajectory-tracking baseline: inverse kinematics, reference velocities, reference timing,
closed loop with the exact model, and the paper's point that tracking "cuts across" the cylinder
while path following converges to the nearest point."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_nominal import Plant, ideal_transmission, simulate

from cpmctl.control import layout as L
from cpmctl.control.runner import PathFollower, PidTracker
from cpmctl.model.kinematics import inverse_kinematics_k, wrist_output_k

DT = 1e-3


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    # these plants are the ideal (15): the law's model must be too (screw-friction term off)
    return ideal_transmission(load_control(str(repo / "config" / "controller.yaml")))


def ik(control, y, sign=None):
    q = np.zeros(4)
    sign = float(control.elbow_sign if sign is None else sign)
    status = inverse_kinematics_k(np.asarray(y, float), control.model.P, sign, q)
    return status, q


def test_inverse_kinematics_round_trip_on_both_branches(control):
    rng = np.random.default_rng(2)
    P = control.model.P
    y = np.zeros(4)
    for _ in range(200):
        q_true = np.array([rng.uniform(-2.5, 2.5), rng.uniform(-0.5, 1.5), rng.uniform(-2.8, 2.8), rng.uniform(-1, 1)])
        if abs(q_true[2]) < 0.05:
            continue
        wrist_output_k(q_true, P, y)
        status, q = ik(control, y, sign=np.sign(q_true[2]))
        assert status == 0
        y2 = np.zeros(4)
        wrist_output_k(q, P, y2)
        assert np.allclose(y2, y, atol=1e-12)
        assert np.sign(q[2]) == np.sign(q_true[2])  # the requested elbow branch


def test_reference_velocities_match_finite_differences_of_the_ik(control):
    path = control.path("paper-fig4")
    speed = 0.1
    ctl = PidTracker(control.model.P, path, control.pid_gains(speed_ref=speed))
    _, q_meas = ik(control, path.point(0.0))
    h = 1e-6
    for arc in (0.0, 0.1, 0.3, 0.55):
        ctl.reset()
        ctl.start_at(arc)
        assert ctl.step(q_meas, np.zeros(4), 0.0) & L.F_ZERO_OUTPUT == 0
        qdref = ctl.work[L.W_QDREF : L.W_QDREF + 4]
        qref = ctl.diag[L.D_QREF : L.D_QREF + 4]
        assert np.allclose(qref, ik(control, path.point(arc))[1], atol=1e-14)
        fd = (ik(control, path.point(arc + h))[1] - ik(control, path.point(arc - h))[1]) / (2 * h) * speed
        assert np.allclose(qdref, fd, rtol=1e-6, atol=1e-9)


def test_reference_advances_at_eta_ref_over_r(control):
    path = control.path("paper-fig3")
    ctl = PidTracker(control.model.P, path, control.pid_gains(speed_ref=0.1))
    _, q = ik(control, path.point(0.0))
    ctl.step(q, np.zeros(4), DT)
    s0 = ctl.state[L.PS_ARC_REF] - 0.1 * DT
    assert s0 == pytest.approx(0.0, abs=1e-12)  # started at the measured projection
    for _ in range(999):
        ctl.step(q, np.zeros(4), DT)
    theta = ctl.state[L.PS_ARC_REF] / path.radius
    assert theta == pytest.approx(0.1 / path.radius * 1.0, rel=1e-9)  # theta' = eta_ref / r over 1 s


def test_pid_tracks_the_circle_with_the_exact_model(control):
    path = control.path("paper-fig4")
    _, q0 = ik(control, path.point(0.0))
    ctl = PidTracker(control.model.P, path, control.pid_gains())
    run = simulate(Plant(control.model.P), ctl, q0, np.zeros(4), 3.0, DT)
    settled = run.t > 1.0
    assert not np.any(run.flags[settled])
    qref = run.diag[settled, L.D_QREF : L.D_QREF + 4]
    assert np.abs(run.q[settled] - qref).max() < 2e-3  # rad: a PID lags a moving reference a little
    assert run.diag[settled, L.D_DISTANCE].max() < 1e-3  # m
    assert run.diag[settled, L.D_ETA + 1].mean() == pytest.approx(0.1, rel=0.01)


def test_tracking_cuts_across_the_cylinder_where_path_following_does_not(control):
    """Start 3 cm outside the circle with the PID reference a quarter turn ahead (the robot has
    'fallen behind'): tracking heads straight for the moving reference, through the cylinder;
    path following converges to the nearest point of the path."""
    path = control.path("paper-fig4")
    Y = np.array(path.frame)
    y0 = path.point(0.0)
    y0[:3] += 0.03 * Y[0]
    _, q0 = ik(control, y0)
    pid = PidTracker(control.model.P, path, control.pid_gains())
    pid.start_at(0.5 * math.pi * path.radius)
    tfl = PathFollower(control.model.P, path, control.tfl_gains("robust"))
    plant = Plant(control.model.P)
    pid_run = simulate(plant, pid, q0, np.zeros(4), 2.0, DT)
    tfl_run = simulate(plant, tfl, q0, np.zeros(4), 2.0, DT)
    pid_inside = -pid_run.diag[:, L.D_XI].min()  # xi_1^1 < 0: inside the cylinder [m]
    tfl_inside = -tfl_run.diag[:, L.D_XI].min()
    print(f"\ndeepest excursion inside the cylinder: PID tracking {pid_inside * 1e3:.1f} mm, "
          f"path following {max(tfl_inside, 0) * 1e3:.3f} mm")
    assert pid_inside > 0.02
    assert tfl_inside < 2e-3  # the overshoot of the (K + K0) poles (damping 0.75), vs 30 mm initial error
    assert np.all(np.isfinite(pid_run.u)) and np.all(np.isfinite(tfl_run.u))
    assert tfl_run.diag[-500:, L.D_DISTANCE].max() < 1e-5
