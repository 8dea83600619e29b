"""The drives' thread friction as a known term of the TFL law's model (cpmctl.model.power_screw),
checked against the power-screw torques of Shigley's Mechanical Engineering Design, ch. 8 (eq. 8-1,
8-2 with an ACME thread's sec(alpha) on the friction coefficient), and through the law: switching the
term on moves the voltage by exactly A^-1 tau_f (beta^-1 J_phi M^-1 = A^-1 in (22))."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from cpmctl.control import layout as L
from cpmctl.control.runner import PathFollower
from cpmctl.model.kinematics import inverse_kinematics_k
from cpmctl.model.power_screw import add_screw_friction_blended_k, add_screw_friction_k, capacity_factors

# The CPM's lead screws: 4 mm lead, 8 mm mean diameter, ACME (alpha = 14.5 deg), mu = 0.19.
LEAD, DM, ALPHA, MU = 0.004, 0.008, math.radians(14.5), 0.19


def shigley_torques(F, lead, dm, mu, alpha):
    """(raise, lower, ideal) torque [N m] to move axial load F: Shigley (8-1), (8-2), F l / (2 pi)."""
    sec = 1.0 / math.cos(alpha)
    t_raise = F * dm / 2 * (lead + math.pi * mu * dm * sec) / (math.pi * dm - mu * lead * sec)
    t_lower = F * dm / 2 * (math.pi * mu * dm * sec - lead) / (math.pi * dm + mu * lead * sec)
    return t_raise, t_lower, F * lead / (2 * math.pi)


def test_factors_are_shigleys_raise_and_lower_torques():
    lam, phi = math.atan(LEAD / (math.pi * DM)), math.atan(MU / math.cos(ALPHA))
    t_raise, t_lower, t_ideal = shigley_torques(100.0, LEAD, DM, MU, ALPHA)
    raise_f, lower_f = capacity_factors(lam, phi)
    # friction torque = what the motor supplies beyond the ideal torque, per unit ideal torque
    assert raise_f == pytest.approx(t_raise / t_ideal - 1.0, rel=1e-12)
    # lowering: the ideal torque would be -t_ideal (the load helps); the motor must still push t_lower
    assert lower_f == pytest.approx((t_lower + t_ideal) / t_ideal, rel=1e-12)
    assert t_lower > 0.0  # self-locking: phi = 11 deg > lambda = 9 deg
    assert 1.0 < lower_f < raise_f  # the nut takes more than the gravity load either way


def test_kernel_adds_friction_against_the_motion():
    lam, phi = math.atan(LEAD / (math.pi * DM)), math.atan(MU / math.cos(ALPHA))
    rf, lf = capacity_factors(lam, phi)
    raise_f, lower_f = np.full(4, rf), np.full(4, lf)
    load = np.array([10.0, 10.0, -4.0, 3.0])  # G_i [N m]
    qd = np.array([1.0, -1.0, 1.0, 0.0])  # rad/s; v_s = 1e-3 makes tanh a sign
    bias = np.zeros(4)
    add_screw_friction_k(qd, load, raise_f, lower_f, 1e-3, bias)
    # joint 0 moves against its +10 N m load (q' L > 0): raising; joints 1 and 2 move with their
    # loads (q' L < 0): lowering. The friction opposes the motion, so the motor adds it along q'.
    assert bias[0] == pytest.approx(10.0 * rf)
    assert bias[1] == pytest.approx(-10.0 * lf)
    assert bias[2] == pytest.approx(4.0 * lf)
    assert bias[3] == 0.0  # at rest the term vanishes (tanh(0) = 0): the law adds no bias to hold
    # every moving joint: the friction term does positive work for the motor (dissipation), and a
    # self-locking drive needs a push even when lowering: total torque G + tau_f has the sign of q'
    for i in range(3):
        assert bias[i] * qd[i] > 0.0
        assert (load[i] + bias[i]) * qd[i] > 0.0


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


@pytest.mark.parametrize("mode", ["robust", "state_feedback"])
def test_law_voltage_moves_by_a_inverse_tau_f(control, mode):
    import dataclasses

    sf = control.controllers.screw_friction
    on = dataclasses.replace(control, controllers=dataclasses.replace(
        control.controllers, screw_friction=dataclasses.replace(sf, enabled=True, velocity_scale=1e-4)))
    off = dataclasses.replace(control, controllers=dataclasses.replace(
        control.controllers, screw_friction=dataclasses.replace(sf, enabled=False)))
    path = control.path("paper-fig3")
    m = control.model
    raise_f, lower_f, *_ = sf.factors()
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(20):
        y = path.point(rng.uniform(0, path.period))
        y[:3] += rng.normal(0, 0.002, 3)
        q = np.zeros(4)
        assert inverse_kinematics_k(y, m.P, float(control.elbow_sign), q) == 0
        qd = rng.choice([-1.0, 1.0], 4) * rng.uniform(0.05, 0.2, 4)
        a, b = PathFollower(m.P, path, on.tfl_gains(mode)), PathFollower(m.P, path, off.tfl_gains(mode))
        fa, fb = a.step(q, qd, 0.0), b.step(q, qd, 0.0)
        if (fa | fb) & (L.F_SATURATED | L.F_ZERO_OUTPUT):
            continue
        G = m.bias_forces(q, np.zeros(4))  # C~ q' + G at q' = 0
        f = np.where(qd * G > 0.0, raise_f, lower_f)
        tau_f = np.sign(qd) * np.abs(G) * f
        np.testing.assert_allclose(a.u - b.u, np.linalg.solve(m.input_matrix(q), tau_f), rtol=1e-6, atol=1e-9)
        checked += 1
    assert checked >= 10


def test_blended_direction_is_the_commanded_one_while_stuck_and_the_sliding_one_while_moving():
    lam, phi = math.atan(LEAD / (math.pi * DM)), math.atan(MU / math.cos(ALPHA))
    rf, lf = capacity_factors(lam, phi)
    raise_f, lower_f = np.full(4, rf), np.full(4, lf)
    load = np.array([10.0, 10.0, -4.0, 3.0])  # G_i [N m]
    v_s = 1e-3
    qc = np.array([-0.1, 0.1, 0.1, -0.1])  # commanded: the motion about to happen
    # stuck (q' = 0): static friction opposes the motion the motor is about to start, so the motor
    # must supply the new direction's full friction: raise where qc L > 0, lower where qc L < 0
    bias = np.zeros(4)
    add_screw_friction_blended_k(np.zeros(4), qc, load, raise_f, lower_f, v_s, bias)
    np.testing.assert_allclose(bias, np.sign(qc) * np.abs(load) * np.where(qc * load > 0, rf, lf))
    # sliding (|q'| >> v_s) against the command: kinetic friction opposes the actual sliding
    qd = -qc
    bias = np.zeros(4)
    add_screw_friction_blended_k(qd, qc, load, raise_f, lower_f, v_s, bias)
    ref = np.zeros(4)
    add_screw_friction_k(qd, load, raise_f, lower_f, v_s, ref)
    np.testing.assert_allclose(bias, ref, rtol=1e-12)
    # in between, never more than the drive's capacity |L| f of either direction (|s| <= 1)
    for v in np.linspace(-5 * v_s, 5 * v_s, 41):
        bias = np.zeros(4)
        add_screw_friction_blended_k(np.full(4, v), qc, load, raise_f, lower_f, v_s, bias)
        assert np.all(np.abs(bias) <= np.abs(load) * rf * (1 + 1e-12))


def test_blended_term_at_rest_pushes_along_the_path_direction_from_inverse_kinematics(control):
    """At rest on the path, the blended term is tau_f of the joint motion that moving along the
    circle at +eta_2^2ref needs: the sign of dq/d(arc) from finite differences of the closed-form
    IK along sigma (17), independent of the law's J_phi. The measured-only term is 0 there."""
    import dataclasses

    sf = control.controllers.screw_friction
    on = dataclasses.replace(control, controllers=dataclasses.replace(control.controllers, screw_friction=(
        dataclasses.replace(sf, enabled=True, velocity_scale=1e-4, direction="blended"))))
    meas = dataclasses.replace(control, controllers=dataclasses.replace(control.controllers, screw_friction=(
        dataclasses.replace(sf, enabled=True, velocity_scale=1e-4, direction="measured"))))
    off = dataclasses.replace(control, controllers=dataclasses.replace(
        control.controllers, screw_friction=dataclasses.replace(sf, enabled=False)))
    m = control.model
    raise_f, lower_f, *_ = sf.factors()
    checked = 0
    for name in ("paper-fig3", "paper-fig4"):
        path = control.path(name)
        for arc in np.linspace(0.0, path.period, 13)[:-1]:
            q, qp, qm = np.zeros(4), np.zeros(4), np.zeros(4)
            h = 1e-5
            for a, out in ((arc, q), (arc + h, qp), (arc - h, qm)):
                assert inverse_kinematics_k(path.point(a), m.P, float(control.elbow_sign), out) == 0
            dq_ds = (qp - qm) / (2 * h)
            if np.any(np.abs(dq_ds) * 0.1 < 20 * 1e-4):  # a joint at its reversal: tanh not a sign
                continue
            zero = np.zeros(4)
            fs = [PathFollower(m.P, path, c.tfl_gains("robust", speed_ref=0.1)) for c in (on, meas, off)]
            flags = [f.step(q, zero, 0.0) for f in fs]
            if any(fl & (L.F_SATURATED | L.F_ZERO_OUTPUT) for fl in flags):
                continue
            a, b, c = fs
            np.testing.assert_allclose(b.u, c.u, rtol=1e-12, atol=1e-12)  # tanh(0) = 0: nothing at rest
            G = m.bias_forces(q, zero)
            tau_f = np.sign(dq_ds) * np.abs(G) * np.where(dq_ds * G > 0.0, raise_f, lower_f)
            np.testing.assert_allclose(a.u - c.u, np.linalg.solve(m.input_matrix(q), tau_f), rtol=1e-6, atol=1e-9)
            checked += 1
    assert checked >= 6


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("friction_angle", [0.1, 0.2, 0.2, 1.2], "must be"),
        ("lead_angle", [0.0524, 0.1578, 0.1578], "must have shape 4"),
        ("efficiency", 0.4, "unknown key 'efficiency'"),
        ("velocity_scale", 0.0, "must be > 0"),
        ("direction", "tangent", "measured"),
    ],
)
def test_bad_screw_friction_config_is_refused_naming_the_key(repo, tmp_path, key, value, match):
    from cpmctl.config.controller import load_controller
    from cpmctl.errors import ConfigError

    data = yaml.safe_load(open(repo / "config" / "controller.yaml", encoding="utf-8"))
    data["model"] = str(repo / "config" / "cpm.yaml")
    data = copy.deepcopy(data)
    data["controllers"].setdefault("screw_friction", {})[key] = value
    p = tmp_path / "controller.yaml"
    p.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(ConfigError, match=match) as info:
        load_controller(str(p))
    assert info.value.key_path.startswith("controllers.screw_friction." + key)


def test_lead_plus_friction_angle_above_80_deg_is_refused(repo, tmp_path):
    from cpmctl.config.controller import load_controller
    from cpmctl.errors import ConfigError

    data = yaml.safe_load(open(repo / "config" / "controller.yaml", encoding="utf-8"))
    data["model"] = str(repo / "config" / "cpm.yaml")
    data["controllers"].setdefault("screw_friction", {}).update(
        lead_angle=[0.7, 0.1578, 0.1578, 0.1578], friction_angle=[0.7, 0.192, 0.192, 0.192])
    p = tmp_path / "controller.yaml"
    p.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(ConfigError, match="exceeds 80 deg") as info:
        load_controller(str(p))
    assert info.value.key_path == "controllers.screw_friction.friction_angle[0]"
