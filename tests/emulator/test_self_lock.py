"""The self-locking drives of the true plant (cpmctl/emulator/self_lock.py), lock-step on TruePlant.

Facts checked against the power-screw law (Shigley, ch. 8), computed here from the angles alone:
eta_fwd = tan(lambda)/tan(lambda + phi), eta_back = tan(lambda - phi)/tan(lambda). A screw with
eta_back < 0 holds any load unpowered; the least motor torque that raises a load L is L/eta_fwd
and the least that lowers it is -eta_back L (a push downward).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cpmctl.config.emulator import emulator_from_dict, load_emulator
from cpmctl.emulator.plant import TruePlant
from cpmctl.emulator.stability import check_scenario_physics
from cpmctl.errors import ConfigError


@pytest.fixture(scope="module")
def cfgs(repo):
    return {name: load_emulator(str(repo / "config" / f"{name}.yaml"))
            for name in ("emulator", "emulator-backdrivable", "emulator-nominal")}


def _screw_lambda(cfg, i):
    """Lead angle of actuator i from the model's lead and the scenario's diameter (independent)."""
    motor = getattr(cfg.robot.motors, ("shoulder", "elbow", "wrist")[i])
    lead = 2 * math.pi / motor.lead_rho
    return math.atan(lead / (math.pi * cfg.self_locking.screw_mean_diameter[i]))


def test_the_default_drives_are_self_locking_and_the_backdrivable_ones_not(cfgs):
    for name, locking in (("emulator", True), ("emulator-backdrivable", False)):
        cfg = cfgs[name]
        lams = [cfg.self_locking.worm_lead_angle] + [_screw_lambda(cfg, i) for i in range(3)]
        for lam, phi in zip(lams, cfg.self_locking.friction_angle, strict=True):
            eta_back = math.tan(lam - phi) / math.tan(lam)
            assert (eta_back < 0) == locking, (name, lam, phi)
    assert abs(math.degrees(_screw_lambda(cfgs["emulator"], 0)) - 9.04) < 0.01  # 4 mm lead, 8 mm screw


def test_zero_volts_holds_the_rest_pose_for_10_s(cfgs):
    """Default scenario, 0 V for 10 s from the rest pose: no joint moves (the drives' contact
    springs start carrying the load, as after standing still; no creep, no transient)."""
    plant = TruePlant(cfgs["emulator"])
    q0 = plant.q
    for _ in range(10000):
        plant.step(np.zeros(4))
    assert np.abs(plant.q - q0).max() < 1e-7, plant.q - q0
    assert np.abs(plant.qd).max() < 1e-9


def test_a_pose_held_after_motion_stays_held(cfgs):
    """Drive the shoulder up for 0.3 s, then 0 V: it stops at once and holds that pose for 5 s
    (within the nut's elastic deflection L / (k_ax l'^2), under 0.2 mrad)."""
    plant = TruePlant(cfgs["emulator"])
    for _ in range(300):
        plant.step(np.array([0.0, 12.0, 0.0, 0.0]))
    for _ in range(100):
        plant.step(np.zeros(4))
    q1 = plant.q
    for _ in range(5000):
        plant.step(np.zeros(4))
    assert abs(q1[1] - cfgs["emulator"].plant.initial_q[1]) > 0.02  # it did move
    assert np.abs(plant.q - q1).max() < 2e-4
    assert np.abs(plant.qd).max() < 1e-9


@pytest.mark.parametrize("name", ["emulator-backdrivable", "emulator-nominal"])
def test_a_backdrivable_plant_falls_at_zero_volts(cfgs, name):
    """eta_back > 0: gravity drives the screws; the shoulder sinks (q2 falls) within 5 s."""
    plant = TruePlant(cfgs[name])
    q0 = plant.q
    for _ in range(5000):
        plant.step(np.zeros(4))
    assert plant.q[1] - q0[1] < -0.05, plant.q - q0


def _lockonly(cfg):
    """The default scenario's drives on the otherwise frictionless nominal plant, so that the
    thresholds below are the screw law's alone (no Coulomb, viscous or motor damping to add)."""
    return dataclasses.replace(cfg, self_locking=cfg.self_locking.__class__())


@pytest.mark.parametrize("direction", ["raise", "lower"])
def test_a_driven_screw_moves_beyond_the_efficiency_threshold_and_not_below(cfgs, direction):
    """Shoulder only: the least voltage that raises the load L is L / (eta_fwd A); the least that
    lowers it pushes down with -eta_back L / A. At 0.8x the threshold the joint stays put, at
    1.5x it moves the commanded way. Nominal plant (no other friction) with the CPM's drives."""
    cfg = _lockonly(cfgs["emulator-nominal"])
    lam, phi = _screw_lambda(cfg, 0), cfg.self_locking.friction_angle[1]
    eta_fwd = math.tan(lam) / math.tan(lam + phi)
    eta_back = math.tan(lam - phi) / math.tan(lam)
    probe = TruePlant(cfg)
    q0 = probe.q
    _, load, A = probe.terms(q0, np.zeros(4))
    L = load[1]
    assert L > 0  # gravity pulls q2 down: raising is q2' > 0
    u_thr = (L / eta_fwd if direction == "raise" else eta_back * L) / A[1, 1]
    sign = 1.0 if direction == "raise" else -1.0
    assert np.sign(u_thr) == sign
    moved = {}
    for factor in (0.8, 1.5):
        plant = TruePlant(cfg)
        u = np.array([0.0, factor * u_thr, 0.0, 0.0])
        for _ in range(1000):
            plant.step(u)
        moved[factor] = plant.q[1] - q0[1]
    assert abs(moved[0.8]) < 2e-4, moved  # elastic deflection only
    assert sign * moved[1.5] > 2e-3, moved  # it moves, the commanded way


def test_driven_power_reaches_the_load_with_the_forward_efficiency(cfgs):
    """Raising at steady speed on the lock-only plant: the motor's torque A u balances the load
    L / eta_fwd plus the motor's back-EMF damping; so (A u - damping) v = L v / eta_fwd."""
    cfg = _lockonly(cfgs["emulator-nominal"])
    plant = TruePlant(cfg)
    u = np.array([0.0, 8.0, 0.0, 0.0])  # above the 3.1 V threshold
    for _ in range(400):
        plant.step(u)
    q, qd = plant.q, plant.qd
    assert qd[1] > 0.01  # moving up
    M, bias, A = plant.terms(q, qd)
    _, rb_load, _ = plant.terms(q, np.zeros(4))  # G(q): the Coriolis part at these speeds is tiny
    motor_damping = bias[1] - rb_load[1]  # r rho l' (J l'' q' + B l') q' at this q, q'
    lam, phi = _screw_lambda(cfg, 0), cfg.self_locking.friction_angle[1]
    eta_fwd = math.tan(lam) / math.tan(lam + phi)
    net = A[1, 1] * u[1] - motor_damping
    assert net * eta_fwd == pytest.approx(rb_load[1], rel=0.02)


def test_stick_slip_stops_without_chatter_or_energy_gain(cfgs):
    """0 V from a moving state on the default scenario: every joint comes to rest and sticks;
    the energy (incl. the contact springs) never rises; no velocity sign flips once stopped."""
    plant = TruePlant(cfgs["emulator"])
    plant.reset([0.0, 0.6, -1.6, 1.0], [0.5, 0.3, -0.3, 0.4])
    prev = plant.energy()
    start = prev
    for _ in range(1000):
        plant.step(np.zeros(4))
        e = plant.energy()
        assert e <= prev + 1e-9 * abs(start)
        prev = e
    flips = np.zeros(4)
    v_prev = plant.qd
    for _ in range(1000):
        plant.step(np.zeros(4))
        flips += (np.sign(plant.qd) * np.sign(v_prev) < 0) & (np.abs(plant.qd) > 1e-12)
        v_prev = plant.qd
    assert np.abs(plant.qd).max() < 1e-9
    assert flips.sum() == 0


def _scenario(repo, **lock):
    import yaml

    data = yaml.safe_load((repo / "config" / "emulator.yaml").read_text())
    data["self_locking"].update(lock)
    cfg = emulator_from_dict(data, str(repo / "config" / "emulator.yaml"))
    check_scenario_physics(cfg)  # the contact stiffness against the step needs the plant
    return cfg


def test_bad_self_locking_keys_are_named(repo):
    with pytest.raises(ConfigError, match="self_locking.*friction_angle"):
        _scenario(repo, friction_angle=[0.1, 0.2, 0.2])
    with pytest.raises(ConfigError, match="self_locking.*nut_angle"):
        _scenario(repo, nut_angle=0.1)
    with pytest.raises(ConfigError, match="self_locking.screw_mean_diameter.*80 deg"):
        _scenario(repo, screw_mean_diameter=[0.0011, 0.008, 0.008], friction_angle=[0.1, 0.7, 0.2, 0.2])
    with pytest.raises(ConfigError, match="self_locking.screw_stiffness.*too stiff"):
        _scenario(repo, screw_stiffness=1.0e+12)
    with pytest.raises(ConfigError, match="self_locking.worm_damping.*too stiff"):
        _scenario(repo, worm_damping=1.0e+5)
