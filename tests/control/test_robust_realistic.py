"""The default uncertain plant of the later experiments, with what the robot measures:
masses +25 %, inertias +30 %, COMs shifted 10 % of the link length, motor K -15 %, B +50 %,
Coulomb friction 10 % of the gravity torque, 2 um encoder quantisation, velocities by filtered
finite differences (50 Hz) and one period of latency. Metrics are taken on the TRUE state."""

from __future__ import annotations

import numpy as np
import pytest
from sim_nominal import Plant, perturbed, simulate_measured

from cpmctl.control import layout as L
from cpmctl.control.runner import PathFollower
from cpmctl.model.kinematics import inverse_kinematics_k

T_END, T_SETTLED = 8.0, 3.0


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def metrics(control, path, mode, q0):
    P = control.model.P
    gravity = control.model.bias_forces(q0, np.zeros(4))
    plant = Plant(perturbed(P, mass=1.25, inertia=1.3, com_shift=0.1, motor_K=0.85, motor_B=1.5),
                  coulomb=0.1 * np.abs(gravity) + np.array([0.05, 0.0, 0.0, 0.0]))
    gains = control.tfl_gains(mode)
    run = simulate_measured(plant, PathFollower(P, path, gains), q0, np.zeros(4), T_END, P,
                            extension_resolution=control.model.params.encoders.extension_resolution,
                            observer=PathFollower(P, path, gains))
    s = run.t >= T_SETTLED
    d = run.diag[s, L.D_DISTANCE]
    speed = run.diag[s, L.D_ETA + 1] - control.controllers.tangential.speed_ref
    assert np.all(np.isfinite(run.u)) and np.abs(run.u).max() <= control.model.voltage_limit
    return dict(max=d.max(), rms=np.sqrt(np.mean(d**2)), psi_deg=np.degrees(np.abs(run.diag[s, L.D_XI + 4]).max()),
                speed_rms=np.sqrt(np.mean(speed**2)), dv=np.abs(np.diff(run.u[s], axis=0)).mean())


@pytest.mark.slow
@pytest.mark.parametrize("path_name", ["paper-fig3", "paper-fig4"])
def test_robust_law_meets_the_experiment_targets_under_the_default_uncertain_plant(control, path_name):
    path = control.path(path_name)
    y = path.point(0.0)
    y[:3] += 0.01 * np.array(path.frame[0]) + 0.005 * np.array(path.frame[2])
    q0 = np.zeros(4)
    assert inverse_kinematics_k(y, control.model.P, float(control.elbow_sign), q0) == 0
    sf = metrics(control, path, "state_feedback", q0)
    rb = metrics(control, path, "robust", q0)
    for name, m in (("state feedback", sf), ("robust (27)", rb)):
        print(f"\n{path_name} {name:15s}: transversal max {m['max'] * 1e3:.3f} mm, rms {m['rms'] * 1e3:.3f} mm, "
              f"psi max {m['psi_deg']:.3f} deg, speed rms error {m['speed_rms'] * 1e3:.3f} mm/s, "
              f"mean |du| per cycle {m['dv']:.3f} V", end="")
    assert rb["max"] <= 2e-3 and rb["rms"] <= 0.5e-3
    assert rb["psi_deg"] <= 0.5 and rb["speed_rms"] <= 2e-3
    assert sf["rms"] >= 5 * rb["rms"]
