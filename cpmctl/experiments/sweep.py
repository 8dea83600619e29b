"""Robustness sweep (beyond the paper): random TRUE plants around the nominal model.

Every mass, centre of mass, inertia tensor, actuator mass and motor constant (J_m, B, K) is
scaled by its own factor drawn uniformly in [1 - 0.4, 1 + 0.4]; the scenario's friction by a
factor in [0.5, 2] per joint. The controller (and its model) stays the nominal one.

On a scenario with a ``structure:`` section (the pinocchio engine) the structural terms are drawn
too (:func:`random_structure`): backlash, nut play and the PWM dead band in [0, 2] x the
scenario's, transmission stiffness and damping x [0.5, 2], the armature lag L/R in [0.5, 2] ms
and the back-EMF share K^2 R / b of each motor's damping in [0.5, 1].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cpmctl.config.emulator import EmulatorConfig
from cpmctl.config.robot import ACTUATORS, JOINTS, LINKS, RobotParams
from cpmctl.experiments.scenarios import SWEEP_FRICTION, SWEEP_RANGE


def random_plant(base: EmulatorConfig, rng: np.random.Generator) -> tuple[EmulatorConfig, dict]:
    """A scenario whose plant parameters are drawn around the nominal ones; returns (cfg, draws)."""
    nominal: RobotParams = base.robot  # type: ignore[assignment]
    lo, hi = 1.0 - SWEEP_RANGE, 1.0 + SWEEP_RANGE
    draw = lambda: float(rng.uniform(lo, hi))
    draws: dict[str, float] = {}
    links = {}
    for name in LINKS:
        link = getattr(nominal.links, name)
        sm, sc, si = draw(), draw(), draw()
        draws.update({f"{name}.mass": sm, f"{name}.com": sc, f"{name}.inertia": si})
        links[name] = dataclasses.replace(
            link,
            mass=link.mass * sm,
            com=tuple(sc * c for c in link.com),
            inertia=tuple(tuple(si * x for x in row) for row in link.inertia),
        )
    acts = {}
    for name in ACTUATORS:
        act = getattr(nominal.actuators, name)
        s = draw()
        draws[f"{name}_actuator.mass"] = s
        acts[name] = dataclasses.replace(act, housing_mass=act.housing_mass * s, rod_mass=act.rod_mass * s)
    motors = {}
    for name in JOINTS:
        mot = getattr(nominal.motors, name)
        sj, sb, sk = draw(), draw(), draw()
        draws.update({f"{name}_motor.J_m": sj, f"{name}_motor.B": sb, f"{name}_motor.K": sk})
        motors[name] = dataclasses.replace(mot, J_m=mot.J_m * sj, B=mot.B * sb, K=mot.K * sk)
    robot = dataclasses.replace(
        nominal,
        links=dataclasses.replace(nominal.links, **links),
        actuators=dataclasses.replace(nominal.actuators, **acts),
        motors=dataclasses.replace(nominal.motors, **motors),
    )
    fs = rng.uniform(*SWEEP_FRICTION, size=4)
    draws.update({f"friction[{j}]": float(fs[j]) for j in range(4)})
    f = base.friction
    scale = lambda v: tuple(float(x) * float(s) for x, s in zip(v, fs, strict=True))
    friction = dataclasses.replace(f, coulomb=scale(f.coulomb), static=scale(f.static), viscous=scale(f.viscous))
    # The sampled parameters ARE the true plant: no further scenario scaling on top of them.
    plant = dataclasses.replace(
        base.plant,
        link_mass_scale=1.0,
        link_inertia_scale=1.0,
        com_shift_fraction=0.0,
        actuator_mass_scale=1.0,
        motor_K_scale=1.0,
        motor_B_scale=1.0,
        motor_J_scale=1.0,
    )
    cfg = dataclasses.replace(base, robot=robot, plant=plant, friction=friction)
    if base.structure.present:
        cfg = random_structure(cfg, rng, draws)
    return cfg, draws


STRUCTURE_PLAY = (0.0, 2.0)  # backlash, nut play, dead band: x the scenario's
STRUCTURE_STIFFNESS = (0.5, 2.0)  # transmission stiffness and damping: x the scenario's
ARMATURE_LAG_S = (0.5e-3, 2.0e-3)  # L/R [s]
BACK_EMF_SHARE = (0.5, 1.0)  # K^2 R / b: the part of the motor's damping that is back-EMF


def random_structure(cfg: EmulatorConfig, rng: np.random.Generator, draws: dict) -> EmulatorConfig:
    """The scenario's structural terms drawn within their ranges (module docstring); R and L follow
    from the drawn motor (K, b) so that the bearing drag b - K^2 R stays >= 0."""
    st = cfg.structure
    u = lambda lo_hi: float(rng.uniform(*lo_hi))
    robot: RobotParams = cfg.robot  # type: ignore[assignment]
    R, L = [], []
    for i, name in enumerate(JOINTS):
        mot = getattr(robot.motors, name)
        b_rotor = mot.B if i == 0 else mot.B / (mot.gear_ratio * mot.lead_rho)
        share, lag = u(BACK_EMF_SHARE), u(ARMATURE_LAG_S)
        R.append(share * b_rotor / mot.K**2)
        L.append(lag * R[-1])
        draws.update({f"{name}_motor.back_emf_share": share, f"{name}_motor.L_over_R_s": lag})
    play = [u(STRUCTURE_PLAY) for _ in range(5)]
    stiff = [u(STRUCTURE_STIFFNESS) for _ in range(8)]
    draws.update({"structure.play": play, "structure.stiffness_damping": stiff})
    new = dataclasses.replace(
        st,
        motor_resistance=tuple(R),
        motor_inductance=tuple(L),
        waist_backlash=st.waist_backlash * play[0],
        nut_play=tuple(x * s for x, s in zip(st.nut_play, play[1:4], strict=True)),
        pwm_dead_band=st.pwm_dead_band * play[4],
        worm_stiffness=st.worm_stiffness * stiff[0],
        worm_damping=st.worm_damping * stiff[1],
        screw_stiffness=tuple(x * s for x, s in zip(st.screw_stiffness, stiff[2:5], strict=True)),
        screw_damping=tuple(x * s for x, s in zip(st.screw_damping, stiff[5:8], strict=True)),
    )
    return dataclasses.replace(cfg, structure=new)


def summarise(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {
        "p50": float(np.percentile(a, 50)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }
