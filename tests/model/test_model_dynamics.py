"""The combined model (15) against physics: SPD inertia, Christoffel structure, a gradient-field G,
energy conservation, and the stroke average of the actuator inertia against a point-mass sum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.model import layout as L
from cpmctl.model.inertia import actuator_pi_k, stroke_average_actuator_pi
from cpmctl.model.rigid_body import potential_energy
from cpmctl.model.robot_model import RobotModel, actuator_mass_data


def random_q(rng, model, margin=0.02):
    lo, hi = model.joint_limits[:, 0] + margin, model.joint_limits[:, 1] - margin
    return lo + (hi - lo) * rng.random(4)


def test_mass_matrix_symmetric_positive_definite_over_workspace(model):
    rng = np.random.default_rng(10)
    for _ in range(300):
        M = model.mass_matrix(random_q(rng, model, 0.0))
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0


def test_coriolis_is_christoffel_of_mass_matrix(model):
    """C(q,q')q' from bias_forces equals the Christoffel sum of numerically differentiated M(q)."""
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(10):
        q = random_q(rng, model)
        qd = rng.normal(scale=0.5, size=4)
        dM = np.array(
            [(model.mass_matrix(q + eps * e) - model.mass_matrix(q - eps * e)) / (2 * eps) for e in np.eye(4)]
        )
        # c_k = sum_ij (dM_kj/dq_i - 1/2 dM_ij/dq_k) qd_i qd_j
        c = np.einsum("ikj,i,j->k", dM, qd, qd) - 0.5 * np.einsum("kij,i,j->k", dM, qd, qd)
        # bias(q, qd) - bias(q, 0) is C~ q'; remove the motor damping part, which is not inertial.
        damping = np.zeros(4)
        P = model.P
        damping[0] = P[L.mot_index(0, L.MOT_R)] ** 2 * P[L.mot_index(0, L.MOT_B)] * qd[0]
        dl, _ = model.actuator_extension_derivatives(q)
        for k in range(3):
            rr = P[L.mot_index(k + 1, L.MOT_R)] * P[L.mot_index(k + 1, L.MOT_RHO)]
            damping[k + 1] = rr * P[L.mot_index(k + 1, L.MOT_B)] * dl[k] ** 2 * qd[k + 1]
        coriolis = model.bias_forces(q, qd) - model.bias_forces(q, np.zeros(4)) - damping
        np.testing.assert_allclose(coriolis, c, rtol=1e-5, atol=1e-6 * np.abs(c).max())


def test_gravity_is_a_gradient_field(model):
    """G = grad P: its Jacobian is symmetric (curl-free) and its loop integral vanishes."""
    rng = np.random.default_rng(12)
    G = lambda q: model.bias_forces(q, np.zeros(4))
    eps = 1e-6
    for _ in range(10):
        q = random_q(rng, model)
        H = np.column_stack([(G(q + eps * e) - G(q - eps * e)) / (2 * eps) for e in np.eye(4)])
        np.testing.assert_allclose(H, H.T, atol=1e-6 * np.abs(H).max())
    # Work of G around a closed loop in (q2, q3) is zero; around the same loop, the work of a
    # rotational field would not be.
    q0 = np.array([0.3, 0.6, -1.6, 1.2])
    t = np.linspace(0, 2 * np.pi, 4001)
    path = q0 + np.outer(np.cos(t), [0, 0.3, 0.2, 0.1]) + np.outer(np.sin(t), [0.2, 0.1, 0.3, 0.2])
    work = sum(G(0.5 * (a + b)) @ (b - a) for a, b in zip(path[:-1], path[1:], strict=True))
    scale = np.abs([G(p) for p in path]).max() * 0.6
    assert abs(work) < 1e-6 * scale


def test_gravity_of_a_known_pose(model):
    """Arm straight out horizontally, q1 = 0: the shoulder carries every mass beyond it at its lever arm."""
    q = np.array([0.0, 0.0, -1.0, 1.0])
    # Finite difference of the potential in q2 (the independent fact: G = dP/dq).
    eps = 1e-6
    e = np.array([0, eps, 0, 0])
    dP = (potential_energy(q + e, model.P) - potential_energy(q - e, model.P)) / (2 * eps)
    assert model.bias_forces(q, np.zeros(4))[1] == pytest.approx(dP, rel=1e-7)


def _energy_conserving_model(model):
    P = model.P.copy()
    for j in range(4):
        P[L.mot_index(j, L.MOT_B)] = 0.0
    m = RobotModel(model.params)
    m.P = P
    return m


def test_unforced_undamped_simulation_conserves_energy(model):
    """u = 0, B = 0, no friction: total energy 1/2 q'^T M q' + P(q) is constant along RK4."""
    m = _energy_conserving_model(model)

    def f(x):
        q, qd = x[:4], x[4:]
        M = m.mass_matrix(q)
        return np.concatenate([qd, np.linalg.solve(M, -m.bias_forces(q, qd))])

    def energy(x):
        q, qd = x[:4], x[4:]
        return 0.5 * qd @ m.mass_matrix(q) @ qd + potential_energy(q, m.P)

    x = np.array([0.2, 0.6, -1.6, 1.2, 0.8, 0.3, -0.4, 0.5])
    e0 = energy(x)
    ke0 = 0.5 * x[4:] @ m.mass_matrix(x[:4]) @ x[4:]
    dt = 2e-4
    q_span = [x[:4].copy(), x[:4].copy()]
    for _ in range(1500):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q_span[0] = np.minimum(q_span[0], x[:4])
        q_span[1] = np.maximum(q_span[1], x[:4])
    assert np.all(q_span[1] - q_span[0] > 0.01)  # it really moved and exchanged energy
    assert abs(energy(x) - e0) < 1e-7 * ke0


def test_stroke_average_matches_point_mass_sum(model):
    """The averaged actuator inertia equals a brute-force sum over point masses along both segments."""
    angles, m_h, m_r = actuator_mass_data(model.params)
    avg = stroke_average_actuator_pi(model.P, angles, m_h, m_r)
    P = model.P
    for i in range(3):
        a, h, beta, Lh = (P[L.act_index(i, k)] for k in (L.ACT_A, L.ACT_H, L.ACT_BETA, L.ACT_L))
        d0, d1 = P[L.act_index(i, L.ACT_DMIN)], P[L.act_index(i, L.ACT_DMAX)]
        acc = np.zeros(10)
        ds = np.linspace(d0, d1, 401)
        n = 400
        s = (np.arange(n) + 0.5) / n
        for d in ds:
            q = math.acos((a * a + h * h - (Lh + d) ** 2) / (2 * a * h)) - beta
            ph = h * np.array([math.cos(angles[i]), math.sin(angles[i]), 0])
            ang = q + beta + angles[i]
            pa = a * np.array([math.cos(ang), math.sin(ang), 0])
            e = (pa - ph) / np.linalg.norm(pa - ph)
            pts = np.vstack([ph + np.outer(s * Lh, e), ph + np.outer(d + s * Lh, e)])
            ms = np.concatenate([np.full(n, m_h[i] / n), np.full(n, m_r[i] / n)])
            S = (ms[:, None, None] * pts[:, :, None] * pts[:, None, :]).sum(0)
            I = np.trace(S) * np.eye(3) - S
            pi = [ms.sum(), *(ms @ pts), I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]]
            acc += np.array(pi) * (1.0 if d0 < d < d1 else 0.5)  # trapezoid weights
        acc /= len(ds) - 1
        np.testing.assert_allclose(avg[i], acc, rtol=2e-4, atol=1e-7)
        # And the varying inertia really varies over the stroke (the nominal model's error source).
        lo, hi = np.zeros(10), np.zeros(10)
        actuator_pi_k(
            i, math.acos((a * a + h * h - (Lh + d0) ** 2) / (2 * a * h)) - beta, P, angles[i], m_h[i], m_r[i], lo
        )
        actuator_pi_k(
            i, math.acos((a * a + h * h - (Lh + d1) ** 2) / (2 * a * h)) - beta, P, angles[i], m_h[i], m_r[i], hi
        )
        assert np.linalg.norm(hi[1:4] - lo[1:4]) > 0.05 * np.linalg.norm(avg[i][1:4])


def test_input_matrix_is_motor_gain_times_lever(model):
    """A_11 = r_1 K_1 and A_ii = r_i rho_i K_i l_i' (docs/model.md#combined-model): the static torque per volt."""
    q = np.array([0.1, 0.5, -1.5, 1.1])
    A = model.input_matrix(q)
    P = model.P
    dl, _ = model.actuator_extension_derivatives(q)
    assert A[0, 0] == pytest.approx(P[L.mot_index(0, L.MOT_R)] * P[L.mot_index(0, L.MOT_K)])
    for k in range(3):
        j = k + 1
        stall_force_per_volt = P[L.mot_index(j, L.MOT_R)] * P[L.mot_index(j, L.MOT_RHO)] * P[L.mot_index(j, L.MOT_K)]
        assert A[j, j] == pytest.approx(stall_force_per_volt * dl[k])
    assert np.count_nonzero(A - np.diag(np.diag(A))) == 0
