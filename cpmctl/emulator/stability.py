"""Load-time check that the plant's stiff force laws are stable at the integrator step.

An explicit RK4 step h is stable for a linear mode with real eigenvalue -lambda while
h lambda < 2.78, and for an oscillation of frequency omega while h omega < 2.83. The stiffest
parts of the true plant are the friction regularisation (slope F_s / v_stick) and the stroke end
stops (spring k l'^2, damper c l'^2 in joint space). Each acts through the joint's effective
inverse inertia [M^-1]_ii, whose largest value over the workspace is sampled here. The check
keeps a margin (h lambda <= 1, h omega <= 1) so stick-slip and end-stop contact never excite
the integrator.
"""

from __future__ import annotations

import itertools

import numpy as np

from cpmctl.config.emulator import EmulatorConfig
from cpmctl.config.robot import JOINTS
from cpmctl.errors import ConfigError

STABILITY_MARGIN = 1.0  # allowed h * lambda and h * omega (RK4 limits: 2.78 and 2.83)
_GRID = 6  # samples per pitch joint over its range


def max_inverse_inertia(plant) -> tuple[np.ndarray, np.ndarray]:
    """(max_q [M^-1]_ii (4,), max_q l'_i^2 [M^-1]_(i+1,i+1) (3,)) over the joint-limit box."""
    lim = np.array([getattr(plant.params.joint_limits, n) for n in JOINTS])
    axes = [np.linspace(lo, hi, _GRID) for lo, hi in lim[1:]]
    inv_best = np.zeros(4)
    stop_best = np.zeros(3)
    for q234 in itertools.product(*axes):
        q = np.array([0.0, *q234])  # M does not depend on the waist angle
        M, _, _ = plant.terms(q, np.zeros(4))
        minv = np.diag(np.linalg.inv(M))
        inv_best = np.maximum(inv_best, minv)
        dl = plant.actuator_slopes(q)
        stop_best = np.maximum(stop_best, dl**2 * minv[1:])
    return inv_best, stop_best


def check_friction_stability(cfg: EmulatorConfig) -> None:
    """Raise ConfigError naming the key when a force law is too stiff for the step h."""
    from cpmctl.emulator.plant import TruePlant

    plant = TruePlant(cfg)
    h = cfg.substep
    inv, stop = max_inverse_inertia(plant)
    f = cfg.friction
    for i, name in enumerate(JOINTS):
        lam = (f.static[i] / f.stick_velocity[i] + f.viscous[i]) * inv[i]
        if h * lam > STABILITY_MARGIN:
            need = f.static[i] * inv[i] / (STABILITY_MARGIN / h - f.viscous[i] * inv[i])
            raise ConfigError(
                cfg.source,
                f"friction.stick_velocity[{i}]",
                f"{name}: the friction slope F_s/v_stick = {f.static[i] / f.stick_velocity[i]:g} N m s/rad "
                f"is too stiff for the integrator step {h:g} s (h lambda = {h * lam:.3g} > {STABILITY_MARGIN:g});"
                f" use stick_velocity >= {need:.3g} rad/s or more plant.substeps",
            )
    k, c = cfg.plant.end_stop_stiffness, cfg.plant.end_stop_damping
    for i in range(3):
        omega = float(np.sqrt(k * stop[i]))
        lam = c * stop[i]
        if h * omega > STABILITY_MARGIN:
            raise ConfigError(
                cfg.source,
                "plant.end_stop_stiffness",
                f"{JOINTS[i + 1]} end stop: {k:g} N/m rings at {omega:.4g} rad/s in joint space, too stiff "
                f"for the step {h:g} s (h omega = {h * omega:.3g} > {STABILITY_MARGIN:g})",
            )
        if h * lam > STABILITY_MARGIN:
            raise ConfigError(
                cfg.source,
                "plant.end_stop_damping",
                f"{JOINTS[i + 1]} end stop: damping {c:g} N s/m is too stiff for the step {h:g} s "
                f"(h lambda = {h * lam:.3g} > {STABILITY_MARGIN:g})",
            )
