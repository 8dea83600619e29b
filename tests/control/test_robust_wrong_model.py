"""The robust term (27) under a deliberately wrong model: masses +30 %, motor constants K -20 %,
motor damping B +50 % and Coulomb friction (10 % of the gravity torque) that the model omits.
With the same K, the robust law's steady transversal error must be >= 5x smaller than plain
state feedback. Control is a zero-order hold at 1 kHz, as on the robot."""

from __future__ import annotations

import numpy as np
import pytest
from sim_nominal import Plant, perturbed, simulate

from cpmctl.control import layout as L
from cpmctl.control.runner import PathFollower
from cpmctl.model.kinematics import inverse_kinematics_k

DT = 1e-3
T_END = 8.0
T_SETTLED = 3.0


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def wrong_plant(control, q0):
    P = control.model.P
    gravity = control.model.bias_forces(q0, np.zeros(4))
    coulomb = 0.1 * np.abs(gravity) + np.array([0.05, 0.0, 0.0, 0.0])  # N m
    return Plant(perturbed(P, mass=1.3, motor_K=0.8, motor_B=1.5), coulomb=coulomb)


def steady_errors(control, path, mode, q0):
    ctl = PathFollower(control.model.P, path, control.tfl_gains(mode))
    run = simulate(wrong_plant(control, q0), ctl, q0, np.zeros(4), T_END, DT)
    s = run.t >= T_SETTLED
    d = run.diag[s, L.D_DISTANCE]
    assert not np.any(run.flags[s] & L.F_ZERO_OUTPUT)
    assert np.all(np.isfinite(run.u)) and np.abs(run.u).max() <= control.model.voltage_limit
    speed_err = run.diag[s, L.D_ETA + 1] - control.controllers.tangential.speed_ref
    return float(np.sqrt(np.mean(d**2))), float(d.max()), float(np.sqrt(np.mean(speed_err**2)))


@pytest.mark.parametrize("path_name", ["paper-fig3", "paper-fig4"])
def test_robust_law_beats_state_feedback_with_the_same_k(control, path_name):
    path = control.path(path_name)
    y = path.point(0.0)
    y[:3] += 0.01 * np.array(path.frame[0]) + 0.005 * np.array(path.frame[2])  # off the path
    q0 = np.zeros(4)
    assert inverse_kinematics_k(y, control.model.P, float(control.elbow_sign), q0) == 0
    sf_rms, sf_max, _ = steady_errors(control, path, "state_feedback", q0)
    rb_rms, rb_max, rb_speed = steady_errors(control, path, "robust", q0)
    print(f"\n{path_name}: steady transversal distance to the circle, wrong model "
          f"(masses +30%, K -20%, B +50%, Coulomb 10% of gravity):\n"
          f"  state feedback  rms {sf_rms * 1e3:.3f} mm  max {sf_max * 1e3:.3f} mm\n"
          f"  robust (27)     rms {rb_rms * 1e3:.3f} mm  max {rb_max * 1e3:.3f} mm  "
          f"(ratio rms {sf_rms / rb_rms:.1f}x, max {sf_max / rb_max:.1f}x); "
          f"robust speed error rms {rb_speed * 1e3:.3f} mm/s")
    assert sf_rms >= 5.0 * rb_rms
    assert sf_max >= 5.0 * rb_max
    assert rb_max < 2e-3
    assert rb_speed < 2e-3
