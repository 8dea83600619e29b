"""Actuator maps (14) against the mounting geometry, their derivatives, and l^-1(l(q)) = q."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.config.robot import ACTUATORS
from cpmctl.errors import ModelError


def joint_samples(model, n=40):
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    return [lo + (hi - lo) * t for t in np.linspace(0, 1, n)]


def test_extension_is_pin_distance_minus_housing(model):
    """l(q) = |P_a - P_h| - L with the pins placed from the mounting description, not from (14)."""
    for q in joint_samples(model):
        d = model.actuator_extension(q)
        for i, name in enumerate(ACTUATORS):
            act = getattr(model.params.actuators, name)
            ph = act.h * np.array([math.cos(act.housing_angle), math.sin(act.housing_angle)])
            ang = q[i + 1] + act.beta + act.housing_angle
            pa = act.a * np.array([math.cos(ang), math.sin(ang)])
            assert d[i] == pytest.approx(np.linalg.norm(pa - ph) - act.L, abs=1e-13)


def test_inverse_map_round_trip(model):
    for q in joint_samples(model, 200):
        d = model.actuator_extension(q)
        np.testing.assert_allclose(model.joint_angles_from_extension(d), q[1:], atol=1e-10)


def test_derivatives_match_finite_differences(model):
    eps = 1e-6
    for q in joint_samples(model)[1:-1]:
        dl, ddl = model.actuator_extension_derivatives(q)
        for i in range(3):
            e = np.zeros(4)
            e[i + 1] = eps
            fd1 = (model.actuator_extension(q + e)[i] - model.actuator_extension(q - e)[i]) / (2 * eps)
            fd2 = (
                model.actuator_extension_derivatives(q + e)[0][i] - model.actuator_extension_derivatives(q - e)[0][i]
            ) / (2 * eps)
            assert dl[i] == pytest.approx(fd1, rel=1e-7)
            assert ddl[i] == pytest.approx(fd2, rel=1e-5, abs=1e-9)


def test_virtual_work_torque_map(model):
    """tau = F dl/dq: power in = power out, F d' = tau q' (docs/paper-corrections.md#torque-map: the factor a_i)."""
    q = joint_samples(model)[17]
    dl, _ = model.actuator_extension_derivatives(q)
    for i, name in enumerate(ACTUATORS):
        act = getattr(model.params.actuators, name)
        d = model.actuator_extension(q)[i]
        zeta_corrected = act.a * act.h * math.sin(q[i + 1] + act.beta) / (act.L + d)
        assert dl[i] == pytest.approx(zeta_corrected, rel=1e-12)
        zeta_printed = act.h * math.sin(q[i + 1] + act.beta) / (act.L + d)
        assert abs(zeta_printed - dl[i]) > 0.1 * abs(dl[i])  # the printed zeta_i is not the torque map


def test_range_checks(model):
    with pytest.raises(ModelError, match=r"d\[1\] = 0.5 m is outside the elbow actuator stroke"):
        model.joint_angles_from_extension([0.05, 0.5, 0.05])
    with pytest.raises(ModelError, match="not finite"):
        model.joint_angles_from_extension([0.05, float("nan"), 0.05])
    with pytest.raises(ModelError, match=r"expected shape \(3,\)"):
        model.joint_angles_from_extension([0.05, 0.05])
    with pytest.raises(ModelError, match="outside \\(0, pi\\)"):
        model.actuator_extension([0, 3.5, -1.5, 1.0])
