"""Closed loop with the plant exactly equal to the model (simulating the same equations (15)).

Control is re-evaluated at every RK4 stage, so the transversal dynamics are exactly
xi' = (A_perp + B_perp K) xi (23); the test checks that against the eigen-decomposition of
A_perp + B_perp K, independently of the controller code.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_nominal import Plant, ideal_transmission, simulate

from cpmctl.control import layout as L
from cpmctl.control.gains import closed_loop_matrix
from cpmctl.control.runner import PathFollower
from cpmctl.model.kinematics import inverse_kinematics_k, output_jacobian_k

DT = 1e-3


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    # these plants are the ideal (15): the law's model must be too (screw-friction term off)
    return ideal_transmission(load_control(str(repo / "config" / "controller.yaml")))


def off_path_start(control, path, arc, dr, dn, dpsi):
    """q with the wrist dr outside the circle, dn along its normal and the pitch off by dpsi."""
    Y = np.array(path.frame)
    th = arc / path.radius
    y = path.point(arc)
    y[:3] += dr * (np.cos(th) * Y[0] + np.sin(th) * Y[1]) + dn * Y[2]
    y[3] += dpsi
    q = np.zeros(4)
    assert inverse_kinematics_k(y, control.model.P, float(control.elbow_sign), q) == 0
    return q


@pytest.mark.parametrize("path_name", ["paper-fig3", "paper-fig4"])
def test_off_path_start_converges_at_the_rate_of_the_closed_loop_poles(control, path_name):
    path = control.path(path_name)
    K = np.array(control.controllers.transversal.K)
    # a tangential Kp of 80 1/s: the shipped 120 kicks the arm from rest with Kp speed_ref = 12 m/s^2,
    # which saturates 24 V at the start; this test is about K's poles, which the kick does not touch
    c = control.controllers
    soft = dataclasses.replace(control, controllers=dataclasses.replace(
        c, tangential=dataclasses.replace(c.tangential, Kp=80.0, Ki=1600.0)))
    ctl = PathFollower(control.model.P, path, soft.tfl_gains("state_feedback"))
    q0 = off_path_start(control, path, 0.02, 0.01, 0.005, 0.05)
    run = simulate(Plant(control.model.P), ctl, q0, np.zeros(4), 3.0, DT, continuous=True)
    assert not np.any(run.flags), "the test start must not saturate or hit a singularity"
    xi = run.diag[:, L.D_XI : L.D_XI + 6]

    # xi(t) = exp((A + BK) t) xi(0), by the eigen-decomposition of A + BK
    lam, V = np.linalg.eig(closed_loop_matrix(K))
    c = np.linalg.solve(V, xi[0])
    for t in (0.05, 0.2, 0.5):
        k = int(round(t / DT))
        predicted = (V @ (np.exp(lam * run.t[k]) * c)).real
        assert np.allclose(xi[k], predicted, rtol=1e-6, atol=1e-9 * np.abs(xi[0]).max())

    # the decay rate of ||xi|| is the slowest pole
    slowest = lam.real.max()
    i1, i2 = int(0.4 / DT), int(1.0 / DT)
    rate = np.polyfit(run.t[i1:i2], np.log(np.linalg.norm(xi[i1:i2], axis=1)), 1)[0]
    print(f"{path_name}: fitted decay rate of ||xi|| {rate:.4f} 1/s, slowest pole {slowest:.4f} 1/s")
    assert rate == pytest.approx(slowest, rel=0.01)

    # once converged: on the circle to 1e-6 m, and the speed at eta_2^2ref
    settled = run.t >= 1.5
    assert run.diag[settled, L.D_DISTANCE].max() < 1e-6
    speed_ref = control.controllers.tangential.speed_ref
    assert abs(run.diag[-1, L.D_ETA + 1] - speed_ref) < 1e-6
    assert np.abs(run.diag[run.t >= 2.5, L.D_ETA + 1] - speed_ref).max() < 1e-4
    # the unwrapped arc position advances continuously past the branch cut at +-r pi
    arc = run.diag[:, L.D_ETA]
    assert np.abs(np.diff(arc)).max() < 0.2 * DT + 1e-6
    assert arc[-1] - arc[0] > 0.2


@pytest.mark.parametrize("mode", ["robust", "state_feedback"])
def test_path_is_invariant_from_on_path_start_with_tangent_velocity(control, mode):
    path = control.path("paper-fig4")
    P = control.model.P
    speed = control.controllers.tangential.speed_ref
    arc0 = 0.1
    q0 = np.zeros(4)
    assert inverse_kinematics_k(path.point(arc0), P, float(control.elbow_sign), q0) == 0
    tangent = (path.point(arc0 + 1e-7) - path.point(arc0 - 1e-7)) / 2e-7
    J = np.zeros((4, 4))
    output_jacobian_k(q0, P, J)
    qd0 = np.linalg.solve(J, tangent * speed)
    ctl = PathFollower(P, path, control.tfl_gains(mode))
    run = simulate(Plant(P), ctl, q0, qd0, 2.0, DT, continuous=True)
    assert not np.any(run.flags)
    xi = run.diag[:, L.D_XI : L.D_XI + 6]
    assert np.abs(xi[0]).max() < 1e-9  # started on Gamma*
    assert np.abs(xi).max() < 1e-8  # and stays there
    assert run.diag[:, L.D_DISTANCE].max() < 1e-8
    assert run.diag[-1, L.D_ETA] - run.diag[0, L.D_ETA] == pytest.approx(speed * 2.0, rel=1e-3)
