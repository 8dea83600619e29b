"""The tuned robust outer loop (issues 7, 10): the shipped gains are the documented design, the law's
model carries the CPM's nominal screw friction, and the hardest plant of the seed-0 robustness
sweep (self-locking drives, the default scenario) stays within the sweep's 3 mm bound."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.control.gains import closed_loop_poles


@pytest.fixture(scope="module")
def cfg_path(repo):
    return str(repo / "config" / "controller.yaml")


@pytest.fixture(scope="module")
def control(cfg_path):
    from cpmctl.config.control import load_control

    return load_control(cfg_path)


def channel(M, i):
    """(stiffness, rate gain) of channel i of a diagonal-by-channel 3x6 gain."""
    M = np.asarray(M, float)
    return -M[i, 2 * i], -M[i, 2 * i + 1]


def test_gains_are_the_documented_design(control):
    t = control.controllers.transversal
    K, K0, K1, mu = np.array(t.K), np.array(t.robust.K0), np.array(t.robust.K1), t.robust.mu
    # no cross-channel terms anywhere
    mask = np.kron(np.eye(3), np.ones((1, 2))).astype(bool)
    for M in (K, K0, K1):
        assert np.all(M[~mask] == 0.0)
    # K + K0: radial and plane lam'' = -2400 lam - 71 lam' (damping 0.72); pitch -2000, -65 (0.73)
    for i, (k, c) in enumerate([(2400.0, 71.0), (2400.0, 71.0), (2000.0, 65.0)]):
        stiff, rate = channel(K + K0, i)
        assert (stiff, rate) == (k, c)
        assert 0.7 <= rate / (2.0 * np.sqrt(stiff)) <= 0.8  # well damped: small approach overshoot
    poles = closed_loop_poles(K + K0)
    assert np.all(poles.real < -20.0) and np.all(np.abs(poles) < 50.0)  # below the 50 Hz velocity filter
    # the switching term acts on the radial and plane errors only; its boundary layer is above the
    # noise floor of ||xi|| (~0.005) and its secant gain K1/mu stays well below the first design's 1e4
    assert [channel(K1, i)[0] for i in range(3)] == [34.0, 34.0, 0.0]
    assert np.all(K1[:, 1::2] == 0.0)
    assert mu == pytest.approx(0.007)
    assert np.abs(K1).max() / mu < 5e3


def test_law_model_carries_the_cpms_nominal_screw_friction(control, repo):
    """The screws' lead angle is the model's lead (cpm.yaml lead_rho: lead = 2 pi / rho) on an 8 mm
    mean diameter; the nut's friction angle is an ACME bronze nut's, atan(0.19 / cos 14.5 deg)."""
    import math

    from cpmctl.config import load_robot

    sf = control.controllers.screw_friction
    assert sf.enabled
    rho = load_robot(str(repo / "config" / "cpm.yaml")).motors.shoulder.lead_rho
    assert sf.lead_angle[1:] == pytest.approx([math.atan(2 * math.pi / rho / (math.pi * 0.008))] * 3, abs=1e-4)
    assert sf.friction_angle[1:] == pytest.approx([math.atan(0.19 / math.cos(math.radians(14.5)))] * 3, abs=2e-3)
    assert sf.velocity_scale <= 0.01  # below the ~0.2 rad/s joint speeds of the paper's 0.1 m/s circles


@pytest.mark.slow
def test_hardest_seed0_sweep_plant_stays_within_3mm(repo, cfg_path):
    """Sample 3 of the seed-0 sweep (shoulder and wrist motor K -35..-39 %, elbow friction x1.95)
    was the worst plant for the first gains (6.0 mm); the tuned law keeps it within 3 mm."""
    from cpmctl.config.control import load_control
    from cpmctl.config.controller import load_controller
    from cpmctl.config.emulator import load_emulator
    from cpmctl.config.runtime import runtime_sections
    from cpmctl.emulator.stability import check_friction_stability
    from cpmctl.experiments.runner import run_once
    from cpmctl.experiments.scenarios import EXPERIMENTS, SWEEP_BASE
    from cpmctl.experiments.sweep import random_plant

    control = load_control(cfg_path)
    rt = runtime_sections(load_controller(cfg_path))
    base = load_emulator(str(repo / "config" / "emulator.yaml"))
    rng = np.random.default_rng(0)
    for _ in range(4):
        cfg, draws = random_plant(base, rng)
    assert draws["shoulder_motor.K"] == pytest.approx(0.61, abs=0.01)  # the draw this test is about
    check_friction_stability(cfg)
    exp = EXPERIMENTS[SWEEP_BASE]
    robust = next(s for s in exp.runs if s.name == "robust")
    m, _ = run_once(control, rt, cfg, exp, robust, exp.duration_s)
    print(f"\nworst seed-0 plant: robust transversal max {m['transversal_max_mm']:.2f} mm, "
          f"rms {m['transversal_rms_mm']:.2f} mm, voltage TV {m['voltage_tv_V_per_s']:.0f} V/s")
    assert m["faults"] == 0  # (lock-step: no wall clock, so no missed cycles to check)
    assert m["transversal_max_mm"] <= 3.0
