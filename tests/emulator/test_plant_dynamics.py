"""The true plant against physics: the actuators' extension-dependent inertia and its derivative,
Christoffel-consistent Coriolis terms, gravity as the gradient of the true potential, energy
conservation with friction, damping and input off, friction that only removes energy, RK4's
fourth-order convergence, the voltage limit and the stroke end stops."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cpmctl.config.emulator import load_emulator
from cpmctl.emulator import plant_layout as XL
from cpmctl.emulator.actuator_motion import add_actuator_pi_and_partial_k
from cpmctl.emulator.friction import joint_friction_k
from cpmctl.emulator.plant import TruePlant
from cpmctl.model import layout as L
from cpmctl.model._generated_rigid_body import rb_mass_matrix_pi
from cpmctl.model.inertia import actuator_pi_k


@pytest.fixture(scope="module")
def default_cfg(repo):
    return load_emulator(str(repo / "config" / "emulator.yaml"))


def conservative(cfg, stop_damping=0.0, friction=False):
    """The scenario with motor damping, joint and drive friction (unless asked) and stop damping off."""
    plant = dataclasses.replace(cfg.plant, motor_B_scale=0.0, end_stop_damping=stop_damping)
    fr = cfg.friction if friction else dataclasses.replace(
        cfg.friction, coulomb=(0.0,) * 4, static=(0.0,) * 4, viscous=(0.0,) * 4)
    lock = cfg.self_locking if friction else dataclasses.replace(cfg.self_locking, friction_angle=(0.0,) * 4)
    return dataclasses.replace(cfg, plant=plant, friction=fr, self_locking=lock)


def random_q(rng, plant, margin=0.05):
    lim = np.array([getattr(plant.params.joint_limits, n) for n in ("waist", "shoulder", "elbow", "wrist")])
    return lim[:, 0] + margin + (lim[:, 1] - lim[:, 0] - 2 * margin) * rng.random(4)


def test_actuator_inertia_and_its_derivative(default_cfg):
    """pi_act(q) equals the model's actuator_pi_k, and d pi_act/dq its central difference."""
    plant = TruePlant(default_cfg)
    P, Xp = plant.P, plant.X
    rng = np.random.default_rng(1)
    eps = 1e-6
    for i in range(3):
        ha, phx, phy = Xp[XL.HOUSING_ANGLE + i], Xp[XL.HOUSING_X + i], Xp[XL.HOUSING_Y + i]
        mh, mr = Xp[XL.M_HOUSING + i], Xp[XL.M_ROD + i]
        assert mh > 0 and mr > 0
        for _ in range(5):
            qj = random_q(rng, plant)[i + 1]
            pi, dpi = np.zeros(10), np.zeros(10)
            add_actuator_pi_and_partial_k(i, qj, P, ha, phx, phy, mh, mr, pi, dpi)
            ref, hi, lo = np.zeros(10), np.zeros(10), np.zeros(10)
            actuator_pi_k(i, qj, P, ha, mh, mr, ref)
            actuator_pi_k(i, qj + eps, P, ha, mh, mr, hi)
            actuator_pi_k(i, qj - eps, P, ha, mh, mr, lo)
            np.testing.assert_allclose(pi, ref, rtol=1e-13, atol=1e-15)
            fd = (hi - lo) / (2 * eps)
            np.testing.assert_allclose(dpi, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
            assert np.abs(dpi).max() > 1e-4  # the inertia really varies with the extension


def test_turret_parameters_enter_the_mass_matrix_only_as_Iyy(default_cfg):
    """The kernel's shortcut for the shoulder actuator (booked to the turret) rests on this."""
    plant = TruePlant(default_cfg)
    geo = plant.P[L.D1 : L.D1 + 4]
    rng = np.random.default_rng(2)
    D = np.zeros((4, 4))
    for k in range(10):
        e = np.zeros(L.PI_LEN)
        e[k] = 1.0  # link 1 (turret) block
        rb_mass_matrix_pi(random_q(rng, plant), geo, e, D)
        expect = np.zeros((4, 4))
        if k == 7:  # Iyy
            expect[0, 0] = 1.0
        np.testing.assert_allclose(D, expect, atol=1e-14)


def _numeric_mass_partials(plant, q, eps=1e-6):
    return np.array([(plant.terms(q + eps * e, np.zeros(4))[0] - plant.terms(q - eps * e, np.zeros(4))[0]) / (2 * eps)
                     for e in np.eye(4)])


def test_coriolis_is_christoffel_of_the_true_mass_matrix(default_cfg):
    """With motor damping off, bias(q, q') - bias(q, 0) is the Christoffel contraction of the
    numerically differentiated M_true(q), extension-dependent actuator inertia included."""
    plant = TruePlant(conservative(default_cfg))
    rng = np.random.default_rng(3)
    for _ in range(6):
        q = random_q(rng, plant)
        qd = rng.normal(scale=0.8, size=4)
        dM = _numeric_mass_partials(plant, q)
        c = np.einsum("ikj,i,j->k", dM, qd, qd) - 0.5 * np.einsum("kij,i,j->k", dM, qd, qd)
        got = plant.terms(q, qd)[1] - plant.terms(q, np.zeros(4))[1]
        np.testing.assert_allclose(got, c, rtol=1e-6, atol=1e-7 * np.abs(c).max())


def test_gravity_is_the_gradient_of_the_true_potential(default_cfg):
    plant = TruePlant(default_cfg)
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(6):
        q = random_q(rng, plant)
        G = plant.terms(q, np.zeros(4))[1]
        grad = np.array([(plant.energy(np.r_[q + eps * e, np.zeros(4)]) - plant.energy(np.r_[q - eps * e, np.zeros(4)]))
                         / (2 * eps) for e in np.eye(4)])
        np.testing.assert_allclose(G, grad, rtol=1e-6, atol=1e-6)


def test_mass_matrix_symmetric_positive_definite(default_cfg):
    plant = TruePlant(default_cfg)
    rng = np.random.default_rng(5)
    for _ in range(50):
        M = plant.terms(random_q(rng, plant, 0.0), np.zeros(4))[0]
        np.testing.assert_allclose(M, M.T, atol=1e-12 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0


def _in_stroke(cfg, plant):
    d = plant.extensions()
    st = np.array([cfg.robot.actuators.shoulder.stroke, cfg.robot.actuators.elbow.stroke,
                   cfg.robot.actuators.wrist.stroke])
    return bool(np.all(d >= st[:, 0]) and np.all(d <= st[:, 1]))


@pytest.mark.parametrize("inertia", ["varying", "averaged"])
def test_energy_is_conserved_with_friction_damping_and_input_off(default_cfg, inertia):
    """Free motion of the perturbed plant (input, motor damping and friction off) for 0.8 s,
    clear of the end stops: 1/2 q'^T M q' + V stays constant to rounding, with the actuators'
    inertia varying with their extension (total derivatives in C and G) or averaged."""
    cfg = conservative(default_cfg)
    cfg = dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, actuator_inertia=inertia))
    plant = TruePlant(cfg)
    plant.reset([0.0, 0.6, -1.6, 1.0], [1.5, 0.3, -0.3, 0.5])
    e0 = plant.energy()
    kinetic0 = e0 - plant.energy(np.r_[plant.q, np.zeros(4)])
    energies = []
    for _ in range(800):
        plant.step(np.zeros(4))
        assert _in_stroke(cfg, plant)
        energies.append(plant.energy())
    assert kinetic0 > 1.0  # a real motion
    assert np.abs(np.array(energies) - e0).max() < 1e-10 * abs(e0)
    assert np.abs(plant.q - [0.0, 0.6, -1.6, 1.0]).max() > 0.3  # and it went somewhere


def test_energy_through_end_stop_contact(default_cfg):
    """An undamped end stop is a spring whose energy counts: across contacts the total stays
    within the integrator's accuracy at a stiff contact (5e7 N/m): measured 1.05e-4 of the
    energy after 3 s of repeated contacts, bounded here at 3e-4."""
    cfg = conservative(default_cfg)
    plant = TruePlant(cfg)
    plant.reset([0.0, 0.6, -1.6, 1.0], [1.5, 0.8, -0.8, 2.0])
    e0 = plant.energy()
    contact = False
    energies = []
    for _ in range(3000):
        plant.step(np.zeros(4))
        contact |= not _in_stroke(cfg, plant)
        energies.append(plant.energy())
    assert contact
    assert np.abs(np.array(energies) - e0).max() < 3e-4 * abs(e0)


def test_friction_torque_never_does_positive_work(default_cfg):
    plant = TruePlant(default_cfg)
    rng = np.random.default_rng(6)
    tau = np.zeros(4)
    for v in [*rng.normal(scale=1e-3, size=(200, 4)), *rng.normal(scale=1.0, size=(200, 4)), np.zeros(4)]:
        joint_friction_k(np.asarray(v, dtype=float), plant.X, tau)
        assert np.all(tau * v <= 0.0)
    # and at speed it is the sliding level plus viscous, F_c + b v
    joint_friction_k(np.array([1.0, 1.0, 1.0, 1.0]), plant.X, tau)
    f = default_cfg.friction
    np.testing.assert_allclose(-tau, np.array(f.coulomb) + np.array(f.viscous), rtol=1e-9)


def test_friction_only_removes_energy_through_stick_slip(default_cfg):
    """Free motion with the default friction (motor damping and input off, undamped end stops):
    the joints reverse (slip in both directions) and the waist comes to rest and sticks; through
    all of it the energy never rises over a period, and it falls by a lot."""
    plant = TruePlant(conservative(default_cfg, friction=True))
    plant.reset([0.0, 0.6, -1.6, 1.0], [1.5, 0.8, -0.8, 2.0])
    prev = plant.energy()
    start = prev
    u = np.zeros(4)
    reversals = np.zeros(4)
    v_prev = plant.qd
    for _ in range(3000):
        plant.step(u)
        e = plant.energy()
        assert e <= prev + 1e-9 * abs(start)
        prev = e
        reversals += np.sign(plant.qd) * np.sign(v_prev) < 0
        v_prev = plant.qd
    assert start - prev > 10.0
    assert np.all(np.isfinite(plant.x))
    assert abs(plant.qd[0]) < 1e-9  # the waist sticks
    assert reversals[1:].sum() >= 3  # and the pitch joints slipped back and forth


def test_rk4_converges_at_fourth_order(default_cfg):
    """Halving the step shrinks the error 16-fold (smooth dynamics: friction and stops off).
    The steps here (20 ms periods, 10 down to 2.5 ms) are coarse so that the error is visible;
    at the plant's own 0.2 ms it is at rounding level."""
    def run(substeps):
        cfg = conservative(default_cfg)
        cfg = dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, substeps=substeps),
                                  firmware=dataclasses.replace(cfg.firmware, control_period=0.02))
        p = TruePlant(cfg)
        p.reset([0.0, 0.6, -1.6, 1.0], [2.0, 0.8, -0.8, 1.5])
        for _ in range(10):
            p.step(np.array([2.0, 6.0, -3.0, 1.0]))
        return p.x.copy()

    ref = run(64)
    errors = [np.abs(run(n) - ref).max() for n in (2, 4, 8)]
    for coarse, fine in zip(errors[:-1], errors[1:], strict=True):
        assert 12.0 < coarse / fine < 20.0, errors


def test_voltage_is_clipped_at_the_limit(default_cfg):
    plant = TruePlant(default_cfg)
    mask = plant.step(np.array([100.0, -100.0, 3.0, math.nan]))
    lim = default_cfg.robot.voltage_limit
    np.testing.assert_array_equal(plant.u_applied, [lim, -lim, 3.0, 0.0])
    assert mask == 0b1011


def test_end_stop_holds_the_actuator_with_a_contact_force(default_cfg):
    """Full voltage into the stroke end (reached after about 1.5 s): the extension stops just
    past d_max, held by the stop's contact force against the motor's stall force."""
    plant = TruePlant(default_cfg)
    d_max = default_cfg.robot.actuators.shoulder.stroke[1]
    sign = 1.0  # + voltage extends the shoulder actuator (A_22 = r rho K l' > 0 with l' > 0)
    assert plant.actuator_slopes(plant.q)[0] > 0
    peak = 0.0
    for _ in range(2000):
        plant.step(np.array([0.0, sign * 24.0, 0.0, 0.0]))
        peak = max(peak, plant.extensions()[0])
    assert np.all(np.isfinite(plant.x))
    assert d_max < peak < d_max + 1e-3  # reached the stop, penetrated less than 1 mm
    assert abs(plant.qd[1]) < 1e-3  # and rests there
