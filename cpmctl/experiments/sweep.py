"""Robustness sweep (beyond the paper): random TRUE plants around the nominal model.

Every mass, centre of mass, inertia tensor, actuator mass and motor constant (J_m, B, K) is
scaled by its own factor drawn uniformly in [1 - 0.4, 1 + 0.4]; the scenario's friction by a
factor in [0.5, 2] per joint. The controller (and its model) stays the nominal one.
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
    return dataclasses.replace(base, robot=robot, plant=plant, friction=friction), draws


def summarise(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {
        "p50": float(np.percentile(a, 50)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }
