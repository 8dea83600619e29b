"""The assumed cpm.yaml makes both experiment circles of the paper feasible at 0.1 m/s:
inside the joint limits and strokes, clear of singularities, and within the voltage limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.model.kinematics import inverse_kinematics_k, output_jacobian_dot_qd_k

CIRCLES = {
    # Fig. 3 vertical circle (right-handed: docs/paper-corrections.md#fig-3-frame), Fig. 4 horizontal.
    "paper-fig3": (np.array([0.5, 0.0, 0.0]), np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float).T),
    "paper-fig4": (np.array([0.0, 0.5, 0.1]), np.eye(3)),
}
R, SPEED = 0.1, 0.1


@pytest.mark.parametrize("name", sorted(CIRCLES))
def test_circle_feasible_at_100_mm_per_s(model, name):
    centre, Y = CIRCLES[name]
    w = SPEED / R  # theta'
    V = model.voltage_limit
    worst = dict(
        volt=0.0, joint_margin=math.inf, stroke_margin=math.inf, sin_act=math.inf, sin_elbow=math.inf, cond=0.0
    )
    q = np.zeros(4)
    jdq = np.empty(4)
    for th in np.linspace(0, 2 * np.pi, 721):
        p = centre + Y @ (R * np.array([math.cos(th), math.sin(th), 0]))
        dp = Y @ (R * w * np.array([-math.sin(th), math.cos(th), 0]))
        ddp = Y @ (-R * w * w * np.array([math.cos(th), math.sin(th), 0]))
        assert inverse_kinematics_k(np.r_[p, 0.0], model.P, -1.0, q) == 0
        J = model.output_jacobian(q)
        qd = np.linalg.solve(J, np.r_[dp, 0.0])
        output_jacobian_dot_qd_k(q, qd, model.P, jdq)
        qdd = np.linalg.solve(J, np.r_[ddp, 0.0] - jdq)
        # Voltage that the nominal model needs for exactly this motion: A u = M q'' + C~ q' + G.
        u = np.linalg.solve(model.input_matrix(q), model.mass_matrix(q) @ qdd + model.bias_forces(q, qd))
        worst["volt"] = max(worst["volt"], np.abs(u).max())
        lim = model.joint_limits
        worst["joint_margin"] = min(worst["joint_margin"], np.min(q - lim[:, 0]), np.min(lim[:, 1] - q))
        d = model.actuator_extension(q)
        worst["stroke_margin"] = min(
            worst["stroke_margin"], np.min(d - model.stroke[:, 0]), np.min(model.stroke[:, 1] - d)
        )
        betas = [
            model.params.actuators.shoulder.beta,
            model.params.actuators.elbow.beta,
            model.params.actuators.wrist.beta,
        ]
        worst["sin_act"] = min(worst["sin_act"], min(math.sin(q[i + 1] + betas[i]) for i in range(3)))
        worst["sin_elbow"] = min(worst["sin_elbow"], abs(math.sin(q[2])))
        worst["cond"] = max(worst["cond"], np.linalg.cond(J))
    print(name, {k: round(v, 4) for k, v in worst.items()})
    assert worst["volt"] < 0.6 * V, "needs more than 60 % of the voltage limit"
    assert worst["joint_margin"] > math.radians(5)
    assert worst["stroke_margin"] > 0.005
    assert worst["sin_act"] > 0.5  # actuators keep authority (dl/dq far from 0)
    assert worst["sin_elbow"] > 0.5  # far from the elbow singularity q3 = 0, pi
    assert worst["cond"] < 50
