"""The two shipped scenarios against the controller's model: emulator-nominal.yaml IS the model
(M, C~ q' + G and A agree to rounding); emulator.yaml differs from it by the stated amounts,
read from both files and checked in the plant's own matrices."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import yaml

from cpmctl.config.emulator import load_emulator
from cpmctl.config.robot import JOINTS, LINKS
from cpmctl.emulator.plant import TruePlant
from cpmctl.emulator.sensors import encoder_steps
from cpmctl.model import load_model


@pytest.fixture(scope="module")
def files(repo):
    cfg = repo / "config"
    return {
        "model": load_model(str(cfg / "cpm.yaml")),
        "cpm": yaml.safe_load((cfg / "cpm.yaml").read_text()),
        "default_yaml": yaml.safe_load((cfg / "emulator.yaml").read_text()),
        "default": load_emulator(str(cfg / "emulator.yaml")),
        "nominal": load_emulator(str(cfg / "emulator-nominal.yaml")),
    }


def workspace_samples(model, n=7):
    lim = model.joint_limits
    return [np.array(q) for q in itertools.product(*[np.linspace(lo, hi, n) for lo, hi in lim])]


def test_nominal_scenario_reproduces_the_model(files):
    model = files["model"]
    plant = TruePlant(files["nominal"])
    rng = np.random.default_rng(7)
    lim = model.joint_limits
    for _ in range(40):
        q = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.random(4)
        qd = rng.normal(size=4)
        M, bias, A = plant.terms(q, qd)
        np.testing.assert_allclose(M, model.mass_matrix(q), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(bias, model.bias_forces(q, qd), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(A, model.input_matrix(q), rtol=1e-12, atol=1e-14)


def test_nominal_scenario_has_no_friction_noise_quantisation_or_latency(files):
    cfg = files["nominal"]
    f = cfg.friction
    assert max(f.coulomb + f.static + f.viscous) == 0.0
    assert not np.any(encoder_steps(cfg))
    assert cfg.sensors.extension_noise_std == 0.0 and cfg.sensors.waist_noise_std == 0.0
    assert cfg.latency_periods == 0
    assert cfg.plant.actuator_inertia == "averaged"


def test_default_scenario_perturbs_the_inertial_parameters_as_stated(files):
    """+25 % link mass, +30 % link inertia, COM shifted by 10 % of the link length."""
    cpm, plant = files["cpm"], TruePlant(files["default"])
    lengths = [cpm["geometry"][k] for k in ("d1", "a2", "a3", "a4")]
    for name, length in zip(LINKS, lengths, strict=True):
        nominal = cpm["links"][name]
        true = getattr(plant.true_params.links, name)
        assert true.mass == pytest.approx(1.25 * nominal["mass"], rel=1e-12)
        np.testing.assert_allclose(true.inertia, 1.30 * np.array(nominal["inertia"]), rtol=1e-12)
        shift = np.array(true.com) - np.array(nominal["com"])
        np.testing.assert_allclose(shift, [0.10 * length, 0.0, 0.0], atol=1e-15)
    for name in ("shoulder", "elbow", "wrist"):
        nominal = cpm["actuators"][name]
        true = getattr(plant.true_params.actuators, name)
        assert true.housing_mass == pytest.approx(1.25 * nominal["housing_mass"])
        assert true.rod_mass == pytest.approx(1.25 * nominal["rod_mass"])


def test_default_scenario_motors_are_weaker_and_more_damped(files):
    """A_true = 0.85 A_model exactly (A depends on K only through a factor); the motor damping
    part of C~ q' is 1.5 times the model's."""
    model, plant = files["model"], TruePlant(files["default"])
    rng = np.random.default_rng(8)
    lim = model.joint_limits
    for _ in range(10):
        q = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.random(4)
        np.testing.assert_allclose(np.diag(plant.terms(q, np.zeros(4))[2]), 0.85 * np.diag(model.input_matrix(q)),
                                   rtol=1e-12)
        # damping: the part of C~ q' linear in a small q' (Coriolis terms are quadratic)
        eps = 1e-6
        for j in range(4):
            e = np.zeros(4)
            e[j] = eps
            b_true = (plant.terms(q, e)[1] - plant.terms(q, -e)[1])[j] / (2 * eps)
            b_model = (model.bias_forces(q, e) - model.bias_forces(q, -e))[j] / (2 * eps)
            assert b_true == pytest.approx(1.5 * b_model, rel=1e-6)


def test_default_scenario_inertia_varies_with_the_extension(files):
    """Against the same plant with the actuators averaged over the stroke (what the model does),
    the varying plant's M and G differ, by amounts that change along the stroke. The waist
    inertia's difference changes sign (the average lies inside the stroke); the shoulder's
    gravity torque gains the weight of its own actuator, whose COM moves with q2 in the
    turret frame, which a constant (averaged) turret body cannot carry."""
    cfg = files["default"]
    varying = TruePlant(cfg)
    averaged = TruePlant(dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, actuator_inertia="averaged")))
    dM, dG = [], []
    for q2 in np.linspace(0.02, 1.2, 7):
        q = np.array([0.0, q2, -1.6, 1.0])
        dM.append(varying.terms(q, np.zeros(4))[0][0, 0] - averaged.terms(q, np.zeros(4))[0][0, 0])
        dG.append(varying.terms(q, np.zeros(4))[1][1] - averaged.terms(q, np.zeros(4))[1][1])
    assert max(np.abs(dM)) > 1e-3 and max(np.abs(dG)) > 0.05  # kg m^2, N m
    assert min(dM) < 0 < max(dM)
    assert np.ptp(dG) > 0.1


def test_default_scenario_friction_meets_the_rule(files):
    """Pitch joints: F_c >= 10 % of the largest |G_i| over the workspace (computed from the model
    and from the true plant); the waist at least the elbow's value; viscous friction everywhere."""
    model, cfg = files["model"], files["default"]
    plant = TruePlant(cfg)
    g_model = np.zeros(4)
    g_true = np.zeros(4)
    for q in workspace_samples(model):
        g_model = np.maximum(g_model, np.abs(model.bias_forces(q, np.zeros(4))))
        g_true = np.maximum(g_true, np.abs(plant.terms(q, np.zeros(4))[1]))
    fc = np.array(cfg.friction.coulomb)
    for i in (1, 2, 3):
        assert g_model[i] > 0
        assert fc[i] >= 0.10 * max(g_model[i], g_true[i]), (JOINTS[i], fc[i], g_model[i], g_true[i])
    assert fc[0] >= fc[2]
    assert min(cfg.friction.viscous) > 0
    assert all(s >= c for s, c in zip(cfg.friction.static, cfg.friction.coulomb, strict=True))


def test_default_scenario_sensors_and_latency(files):
    cfg, raw = files["default"], files["default_yaml"]
    steps = encoder_steps(cfg)
    assert steps[1:] == pytest.approx([2e-6] * 3)
    assert steps[0] == pytest.approx(2 * np.pi / 4096)
    assert cfg.sensors.extension_noise_std > 0 and cfg.sensors.waist_noise_std > 0
    assert raw["latency_periods"] == 1 == cfg.latency_periods
    assert cfg.plant.substeps / cfg.firmware.control_period >= 5000
