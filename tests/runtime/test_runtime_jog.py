"""Jog: reference integration, velocity bounds, soft-limit stop, Cartesian straight line with the
pitch held (checked through h(q), the model's forward kinematics), and the lease."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.config.runtime import JogConfig
from cpmctl.errors import CommandError
from cpmctl.runtime.jog import JOG_AT_LIMIT, JOG_OK, Jog

DT = 1e-3
Q0 = np.array([0.3, 0.5, -1.3, 0.9])


@pytest.fixture()
def jog(model):
    return Jog(JogConfig(), model.P, model.joint_limits[:, 0], model.joint_limits[:, 1])


def run(jog, q_ref, n):
    qd_ref = np.zeros(4)
    flags = 0
    for _ in range(n):
        flags |= jog.step(q_ref.copy(), q_ref, qd_ref, DT)  # the arm follows the reference exactly
    return flags, qd_ref


def test_joint_jog_integrates_the_velocity(jog):
    jog.begin("joint", 1, -0.2, now=0.0)
    q_ref = Q0.copy()
    flags, qd_ref = run(jog, q_ref, 250)
    assert flags == JOG_OK
    assert q_ref[1] == pytest.approx(Q0[1] - 0.2 * 0.25, abs=1e-12)
    np.testing.assert_array_equal(np.delete(q_ref, 1), np.delete(Q0, 1))
    assert qd_ref[1] == -0.2


def test_joint_jog_stops_at_the_soft_limit(jog, model):
    hi = model.joint_limits[0, 1]
    q_ref = Q0.copy()
    q_ref[0] = hi - 0.001
    jog.begin("joint", 0, 0.3, now=0.0)
    flags, qd_ref = run(jog, q_ref, 100)
    assert flags & JOG_AT_LIMIT
    assert hi - 0.001 <= q_ref[0] <= hi
    assert qd_ref[0] == 0.0
    jog.begin("joint", 0, -0.3, now=1.0)  # moving back in is allowed
    flags, _ = run(jog, q_ref, 10)
    assert not flags & JOG_AT_LIMIT and q_ref[0] < hi - 0.002


def test_cartesian_jog_moves_the_wrist_on_a_straight_line_and_holds_the_pitch(jog, model):
    y0 = model.wrist_output(Q0)
    jog.begin("cartesian", 2, 0.04, now=0.0)  # +z at 40 mm/s
    q_ref = Q0.copy()
    flags, _ = run(jog, q_ref, 200)
    assert flags == JOG_OK
    y = model.wrist_output(q_ref)
    np.testing.assert_allclose(y - y0, [0.0, 0.0, 0.04 * 0.2, 0.0], atol=2e-6)


def test_cartesian_rates_are_scaled_to_the_joint_bounds(model):
    cfg = JogConfig(max_joint_velocity=(0.3, 0.02, 0.02, 0.02), max_cartesian_velocity=0.05)
    jog = Jog(cfg, model.P, model.joint_limits[:, 0], model.joint_limits[:, 1])
    jog.begin("cartesian", 0, 0.05, now=0.0)
    q_ref = Q0.copy()
    y0 = model.wrist_output(Q0)
    _, qd_ref = run(jog, q_ref, 100)
    assert np.max(np.abs(qd_ref) / np.array(cfg.max_joint_velocity)) == pytest.approx(1.0)
    dy = model.wrist_output(q_ref) - y0
    assert dy[0] > 0 and abs(dy[1]) < 1e-6 and abs(dy[2]) < 1e-6  # slower, same direction


def test_velocity_bounds_and_arguments_are_validated(jog):
    assert jog.validate(2, None, 0.3) == ("joint", 1, 0.3)
    assert jog.validate(None, "y", -0.05) == ("cartesian", 1, -0.05)
    for args, text in (
        ((2, None, 0.31), "exceeds the limit 0.3 rad/s"),
        ((None, "z", 0.06), "exceeds the limit 0.05 m/s"),
        ((5, None, 0.1), "'joint' must be 1..4"),
        ((None, "w", 0.1), "'axis' must be one of x, y, z"),
        ((1, "x", 0.1), "exactly one of"),
        ((1, None, float("nan")), "finite number"),
    ):
        with pytest.raises(CommandError, match=text):
            jog.validate(*args)


def test_the_lease_lapses_exactly_one_lease_after_the_last_renewal(jog):
    jog.begin("joint", 0, 0.1, now=10.0)
    assert not jog.expired(10.199)
    jog.renew(10.15)
    assert not jog.expired(10.349)
    assert jog.expired(10.35)
