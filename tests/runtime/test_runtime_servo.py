"""The HOLD/JOG joint servo: gravity compensation at rest, and on the exact model (RK4 of (15))
the error obeys e'' + 2 z w e' + w^2 e = 0 (critically damped for z = 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_nominal import Plant

from cpmctl.config.runtime import HoldConfig
from cpmctl.runtime.servo import (
    SERVO_SATURATED,
    SERVO_STATE_LEN,
    SERVO_WORK_LEN,
    joint_servo_k,
    pack_servo,
)

Q0 = np.array([0.3, 0.5, -1.3, 0.9])


def servo(model, cfg=None, vlim=None):
    H = pack_servo(cfg or HoldConfig(), model.voltage_limit if vlim is None else vlim)
    state = np.zeros(SERVO_STATE_LEN)
    work = np.zeros(SERVO_WORK_LEN)
    u = np.zeros(4)

    def step(q, qd, q_ref, qd_ref, dt):
        flags = joint_servo_k(q, qd, q_ref, qd_ref, dt, model.P, H, state, work, u)
        return flags, u.copy()

    return step, state


def test_at_rest_on_target_the_servo_outputs_the_gravity_voltages(model):
    step, _ = servo(model)
    flags, u = step(Q0, np.zeros(4), Q0, np.zeros(4), 1e-3)
    # (15) at rest: A u = G  ->  u = A^-1 G
    expected = np.linalg.solve(model.input_matrix(Q0), model.bias_forces(Q0, np.zeros(4)))
    np.testing.assert_allclose(u, expected, rtol=1e-10)
    assert flags == 0


def test_exact_model_step_response_is_critically_damped(model):
    w = 12.0
    step, _ = servo(model, HoldConfig(natural_frequency=(w,) * 4, damping_ratio=1.0, integral_rate=0.0))
    plant = Plant(model.P)
    e0 = np.array([0.01, -0.008, 0.006, 0.01])
    q_ref = Q0.copy()
    q, qd = Q0 - e0, np.zeros(4)
    dt, sub = 1e-3, 10
    h = dt / sub
    t_check = 0.15
    for _k in range(int(round(t_check / dt))):
        # the law evaluated at every RK4 substep: continuous-time closed loop
        for _ in range(sub):
            def f(qs, vs):
                _, u = step(qs, vs, q_ref, np.zeros(4), 0.0)
                return vs, plant.accel(qs, vs, u)
            k1q, k1v = f(q, qd)
            k2q, k2v = f(q + 0.5 * h * k1q, qd + 0.5 * h * k1v)
            k3q, k3v = f(q + 0.5 * h * k2q, qd + 0.5 * h * k2v)
            k4q, k4v = f(q + h * k3q, qd + h * k3v)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    t = t_check
    expected = e0 * (1 + w * t) * math.exp(-w * t)  # e(t) for e(0) = e0, e'(0) = 0, z = 1
    np.testing.assert_allclose(q_ref - q, expected, atol=1e-7)


def test_the_output_saturates_and_the_integrator_does_not_wind_up(model):
    step, state = servo(model, HoldConfig(integral_rate=5.0, integral_limit=0.02), vlim=2.0)
    q_ref = Q0.copy()
    q = Q0 - np.array([0.0, 0.2, 0.0, 0.0])  # a large shoulder error: far beyond 2 V
    flags, u = step(q, np.zeros(4), q_ref, np.zeros(4), 1e-3)
    assert flags & SERVO_SATURATED
    assert np.max(np.abs(u)) == pytest.approx(2.0)
    for _ in range(100):
        step(q, np.zeros(4), q_ref, np.zeros(4), 1e-3)
    assert state[1] == 0.0  # clipped in the direction of the error: no integration
    assert state[0] == 0.0 and state[2] == 0.0
