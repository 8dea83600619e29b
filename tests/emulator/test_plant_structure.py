"""The structure (15) leaves out, on the pinocchio engine, against physics: the armature current's
first-order lag L/R, the waist worm's backlash with the encoder on the motor side, elastic
transmissions that store (and give back) spring energy, and the amplifier's PWM step and dead band."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from cpmctl.config.emulator import load_emulator  # noqa: E402
from cpmctl.emulator import structural as T  # noqa: E402
from cpmctl.emulator.engine_pinocchio import PinocchioPlant  # noqa: E402
from cpmctl.emulator.stability import check_transmission_stability  # noqa: E402


@pytest.fixture(scope="module")
def structural(repo):
    return load_emulator(str(repo / "config" / "emulator-structural.yaml"))


def with_structure(cfg, **kw):
    return dataclasses.replace(cfg, structure=dataclasses.replace(cfg.structure, **kw))


def test_current_lags_the_voltage_by_l_over_r(structural):
    cfg = with_structure(structural, worm_stiffness=0.0, waist_backlash=0.0)  # rigid worm: rotor on the arm
    p = PinocchioPlant(cfg)
    R, L = cfg.structure.motor_resistance[0], cfg.structure.motor_inductance[0]
    u = 12.0
    p.step(np.array([u, 0.0, 0.0, 0.0]))
    t = p.period
    expected = u / R * (1.0 - math.exp(-t * R / L))  # blocked-rotor response; back-EMF after 1 ms < 0.5 %
    assert p.x[16] == pytest.approx(expected, rel=0.01)
    assert L / R == pytest.approx(1e-3)  # the scenario's documented lag


def test_waist_backlash_is_lost_motion_seen_by_the_motor_encoder(structural):
    cfg = with_structure(structural, motor_inductance=(0.0,) * 4)
    p = PinocchioPlant(cfg)
    gap = cfg.structure.waist_backlash
    k = cfg.structure.worm_stiffness
    u = 3.0
    tau_max = p.S[T.RATIO] * cfg.robot.motors.waist.K * cfg.plant.motor_K_scale * u  # stall torque at the joint
    deltas = {}
    for sign in (1.0, -1.0):
        seen = []
        for n in range(400):
            p.step(np.array([sign * u, 0.0, 0.0, 0.0]))
            if n >= 200:  # the drive has taken up the play and the arm turns
                seen.append(p.x[8] - p.x[0])
            assert p.encoder_view[0] == pytest.approx(p.S[T.RATIO] * p.x[8])  # motor side
        deltas[sign] = np.array(seen)
    for sign, d in deltas.items():
        assert np.all(sign * d >= 0.5 * gap), sign  # in contact on the driving flank
        assert np.all(sign * d <= 0.5 * gap + tau_max / k), sign  # deflected by at most the stall torque


def energy_drift(cfg, substeps: int) -> tuple[float, float, float]:
    """(largest |E - E0| [J], E0, largest nut excursion from centre [m]) over 0.3 s unforced."""
    p = PinocchioPlant(dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, substeps=substeps)))
    p.reset([0.3, 0.6, -1.6, 1.0], [0.5, -0.4, 0.6, 0.8])
    e0 = p.energy()
    worst = swing = 0.0
    for _ in range(300):
        p.step(np.zeros(4))
        worst = max(worst, abs(p.energy() - e0))
        swing = max(swing, abs(p.x[9] - p.extensions()[0]))
    return worst, e0, swing


def test_elastic_transmissions_conserve_energy(structural):
    """Smooth springs (no play): conserved to RK4's accuracy. With the play the force has a kink at
    each contact, which lowers RK4's order there: the drift must still vanish as the step shrinks."""
    plant = dataclasses.replace(structural.plant, motor_B_scale=0.0, end_stop_damping=0.0)
    fr = dataclasses.replace(structural.friction, coulomb=(0.0,) * 4, static=(0.0,) * 4, viscous=(0.0,) * 4)
    lock = dataclasses.replace(structural.self_locking, friction_angle=(0.0,) * 4)  # drive friction dissipates
    cfg = dataclasses.replace(structural, plant=plant, friction=fr, self_locking=lock)
    cfg = with_structure(cfg, motor_inductance=(0.0,) * 4, worm_damping=0.0, screw_damping=(0.0,) * 3)
    smooth = with_structure(cfg, nut_play=(0.0,) * 3, waist_backlash=0.0)
    worst, e0, _ = energy_drift(smooth, 5)
    assert worst < 1e-7 * abs(e0), (worst, e0)
    coarse, e0, swing = energy_drift(cfg, 5)
    fine, _, _ = energy_drift(cfg, 20)
    assert swing > 0.5 * cfg.structure.nut_play[0]  # the nut went through its play
    assert coarse < 1e-4 * abs(e0) and fine < coarse / 10, (coarse, fine)


def test_amplifier_clips_rounds_to_the_pwm_step_and_has_a_dead_band(structural):
    S = T.pack_structure(structural, structural.robot, 0.0, 0.0)
    step, band, lim = structural.structure.pwm_step, structural.structure.pwm_dead_band, structural.robot.voltage_limit
    out = np.zeros(4)
    mask = T.amplifier_k(np.array([0.5 * band, 1.0, 2 * lim, np.nan]), S, out)
    assert out[0] == 0.0
    assert out[1] == pytest.approx(round(1.0 / step) * step) and abs(out[1] - 1.0) <= 0.5 * step
    assert out[2] == pytest.approx(round(lim / step) * step)
    assert out[3] == 0.0
    assert mask == 0b1100


def test_arm_side_waist_encoder_reads_the_arm_not_the_motor(structural):
    cfg = with_structure(structural, waist_encoder="arm")
    p = PinocchioPlant(cfg)
    for _ in range(100):
        p.step(np.array([3.0, 0.0, 0.0, 0.0]))
    assert abs(p.x[8] - p.x[0]) >= 0.5 * cfg.structure.waist_backlash  # the motor is ahead by the play
    assert p.encoder_view[0] == pytest.approx(p.S[T.RATIO] * p.x[0])


def test_a_transmission_too_stiff_for_the_step_is_a_config_error(structural):
    from cpmctl.errors import ConfigError

    too_stiff = with_structure(structural, screw_stiffness=(2.0e7, 2.0e7, 2.0e8))
    with pytest.raises(ConfigError, match=r"structure.screw_stiffness\[2\].*plant.substeps"):
        check_transmission_stability(too_stiff)
    finer = dataclasses.replace(too_stiff, plant=dataclasses.replace(too_stiff.plant, substeps=40))
    check_transmission_stability(finer)  # the same spring at an 8x finer step is fine


def test_sweep_draws_the_structure_within_its_ranges_and_keeps_it_physical(structural):
    from cpmctl.emulator.true_params import true_params
    from cpmctl.experiments.sweep import ARMATURE_LAG_S, random_plant

    rng = np.random.default_rng(5)
    base = structural.structure
    seen_backlash = []
    for _ in range(8):
        cfg, draws = random_plant(structural, rng)
        st = cfg.structure
        assert 0.0 <= st.waist_backlash <= 2 * base.waist_backlash
        assert all(0.0 <= x <= 2 * b for x, b in zip(st.nut_play, base.nut_play, strict=True))
        assert all(0.5 * b <= x <= 2 * b for x, b in zip(st.screw_stiffness, base.screw_stiffness, strict=True))
        lags = [ind / res for ind, res in zip(st.motor_inductance, st.motor_resistance, strict=True)]
        assert all(ARMATURE_LAG_S[0] <= x <= ARMATURE_LAG_S[1] for x in lags)
        S = T.pack_structure(cfg, true_params(cfg), 0.0, 0.0)  # raises if the back-EMF exceeded the damping
        assert np.all(S[[T.NS * i + T.BMECH for i in range(4)]] >= 0.0)
        seen_backlash.append(st.waist_backlash)
    assert np.std(seen_backlash) > 0.1 * base.waist_backlash  # really drawn


def test_kernels_compiled_against_another_layout_are_refused():
    from cpmctl.emulator import engine_pinocchio, pin_constraint

    T.check_layout(T.layout_seen_k, pin_constraint.layout_seen_k, engine_pinocchio.layout_seen_k)
    stale = lambda: (*T.LAYOUT[:-1], -1)  # a cache built before an index moved  # noqa: E731
    with pytest.raises(ImportError, match="numba cache compiled against another layout"):
        T.check_layout(stale)
