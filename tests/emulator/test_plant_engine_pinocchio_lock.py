"""The self-locking drives (cpmctl.emulator.self_lock) in the pinocchio engine.

Physics: a screw or worm with friction angle phi above its lead angle (eta_back < 0) cannot be
turned by its load, so an unpowered arm holds any pose; below it (eta_back > 0) gravity drives the
screws and the arm sinks. The engine must honour the scenario's ``self_locking`` section, as the
native engine does, and on the same physics (no structure, actuator bodies massless) the two
engines, each with its own rigid-body load feeding the same law, must agree to rounding."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from test_plant_engine_pinocchio import drive, massless_actuators, pinocchio_of  # noqa: E402

from cpmctl.config.emulator import SelfLockSection, load_emulator  # noqa: E402
from cpmctl.emulator.engine_pinocchio import PinocchioPlant  # noqa: E402
from cpmctl.emulator.plant import TruePlant  # noqa: E402


@pytest.fixture(scope="module")
def cfgs(repo):
    return {n: load_emulator(str(repo / "config" / f"{n}.yaml"))
            for n in ("emulator", "emulator-structural", "emulator-backdrivable")}


def test_structural_scenario_holds_its_rest_pose_for_10_s_at_zero_volts(cfgs):
    """config/emulator-structural.yaml has no self_locking section: the default (the CPM's
    self-locking drives) applies. 0 V for 10 s: nothing sinks, nothing creeps; the reset put the
    static load into the transmissions and the motor-side locks, so no transient through the play."""
    cfg = cfgs["emulator-structural"]
    assert cfg.self_locking == SelfLockSection() and cfg.self_locking.enabled
    p = PinocchioPlant(cfg)
    q0, enc0 = p.q, p.encoder_view.copy()
    worst = 0.0
    for k in range(10000):
        p.step(np.zeros(4))
        worst = max(worst, np.abs(p.q - q0).max())
        if k == 4999:
            q5 = p.q
    assert worst < 1e-5, worst  # [rad]; back-drivable drives sink 1e-2 rad in 1 s (below)
    assert np.abs(p.q - q5).max() < 1e-6, p.q - q5  # no creep over the last 5 s
    assert np.abs(p.encoder_view - enc0).max() < 1e-6, p.encoder_view - enc0  # motor sides stand still


def test_backdrivable_drives_on_the_structural_plant_sink(cfgs):
    """The back-drivable scenario's thread friction (phi below the lead angle) on the same plant:
    at 0 V gravity turns the screws and the shoulder sinks (q2 falls) within 1 s."""
    cfg = cfgs["emulator-structural"]
    bd = dataclasses.replace(cfg, self_locking=cfgs["emulator-backdrivable"].self_locking)
    assert bd.self_locking.enabled  # thread friction is there, it just does not lock
    p = PinocchioPlant(bd)
    q0 = p.q
    for _ in range(1000):
        p.step(np.zeros(4))
    assert p.q[1] - q0[1] < -0.01, p.q - q0


def test_engines_agree_with_the_drives_self_locking_in_both(cfgs):
    """Driven motion, 1 s, the lock ON in both engines (emulator.yaml's CPM drives): the states
    agree to rounding; the same run with the lock OFF in both differs from it, so the lock acted."""
    c = massless_actuators(cfgs["emulator"])
    assert c.self_locking.enabled
    native, pin = TruePlant(c), PinocchioPlant(pinocchio_of(c))
    travel = drive([native, pin])
    assert travel.max() > 0.05  # a real motion [rad]
    assert np.abs(native.x - pin.x[:8]).max() < 1e-9, np.abs(native.x - pin.x[:8]).max()
    np.testing.assert_allclose(pin.lock_anchor, native.lock_anchor, rtol=0, atol=1e-9)
    off = dataclasses.replace(c, self_locking=dataclasses.replace(c.self_locking, friction_angle=(0.0,) * 4))
    native_off, pin_off = TruePlant(off), PinocchioPlant(pinocchio_of(off))
    drive([native_off, pin_off])
    assert np.abs(native_off.x - pin_off.x[:8]).max() < 1e-9
    assert np.abs(native_off.x - native.x).max() > 1e-3  # the lock's friction changed the motion


def test_a_lock_contact_too_stiff_for_the_motor_side_is_a_config_error(cfgs):
    """On an elastic axis the lock's spring acts on the light motor side (the waist rotor, n^2 J_rot
    = 0.2 kg m^2 at the joint), not on the whole joint inertia: 8e6 N m/rad rings at
    sqrt(8e6 / 0.2) = 6.3e3 rad/s, h omega = 1.26 at h = 0.2 ms; 40 substeps (h = 25 us) are fine."""
    from cpmctl.emulator import stability as T  # the step checks of both engines
    from cpmctl.errors import ConfigError

    cfg = cfgs["emulator-structural"]
    stiff = dataclasses.replace(cfg, self_locking=dataclasses.replace(cfg.self_locking, worm_stiffness=8.0e6))
    with pytest.raises(ConfigError, match=r"waist.*self-locking contact") as info:
        T.check_transmission_stability(stiff)
    assert info.value.key_path == "self_locking.worm_stiffness"
    T.check_transmission_stability(dataclasses.replace(stiff, plant=dataclasses.replace(stiff.plant, substeps=40)))
