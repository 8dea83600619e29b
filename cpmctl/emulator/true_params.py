"""The TRUE robot parameters of a scenario: the nominal cpm.yaml with the scenario's errors applied.

Everything here is plain start-up NumPy/dataclass work; the kernels read the packed results.
The true parameters are a :class:`~cpmctl.config.robot.RobotParams` made with
``dataclasses.replace`` on the nominal one, so every model kernel can evaluate them unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cpmctl.config.emulator import EmulatorConfig, screw_lead_angles
from cpmctl.config.robot import ACTUATORS, JOINTS, LINKS, RobotParams
from cpmctl.emulator import plant_layout as X
from cpmctl.emulator.self_lock import capacity_factors
from cpmctl.model.robot_model import actuator_mass_data, pack


def link_lengths(params: RobotParams) -> tuple[float, float, float, float]:
    """The length each link's COM shift is a fraction of: turret d1, then a2, a3, a4 [m]."""
    g = params.geometry
    return (g.d1, g.a2, g.a3, g.a4)


def true_params(cfg: EmulatorConfig) -> RobotParams:
    """The nominal model with the scenario's mass, inertia, COM and motor errors applied.

    COM shift: along the link's DH x axis by ``com_shift_fraction`` x link length (for links 2-4
    x points from the proximal to the distal joint, so a positive shift moves the COM outward).
    Inertias are scaled about the (shifted) COM; the parallel-axis terms follow from the new mass
    and COM when the parameters are packed.
    """
    nominal = cfg.robot
    if nominal is None:
        raise ValueError("EmulatorConfig has no robot: load it with load_emulator()")
    pl = cfg.plant
    links = {}
    for name, length in zip(LINKS, link_lengths(nominal), strict=True):
        link = getattr(nominal.links, name)
        com = list(link.com)
        com[0] += pl.com_shift_fraction * length
        inertia = tuple(tuple(pl.link_inertia_scale * x for x in row) for row in link.inertia)
        links[name] = dataclasses.replace(
            link, mass=pl.link_mass_scale * link.mass, com=tuple(com), inertia=inertia
        )
    actuators = {
        name: dataclasses.replace(
            getattr(nominal.actuators, name),
            housing_mass=pl.actuator_mass_scale * getattr(nominal.actuators, name).housing_mass,
            rod_mass=pl.actuator_mass_scale * getattr(nominal.actuators, name).rod_mass,
        )
        for name in ACTUATORS
    }
    motors = {
        name: dataclasses.replace(
            getattr(nominal.motors, name),
            K=pl.motor_K_scale * getattr(nominal.motors, name).K,
            B=pl.motor_B_scale * getattr(nominal.motors, name).B,
            J_m=pl.motor_J_scale * getattr(nominal.motors, name).J_m,
        )
        for name in JOINTS
    }
    return dataclasses.replace(
        nominal,
        links=dataclasses.replace(nominal.links, **links),
        actuators=dataclasses.replace(nominal.actuators, **actuators),
        motors=dataclasses.replace(nominal.motors, **motors),
        description=f"true plant of {cfg.source}",
    )


def pack_true_plant(cfg: EmulatorConfig) -> tuple[np.ndarray, np.ndarray, RobotParams]:
    """(P, X, params): the packed true model P (:mod:`cpmctl.model.layout`), the plant extras X
    (:mod:`cpmctl.emulator.plant_layout`) and the true parameters.

    ``actuator_inertia: varying`` packs the links without their actuators (the kernel adds them
    at the current extension); ``averaged`` books the stroke average into the links, as the
    nominal model does, and leaves the actuator masses in X at zero.
    """
    params = true_params(cfg)
    varying = cfg.plant.actuator_inertia == "varying"
    P = pack(params, actuators_in_links=not varying)
    x = np.zeros(X.X_LEN)
    if varying:
        angle, m_housing, m_rod = actuator_mass_data(params)
        x[X.HOUSING_ANGLE : X.HOUSING_ANGLE + 3] = angle
        h = np.array([getattr(params.actuators, n).h for n in ACTUATORS])
        x[X.HOUSING_X : X.HOUSING_X + 3] = h * np.cos(angle)
        x[X.HOUSING_Y : X.HOUSING_Y + 3] = h * np.sin(angle)
        x[X.M_HOUSING : X.M_HOUSING + 3] = m_housing
        x[X.M_ROD : X.M_ROD + 3] = m_rod
        x[X.VARYING] = 1.0
    pack_friction(cfg, x)
    x[X.STOP_K] = cfg.plant.end_stop_stiffness
    x[X.STOP_C] = cfg.plant.end_stop_damping
    x[X.VOLTAGE_LIMIT] = params.voltage_limit
    pack_self_locking(cfg, x)
    return P, x, params


def pack_friction(cfg: EmulatorConfig, x: np.ndarray) -> None:
    """The joint-friction block of X from the scenario's ``friction`` section (both engines)."""
    f = cfg.friction
    x[X.F_COULOMB : X.F_COULOMB + 4] = f.coulomb
    x[X.F_STATIC : X.F_STATIC + 4] = f.static
    x[X.V_STRIBECK : X.V_STRIBECK + 4] = f.stribeck_velocity
    x[X.B_VISCOUS : X.B_VISCOUS + 4] = f.viscous
    x[X.V_STICK : X.V_STICK + 4] = f.stick_velocity


def pack_self_locking(cfg: EmulatorConfig, x: np.ndarray) -> None:
    """The self-locking block of X from the scenario's ``self_locking`` section (both engines)."""
    sl = cfg.self_locking
    for i, (lam, phi) in enumerate(zip(screw_lead_angles(cfg), sl.friction_angle, strict=True)):
        x[X.LOCK_RAISE + i], x[X.LOCK_LOWER + i] = capacity_factors(lam, phi) if phi > 0.0 else (0.0, 0.0)
    x[X.LOCK_K] = sl.worm_stiffness
    x[X.LOCK_C] = sl.worm_damping
    x[X.LOCK_K + 1 : X.LOCK_K + 4] = sl.screw_stiffness
    x[X.LOCK_C + 1 : X.LOCK_C + 4] = sl.screw_damping
    x[X.LOCK_ON] = 1.0 if sl.enabled else 0.0
