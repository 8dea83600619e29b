"""The independent plant engine (pinocchio) against the native engine and against physics.

Agreement: with the actuator bodies massless the two engines model the same physics (rigid
chain, motors (13), friction, end stops) by different code, so their trajectories under the same
driven voltages must agree to rounding. With the actuator bodies the pinocchio tree also carries
their rotation and sliding relative to the parent link, which the native engine drops (its
docstring: about 0.2 % of M_jj); that difference must be present and that small. Energy: the
projected tree conserves energy with friction, damping and input off (a wrong loop closure or
gamma would not)."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from cpmctl.config.emulator import emulator_from_dict, load_emulator  # noqa: E402
from cpmctl.config.robot import ACTUATORS  # noqa: E402
from cpmctl.config.yamlio import read_yaml  # noqa: E402
from cpmctl.emulator.engine_pinocchio import PinocchioPlant  # noqa: E402
from cpmctl.emulator.plant import TruePlant, make_plant  # noqa: E402
from cpmctl.emulator.stability import check_scenario_physics  # noqa: E402
from cpmctl.errors import ConfigError  # noqa: E402


@pytest.fixture(scope="module")
def cfg(repo):
    return load_emulator(str(repo / "config" / "emulator.yaml"))


def pinocchio_of(cfg):
    return dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, engine="pinocchio"))


def massless_actuators(cfg):
    r = cfg.robot
    acts = {n: dataclasses.replace(getattr(r.actuators, n), housing_mass=0.0, rod_mass=0.0) for n in ACTUATORS}
    return dataclasses.replace(cfg, robot=dataclasses.replace(r, actuators=dataclasses.replace(r.actuators, **acts)))


def drive(plants, seconds=1.0):
    """Step every plant with the same multi-sine voltages [V] from the same state."""
    q0 = np.array([0.3, 0.6, -1.6, 1.0])
    qd0 = np.array([0.2, -0.3, 0.4, 0.5])
    for p in plants:
        p.reset(q0, qd0)
    freq = np.array([1.0, 0.7, 1.3, 0.9])
    travel = np.zeros(4)
    for k in range(int(round(seconds / 1e-3))):
        u = 6.0 * np.sin(2 * np.pi * freq * k * 1e-3 + np.arange(4))
        for p in plants:
            p.step(u)
        travel = np.maximum(travel, np.abs(plants[0].q - q0))
    return travel


def test_engines_agree_to_rounding_on_the_same_physics(cfg):
    c = massless_actuators(cfg)
    native, pin = TruePlant(c), PinocchioPlant(pinocchio_of(c))
    travel = drive([native, pin])
    assert travel.max() > 0.05  # a real motion, not a standstill [rad]
    diff = np.abs(native.x - pin.x[:8]).max()
    assert diff < 1e-9, diff
    np.testing.assert_allclose(pin.wrist_output(), native.wrist_output(), atol=1e-12)
    np.testing.assert_allclose(pin.encoder_view, native.encoder_view, atol=1e-12)


def test_reduced_terms_equal_the_native_ones_without_actuator_bodies(cfg):
    c = massless_actuators(cfg)
    native, pin = TruePlant(c), PinocchioPlant(pinocchio_of(c))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = np.array([rng.uniform(-1, 1), rng.uniform(0.2, 1.0), rng.uniform(-2.1, -1.1), rng.uniform(0.7, 1.7)])
        qd = rng.uniform(-1, 1, 4)
        M, bias, _ = native.terms(q, qd)
        Mp, bp = pin.reduced_terms(q, qd)
        np.testing.assert_allclose(Mp, M, rtol=0, atol=1e-12 * np.abs(M).max())
        np.testing.assert_allclose(bp, bias, rtol=0, atol=1e-12 * np.abs(bias).max())


def test_actuator_bodies_add_their_relative_motion_and_only_that(cfg):
    native, pin = TruePlant(cfg), PinocchioPlant(pinocchio_of(cfg))
    q = np.array([0.3, 0.6, -1.6, 1.0])
    M, _, _ = native.terms(q, np.zeros(4))
    Mp, _ = pin.reduced_terms(q, np.zeros(4))
    rel = np.abs(np.diag(Mp - M)) / np.diag(M)
    assert rel[0] < 1e-14  # the waist carries no actuator joint
    assert np.all(rel[1:] > 1e-5) and np.all(rel[1:] < 2e-3), rel  # present, and < 0.2 % of M_jj


def test_projected_tree_conserves_energy(cfg):
    plant = dataclasses.replace(cfg.plant, motor_B_scale=0.0, end_stop_damping=0.0, engine="pinocchio")
    fr = dataclasses.replace(cfg.friction, coulomb=(0.0,) * 4, static=(0.0,) * 4, viscous=(0.0,) * 4)
    lock = dataclasses.replace(cfg.self_locking, friction_angle=(0.0,) * 4)  # drive friction dissipates
    p = PinocchioPlant(dataclasses.replace(cfg, plant=plant, friction=fr, self_locking=lock))
    p.reset([0.3, 0.6, -1.6, 1.0], [0.5, -0.6, 0.8, 1.0])
    e0 = p.energy()
    ke = 0.5 * 1.0  # order of the kinetic energy [J], to scale the tolerance
    worst = 0.0
    for _ in range(300):
        p.step(np.zeros(4))
        worst = max(worst, abs(p.energy() - e0))
    assert abs(p.q - [0.3, 0.6, -1.6, 1.0]).max() > 0.05  # it moved
    assert worst < 1e-7 * max(ke, abs(e0)), (worst, e0)


def test_engine_choice_and_structure_rules(repo, monkeypatch):
    data = read_yaml(str(repo / "config" / "emulator.yaml"))
    src = str(repo / "config" / "x.yaml")
    data["structure"] = {"pwm_step": 0.02}
    with pytest.raises(ConfigError, match="structure.*plant.engine: pinocchio"):
        emulator_from_dict(data, src)
    data["plant"]["engine"] = "pinocchio"
    assert isinstance(make_plant(emulator_from_dict(data, src)), PinocchioPlant)
    data["structure"] = {"nut_play": [3e-5, 0, 0]}
    with pytest.raises(ConfigError, match=r"structure.nut_play\[0\].*screw_stiffness"):
        emulator_from_dict(data, src)
    data["structure"] = {"motor_resistance": [50.0, 2, 2, 2], "motor_inductance": [0.1, 0, 0, 0]}
    with pytest.raises(ConfigError, match=r"structure.motor_resistance\[0\].*back-EMF"):
        check_scenario_physics(emulator_from_dict(data, src))  # the engine's checks need its physics
    data["structure"] = {}
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # as if 'pin' were not installed
    with pytest.raises(ConfigError, match="plant.engine.*pip install 'cpmctl\\[pinocchio\\]'"):
        check_scenario_physics(emulator_from_dict(data, src))
