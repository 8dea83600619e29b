"""The joint-space following-error and stall checks (cpmctl/runtime/motion_check.py) on
hand-made inputs: the LinuxCNC-style bound min_ferror + ferror |q'_ref|, arming, the stall
timer that needs a large command AND no motion without a break, and the gravity-hold voltage
u_g = A^-1 G against the model's own (15) evaluated by the NumPy-level RobotModel."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.config.control import load_control
from cpmctl.config.runtime import SafetyConfig
from cpmctl.runtime.motion_check import MC_FOLLOWING, MC_OK, MC_STALL, W_LEN, MotionCheck, hold_voltage_k

Q = np.array([0.3, 0.6, -1.6, 1.0])
Z = np.zeros(4)
T = 1e-3


@pytest.fixture(scope="module")
def model(repo):
    return load_control(str(repo / "config" / "controller.yaml")).model


def mc(model, **kw):
    return MotionCheck(SafetyConfig(**kw), model.P)


def test_the_gravity_hold_voltage_is_a_inverse_g_of_the_model(model):
    out = np.zeros(4)
    for q in (Q, np.array([-1.0, 0.1, -2.2, 0.6]), np.array([2.0, 1.1, -1.0, 1.8])):
        hold_voltage_k(q, model.P, np.zeros(W_LEN), out)
        expected = np.linalg.solve(model.input_matrix(q), model.bias_forces(q, np.zeros(4)))
        np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-12)


def test_the_following_error_bound_grows_with_the_reference_speed(model):
    m = mc(model, following_error_min=0.02, following_error_per_speed=0.1)
    ref = Q.copy()
    assert m.check(Q, Z, ref, Z, True, Z, T) == MC_OK  # arms: at the reference
    ref[2] += 0.025
    assert m.check(Q, Z, ref, Z, True, Z, T) == MC_FOLLOWING  # 25 mrad > 20 mrad at standstill
    assert "elbow joint q3 following error 0.0250 rad exceeds the bound 0.0200 rad" in m.describe(MC_FOLLOWING)
    qd_ref = np.array([0.0, 0.0, 0.1, 0.0])  # at 0.1 rad/s the bound is 30 mrad
    assert m.check(Q, Z, ref, qd_ref, True, Z, T) == MC_OK
    ref[2] += 0.006
    assert m.check(Q, Z, ref, qd_ref, True, Z, T) == MC_FOLLOWING


def test_the_following_error_arms_only_once_inside_the_bound(model):
    m = mc(model, following_error_min=0.02, deviation_arm_fraction=0.5)
    ref = Q + np.array([0.0, 0.5, 0.0, 0.0])  # the PID's reference starts far off (approach)
    for _ in range(5):
        assert m.check(Q, Z, ref, Z, True, Z, T) == MC_OK
    spike = np.array([0.0, 100.0, 0.0, 0.0])  # a jump of the reference: a huge q'_ref for a cycle
    assert m.check(Q, Z, ref, spike, True, Z, T) == MC_OK  # does not arm it (standstill bound)
    ref[1] = Q[1] + 0.03
    assert m.check(Q, Z, ref, Z, True, Z, T) == MC_OK  # still disarmed
    ref[1] = Q[1] + 0.009  # within half the standstill bound: arms
    assert m.check(Q, Z, ref, Z, True, Z, T) == MC_OK
    ref[1] = Q[1] + 0.03
    assert m.check(Q, Z, ref, Z, True, Z, T) == MC_FOLLOWING
    m.restart()  # a new mode disarms
    assert m.check(Q, Z, ref, Z, True, Z, T) == MC_OK


def test_a_large_command_without_motion_stalls_after_the_stall_time(model):
    m = mc(model, stall_voltage=6.0, stall_speed=0.02, stall_time=0.05)
    ug = np.zeros(4)
    hold_voltage_k(Q, model.P, np.zeros(W_LEN), ug)
    u = ug.copy()
    u[1] += 6.5  # 6.5 V beyond the hold voltage on the shoulder
    for _ in range(49):
        assert m.check(Q, Z, Q, Z, False, u, T) == MC_OK
    assert m.check(Q, Z, Q, Z, False, u, T) == MC_STALL  # the 50th millisecond
    assert "shoulder joint q2 stalled: 6.5 V" in m.describe(MC_STALL)


def test_the_stall_timer_needs_an_unbroken_stall(model):
    m = mc(model, stall_voltage=6.0, stall_speed=0.02, stall_time=0.05)
    ug = np.zeros(4)
    hold_voltage_k(Q, model.P, np.zeros(W_LEN), ug)
    u = ug.copy()
    u[3] -= 10.0
    moving = np.array([0.0, 0.0, 0.0, -0.05])  # the wrist moves: no stall, the timer restarts
    for k in range(200):
        qd = moving if k % 40 == 39 else Z
        assert m.check(Q, qd, Q, Z, False, u, T) == MC_OK
    assert m.check(Q, Z, Q, Z, False, ug + 5.9, T) == MC_OK  # below stall_voltage: never
    big = ug.copy()
    big[0] = 24.0
    fast = np.array([3.0, 0.0, 0.0, 0.0])  # saturated but moving (an acceleration): fine
    for _ in range(200):
        assert m.check(Q, fast, Q, Z, False, big, T) == MC_OK
