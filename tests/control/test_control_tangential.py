"""Tangential PI (24) on eta_2^2 with its anti-windup: the integrator clamp, and conditional
integration that stops when the voltage saturates in the direction more integration would push."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.control import layout as L
from cpmctl.control.runner import PathFollower
from cpmctl.model.kinematics import inverse_kinematics_k

DT = 1e-3


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def on_path(control, path):
    q = np.zeros(4)
    assert inverse_kinematics_k(path.point(0.02), control.model.P, float(control.elbow_sign), q) == 0
    return q


def test_pi_integrates_the_speed_error_when_not_saturated(control):
    path = control.path("paper-fig3")
    ctl = PathFollower(control.model.P, path, control.tfl_gains("robust", speed_ref=0.01))
    q = on_path(control, path)
    flags = ctl.step(q, np.zeros(4), DT)
    assert not flags
    assert ctl.state[L.S_INTEGRAL] == pytest.approx(0.01 * DT)  # (eta_ref - 0) dt
    t = control.controllers.tangential
    assert ctl.diag[L.D_V] == pytest.approx(t.Kp * 0.01)  # the integral enters from the next cycle
    ctl.step(q, np.zeros(4), DT)
    assert ctl.diag[L.D_V] == pytest.approx(t.Kp * 0.01 + t.Ki * 0.01 * DT)


@pytest.mark.parametrize("speed_ref", [2.0, -2.0])
def test_pi_does_not_wind_up_while_saturated(control, speed_ref):
    path = control.path("paper-fig3")
    ctl = PathFollower(control.model.P, path, control.tfl_gains("robust", speed_ref=speed_ref))
    q = on_path(control, path)
    for _ in range(50):
        flags = ctl.step(q, np.zeros(4), DT)
        assert flags & L.F_SATURATED
    assert ctl.state[L.S_INTEGRAL] == 0.0
    assert np.abs(ctl.u).max() == control.model.voltage_limit


def test_integral_is_clamped_to_the_limit(control):
    path = control.path("paper-fig3")
    t = control.controllers.tangential
    ctl = PathFollower(control.model.P, path, control.tfl_gains("robust", speed_ref=0.01))
    q = on_path(control, path)
    for _ in range(5):
        ctl.step(q, np.zeros(4), 10.0)  # huge dt: one step would exceed the clamp
    assert t.Ki * ctl.state[L.S_INTEGRAL] == pytest.approx(t.integral_limit)
