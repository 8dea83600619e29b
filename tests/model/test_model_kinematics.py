"""h(q), its Jacobian, J' q' and the closed-form IK against the paper's formula and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.model.kinematics import inverse_kinematics_k, output_jacobian_dot_qd_k


def random_q(rng, model):
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    return lo + (hi - lo) * rng.random(4)


def paper_h(q, a2, a3, d1):
    """Sec. IV-A, h(x_c), typed in from the paper."""
    x1, x2, x3, x4 = q
    return np.array(
        [
            math.cos(x1) * (a2 * math.cos(x2) + a3 * math.cos(x2 + x3)),
            math.sin(x1) * (a2 * math.cos(x2) + a3 * math.cos(x2 + x3)),
            a2 * math.sin(x2) + a3 * math.sin(x2 + x3) + d1,
            x2 + x3 + x4,
        ]
    )


def test_output_map_is_the_papers_h(model):
    g = model.params.geometry
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = random_q(rng, model)
        np.testing.assert_allclose(model.wrist_output(q), paper_h(q, g.a2, g.a3, g.d1), atol=1e-14)


def test_output_map_known_pose(model):
    # Arm straight out along x, horizontal: the wrist is at (a2 + a3, 0, d1).
    g = model.params.geometry
    np.testing.assert_allclose(model.wrist_output([0, 0, 0, 0.3]), [g.a2 + g.a3, 0, g.d1, 0.3], atol=1e-15)
    # Waist turned 90 deg, upper arm vertical, forearm horizontal: (0, a3, d1 + a2).
    np.testing.assert_allclose(
        model.wrist_output([math.pi / 2, math.pi / 2, -math.pi / 2, 0]), [0, g.a3, g.d1 + g.a2, 0], atol=1e-15
    )


def test_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = random_q(rng, model)
        J = model.output_jacobian(q)
        eps = 1e-6
        fd = np.column_stack(
            [(model.wrist_output(q + eps * e) - model.wrist_output(q - eps * e)) / (2 * eps) for e in np.eye(4)]
        )
        np.testing.assert_allclose(J, fd, atol=1e-8)


def test_jacobian_dot_qd_matches_finite_differences(model):
    rng = np.random.default_rng(3)
    out = np.empty(4)
    for _ in range(20):
        q = random_q(rng, model)
        qd = rng.normal(size=4)
        output_jacobian_dot_qd_k(q, qd, model.P, out)
        eps = 1e-6
        fd = (model.output_jacobian(q + eps * qd) - model.output_jacobian(q - eps * qd)) @ qd / (2 * eps)
        np.testing.assert_allclose(out, fd, atol=1e-7)


@pytest.mark.parametrize("elbow", [-1.0, 1.0])
def test_inverse_kinematics_round_trip(model, elbow):
    rng = np.random.default_rng(4)
    q = np.empty(4)
    for _ in range(50):
        q_true = random_q(rng, model)
        q_true[2] = elbow * abs(q_true[2])
        y = model.wrist_output(q_true)
        g = model.params.geometry
        if g.a2 * math.cos(q_true[1]) + g.a3 * math.cos(q_true[1] + q_true[2]) < 0.05:
            continue  # the IK returns the branch with the wrist in front of the waist axis
        assert inverse_kinematics_k(y, model.P, elbow, q) == 0
        np.testing.assert_allclose(model.wrist_output(q), y, atol=1e-12)
        np.testing.assert_allclose(q, q_true, atol=1e-9)


def test_inverse_kinematics_reports_out_of_reach_and_axis(model):
    q = np.zeros(4)
    assert inverse_kinematics_k(np.array([2.0, 0, 0.2, 0]), model.P, -1.0, q) == 1
    assert inverse_kinematics_k(np.array([0.0, 0, 0.5, 0]), model.P, -1.0, q) == 2
    assert np.all(q == 0)
