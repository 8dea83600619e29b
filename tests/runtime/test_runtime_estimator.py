"""Estimator: l^-1 of (14) against the closed form, the worm ratio, plausibility checks, and the
first-order low-pass velocity filter against its continuous-time step and frequency response."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.config.runtime import EstimatorConfig
from cpmctl.runtime.estimator import EST_NONFINITE, EST_NOT_NEWER, EST_OK, EST_RATE, EST_STROKE, Estimator

PERIOD = 1e-3


def extension(act, q):
    """(14) written out from the config values: d = sqrt(a^2 + h^2 - 2 a h cos(q + beta)) - L."""
    return math.sqrt(act.a**2 + act.h**2 - 2 * act.a * act.h * math.cos(q + act.beta)) - act.L


def reading(params, q):
    """What the firmware sends for joint angles q: waist motor-shaft angle, d2, d3, d4."""
    acts = (params.actuators.shoulder, params.actuators.elbow, params.actuators.wrist)
    return (q[0] * params.motors.waist.gear_ratio, *(extension(a, q[i + 1]) for i, a in enumerate(acts)))


@pytest.fixture()
def est(model):
    return Estimator(model.P, EstimatorConfig(), PERIOD)


Q0 = np.array([0.3, 0.5, -1.3, 0.9])


def test_joint_angles_invert_the_actuator_map_and_the_worm_gear(est, model):
    assert est.update(7, reading(model.params, Q0)) == EST_OK
    np.testing.assert_allclose(est.q, Q0, atol=1e-12)
    np.testing.assert_array_equal(est.qd, 0.0)  # one sample: no velocity yet


def test_velocity_of_a_ramp_follows_the_continuous_first_order_step_response(model):
    fc = 20.0
    est = Estimator(model.P, EstimatorConfig(velocity_cutoff_hz=fc), PERIOD)
    v = np.array([0.05, 0.1, -0.08, 0.2])  # rad/s
    tau = 1.0 / (2 * math.pi * fc)
    n_tau = int(round(tau / PERIOD))
    for k in range(200):
        assert est.update(k % 256, reading(model.params, Q0 + v * k * PERIOD)) == EST_OK
        if k == n_tau:  # the input steps to v at k = 0+ (state 0): about one time constant later
            expected = v * (1.0 - math.exp(-k * PERIOD / tau))
            np.testing.assert_allclose(est.qd, expected, rtol=1e-6)
    np.testing.assert_allclose(est.qd, v, rtol=1e-4)  # settled on the true rate


def test_velocity_gain_at_the_cutoff_is_about_one_over_root_two(model):
    fc = 10.0
    est = Estimator(model.P, EstimatorConfig(velocity_cutoff_hz=fc), PERIOD)
    amp = 0.01  # rad (0.6 rad/s peak: inside the rate bound)
    w = 2 * math.pi * fc
    peak = 0.0
    for k in range(1500):
        t = k * PERIOD
        q = Q0.copy()
        q[1] += amp * math.sin(w * t)
        assert est.update(k % 256, reading(model.params, q)) == EST_OK
        if t > 0.5:
            peak = max(peak, abs(est.qd[1]))
    gain = peak / (amp * w)
    assert abs(gain - 1 / math.sqrt(2)) < 0.03, gain


def test_a_sequence_gap_is_a_longer_sample_interval(est, model):
    v = 0.1
    est.update(250, reading(model.params, Q0))
    q = Q0.copy()
    q[2] += v * 3 * PERIOD
    assert est.update(253, reading(model.params, q)) == EST_OK  # 3 periods later
    fd = v  # the finite difference over the true interval is exact for a ramp
    a = 1 - math.exp(-3 * PERIOD * 2 * math.pi * 50.0)
    assert est.qd[2] == pytest.approx(a * fd, rel=1e-6)


def test_sequence_must_advance_including_across_the_wrap(est, model):
    assert est.update(255, reading(model.params, Q0)) == EST_OK
    assert est.update(255, reading(model.params, Q0)) == EST_NOT_NEWER  # duplicate
    assert est.update(200, reading(model.params, Q0)) == EST_NOT_NEWER  # older
    assert est.update(0, reading(model.params, Q0)) == EST_OK  # 255 -> 0 is one step
    assert est.update(0, reading(model.params, Q0)) == EST_NOT_NEWER
    assert "did not advance" in est.describe_rejection()


def test_extension_outside_the_stroke_is_rejected_before_conversion(est, model):
    est.update(1, reading(model.params, Q0))
    raw = list(reading(model.params, Q0))
    lo, hi = model.params.actuators.elbow.stroke
    raw[2] = hi + 0.0011  # 1.1 mm beyond the end, tolerance 1 mm
    assert est.update(2, tuple(raw)) == EST_STROKE
    text = est.describe_rejection()
    assert "elbow" in text and f"{(hi + 0.0011) * 1e3:.3f} mm" in text
    np.testing.assert_allclose(est.q, Q0, atol=1e-12)  # unchanged
    for inside in (hi + 0.0009, lo - 0.0009):  # within the tolerance: a real reading at an end stop
        raw[2] = inside
        assert Estimator(model.P, EstimatorConfig(), PERIOD).update(1, tuple(raw)) == EST_OK


def test_rate_bounds_reject_jumps(est, model):
    est.update(1, reading(model.params, Q0))
    raw = list(reading(model.params, Q0))
    raw[1] += 0.26e-3  # 0.26 mm in one period = 0.26 m/s > 0.25 m/s
    assert est.update(2, tuple(raw)) == EST_RATE
    assert "shoulder extension rate 0.26 m/s exceeds 0.25 m/s" in est.describe_rejection()
    raw = list(reading(model.params, Q0))
    raw[0] += 100.0 * 12.4 * PERIOD  # waist 12.4 rad/s at the joint, bound 12 rad/s
    assert est.update(2, tuple(raw)) == EST_RATE  # seq 2 again: the rejected sample was not taken
    assert "waist rate" in est.describe_rejection()
    assert est.update(3, tuple(raw)) == EST_OK  # the same 12.4e-3 rad over two periods: 6.2 rad/s


def test_non_finite_reading(est, model):
    raw = list(reading(model.params, Q0))
    raw[3] = float("nan")
    assert est.update(1, tuple(raw)) == EST_NONFINITE
    assert "wrist reading is not a finite number" in est.describe_rejection()
    assert not est.started


def test_reset_takes_the_next_sample_as_is(est, model):
    est.update(10, reading(model.params, Q0))
    est.reset()
    q = Q0 + 0.2  # a jump that the rate check would refuse
    assert est.update(3, reading(model.params, q)) == EST_OK
    np.testing.assert_allclose(est.q, q, atol=1e-12)
