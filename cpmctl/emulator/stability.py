"""Load-time check that the plant's stiff force laws are stable at the integrator step.

An explicit RK4 step h is stable for a linear mode with real eigenvalue -lambda while
h lambda < 2.78, and for an oscillation of frequency omega while h omega < 2.83. The stiffest
parts of the true plant are the friction regularisation (slope F_s / v_stick), the stroke end
stops (spring k l'^2, damper c l'^2 in joint space) and the self-locking drives' stick spring and
damper (:mod:`cpmctl.emulator.self_lock`: the same form, k_ax l'^2 and c_ax l'^2, and the worm's
torsional k, c at the waist). Each acts through the joint's effective
inverse inertia [M^-1]_ii, whose largest value over the workspace is sampled here. The check
keeps a margin (h lambda <= 1, h omega <= 1) so stick-slip and end-stop contact never excite
the integrator.

:func:`check_scenario_physics` is every check of a loaded scenario that needs the plant's
physics (the schema module, :mod:`cpmctl.config.emulator`, runs none): every
:class:`~cpmctl.emulator.device.EmulatedDevice` runs it before it builds its plant, and
``cpmctl config check`` through :func:`load_checked`.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from cpmctl.config.emulator import EmulatorConfig, load_emulator
from cpmctl.config.robot import JOINTS
from cpmctl.emulator.structural import C_TR, ELASTIC, K_TR, M_ROT, NS, RES
from cpmctl.errors import ConfigError

STABILITY_MARGIN = 1.0  # allowed h * lambda and h * omega (RK4 limits: 2.78 and 2.83)
_GRID = 6  # samples per pitch joint over its range


def check_scenario_physics(cfg: EmulatorConfig) -> None:
    """ConfigError naming the key unless the plant can be integrated at its step (and, for the
    pinocchio engine, the library is there and the structure is physical)."""
    check_friction_stability(cfg)
    if cfg.plant.engine == "pinocchio":
        check_engine(cfg)


def load_checked(path: str) -> EmulatorConfig:
    """A scenario file loaded and checked completely (``cpmctl config check``)."""
    cfg = load_emulator(path)
    check_scenario_physics(cfg)
    return cfg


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
    check_lock_stability(cfg, h, inv, stop)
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


def check_lock_stability(cfg: EmulatorConfig, h: float, inv: np.ndarray, stop: np.ndarray) -> None:
    """The self-locking drives' contact spring and damper against the step h (only when enabled)."""
    sl = cfg.self_locking
    if not sl.enabled:
        return
    springs = [("self_locking.worm_stiffness", "self_locking.worm_damping", sl.worm_stiffness, sl.worm_damping,
                inv[0], JOINTS[0])]
    for i in range(3):
        springs.append(("self_locking.screw_stiffness", "self_locking.screw_damping", sl.screw_stiffness,
                        sl.screw_damping, stop[i], JOINTS[i + 1]))
    for key_k, key_c, k, c, gain, name in springs:
        omega = float(np.sqrt(k * gain))
        if h * omega > STABILITY_MARGIN:
            raise ConfigError(cfg.source, key_k, f"{name} drive: contact stiffness {k:g} rings at {omega:.4g} rad/s "
                              f"in joint space, too stiff for the step {h:g} s (h omega = {h * omega:.3g} > "
                              f"{STABILITY_MARGIN:g})")
        if h * c * gain > STABILITY_MARGIN:
            raise ConfigError(cfg.source, key_c, f"{name} drive: contact damping {c:g} is too stiff for the "
                              f"step {h:g} s (h lambda = {h * c * gain:.3g} > {STABILITY_MARGIN:g})")


def check_engine(cfg: EmulatorConfig) -> None:
    """The checks of a pinocchio scenario: the library is there, the motor split is physical,
    the elastic transmissions are stable at the integrator step."""
    from cpmctl.emulator.pin_chain import import_pinocchio

    import_pinocchio(cfg.source)
    if any(cfg.structure.screw_stiffness) or cfg.structure.worm_stiffness or any(cfg.structure.motor_inductance):
        check_transmission_stability(cfg)


def check_transmission_stability(cfg: EmulatorConfig) -> None:
    """ConfigError naming the key when a transmission spring (h omega) or damper (h lambda) or an
    armature (h R / L) is too stiff for the RK4 step h. Each elastic axis is two masses on a spring:
    omega^2 = k (1/m_rot + 1/m_load), lambda = c (1/m_rot + 1/m_load), with 1/m_load the largest
    arm-side inverse inertia on the load coordinate over the joint-limit box (its rotor removed)."""
    from cpmctl.emulator.engine_pinocchio import PinocchioPlant  # needs pinocchio: only for that engine

    plant = PinocchioPlant(cfg)
    S, h = plant.S, cfg.substep
    lim = [getattr(plant.params.joint_limits, n) for n in JOINTS]
    inv_load = np.zeros(4)
    for q234 in itertools.product(*[np.linspace(lo, hi, _GRID) for lo, hi in lim[1:]]):
        q = np.array([0.0, *q234])
        M, _ = plant.reduced_terms(q, np.zeros(4))
        slope = np.r_[1.0, plant._gs]  # d(load coordinate)/dq
        for i in range(4):
            M[i, i] -= S[NS * i + M_ROT] * slope[i] ** 2
        inv_load = np.maximum(inv_load, np.diag(np.linalg.inv(M)) * slope**2)
    st = cfg.structure
    for i in range(4):
        base = NS * i
        if st.motor_inductance[i] > 0 and h * S[base + RES] / st.motor_inductance[i] > STABILITY_MARGIN:
            raise ConfigError(cfg.source, f"structure.motor_inductance[{i}]",
                              f"L/R = {st.motor_inductance[i] / S[base + RES]:.3g} s is too short for the integrator "
                              f"step {h:.3g} s (h R/L must be <= {STABILITY_MARGIN:g}); raise plant.substeps")
        if S[base + ELASTIC] == 0.0:
            continue
        inv = inv_load[i] + 1.0 / S[base + M_ROT]
        key = "worm" if i == 0 else "screw"
        idx = "" if i == 0 else f"[{i - 1}]"
        # the self-locking contact sits on the motor side (engine_pinocchio.lock_coordinates_k), in
        # parallel to ground: by Weyl's inequality omega^2 <= k_tr (1/m_rot + 1/m_load) + k_lock / m_rot
        k_lock, c_lock = _lock_contact(cfg, i)
        for section, what, value in (
            ("structure", f"{key}_stiffness{idx}", h * math.sqrt(S[base + K_TR] * inv)),
            ("structure", f"{key}_damping{idx}", h * S[base + C_TR] * inv),
            ("self_locking", f"{key}_stiffness", h * math.sqrt(k_lock / S[base + M_ROT])),
            ("self_locking", f"{key}_damping", h * c_lock / S[base + M_ROT]),
            ("structure", f"{key}_stiffness{idx}", h * math.sqrt(S[base + K_TR] * inv + k_lock / S[base + M_ROT])),
            ("structure", f"{key}_damping{idx}", h * (S[base + C_TR] * inv + c_lock / S[base + M_ROT])),
        ):
            if value > STABILITY_MARGIN:
                raise ConfigError(cfg.source, f"{section}.{what}",
                                  f"{JOINTS[i]}: h x rate = {value:.3g} at the integrator step {h:.3g} s (arm-side "
                                  f"inverse inertia up to {inv_load[i]:.3g}, with the self-locking contact on the "
                                  f"motor side); must be <= {STABILITY_MARGIN:g}: "
                                  f"soften it or raise plant.substeps")


def _lock_contact(cfg: EmulatorConfig, i: int) -> tuple[float, float]:
    """(k, c) of axis i's self-locking contact on its motor side, load units; (0, 0) when off."""
    sl = cfg.self_locking
    if not sl.enabled:
        return 0.0, 0.0
    return (sl.worm_stiffness, sl.worm_damping) if i == 0 else (sl.screw_stiffness, sl.screw_damping)
