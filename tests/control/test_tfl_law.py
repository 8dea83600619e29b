"""The TFL inner loop (22): the kernel against the NumPy reference, and the linearisation itself:
with the model's own acceleration, phi'' (by finite differences along the motion) equals v."""

from __future__ import annotations

import numpy as np
import pytest
from sim_nominal import Plant, ideal_transmission

from cpmctl.control import layout as L
from cpmctl.control.reference import ReferenceFollower
from cpmctl.control.runner import PathFollower
from cpmctl.control.tfl import virtual_output_k
from cpmctl.model.kinematics import inverse_kinematics_k
from cpmctl.paths.kernels import path_eval_k


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def random_states(control, path, n, seed):
    """(q, q') near the path: wrist within ~1 cm, pitch within ~0.05 rad, joint rates ~0.3 rad/s."""
    rng = np.random.default_rng(seed)
    P = control.model.P
    out = []
    while len(out) < n:
        y = path.point(rng.uniform(0, path.period))
        y[:3] += rng.normal(0, 0.01, 3)
        y[3] += rng.normal(0, 0.05)
        q = np.zeros(4)
        assert inverse_kinematics_k(y, P, float(control.elbow_sign), q) == 0
        out.append((q, rng.normal(0, 0.3, 4)))
    return out


def phi_of(q, P, path):
    y = np.zeros(4)
    from cpmctl.model.kinematics import wrist_output_k

    wrist_output_k(q, P, y)
    phi = np.zeros(4)
    path_eval_k(path.kind, path.params(), y, np.zeros(4), phi, np.zeros((4, 4)), np.zeros(4), np.zeros(4))
    return phi


@pytest.mark.parametrize("mode", ["robust", "state_feedback"])
@pytest.mark.parametrize("path_name", ["paper-fig3", "paper-fig4"])
def test_numba_kernel_agrees_with_numpy_reference(control, mode, path_name):
    path = control.path(path_name)
    gains = control.tfl_gains(mode)
    fast = PathFollower(control.model.P, path, gains)
    ref = ReferenceFollower(control.model.P, path, gains)
    saturated = 0
    for q, qd in random_states(control, path, 60, seed=11):
        f1 = fast.step(q, qd, 1e-3)
        f2 = ref.step(q, qd, 1e-3)
        assert f1 == f2
        assert np.max(np.abs(fast.u - ref.u)) < 1e-9
        assert np.max(np.abs(fast.diag - ref.diag)) < 1e-9
        assert np.max(np.abs(fast.state - ref.state)) < 1e-9
        saturated += bool(f1 & L.F_SATURATED)
    assert 0 < saturated < 60  # both branches of the saturation logic were exercised


@pytest.mark.parametrize("direction", ["measured", "blended"])
@pytest.mark.parametrize("path_name", ["paper-fig3", "paper-fig4"])
def test_numba_kernel_agrees_with_numpy_reference_in_the_stick_band(control, path_name, direction):
    """Joint rates ~v_s (the screw-friction term's tanh scale), where the blended direction mixes
    the measured and the commanded q'_c = J_phi^-1 e_1 eta_2^2ref."""
    path = control.path(path_name)
    gains = control.tfl_gains("robust")
    assert gains[L.G_SCREW_ON] == 1.0
    gains[L.G_SCREW_DIR] = L.SCREW_DIRECTIONS[direction]
    fast = PathFollower(control.model.P, path, gains)
    ref = ReferenceFollower(control.model.P, path, gains)
    for q, qd in random_states(control, path, 40, seed=12):
        qd = qd * gains[L.G_SCREW_VSCALE] / 0.3
        assert fast.step(q, qd, 1e-3) == ref.step(q, qd, 1e-3)
        assert np.max(np.abs(fast.u - ref.u)) < 1e-9
        assert np.max(np.abs(fast.diag - ref.diag)) < 1e-9


def test_j_phi_and_djphi_qd_match_finite_differences(control):
    path = control.path("paper-fig4")
    P = control.model.P
    work = np.zeros(L.WORK_LEN)
    h = 1e-6
    for q, qd in random_states(control, path, 10, seed=5):
        virtual_output_k(q, qd, P, path.kind, path.params(), work)
        jphi = work[L.W_JPHI : L.W_JPHI + 16].reshape(4, 4).copy()
        djphi = work[L.W_DJPHI : L.W_DJPHI + 4].copy()
        num = np.column_stack([(phi_of(q + h * e, P, path) - phi_of(q - h * e, P, path)) / (2 * h)
                               for e in np.eye(4)])
        assert np.allclose(jphi, num, rtol=1e-6, atol=1e-7)
        t = 1e-4  # d^2/dt^2 phi(q + t q') = q'^T Hess(phi) q' = dJ_phi/dt q'
        second = (phi_of(q + t * qd, P, path) - 2 * phi_of(q, P, path) + phi_of(q - t * qd, P, path)) / t**2
        assert np.allclose(djphi, second, rtol=1e-4, atol=1e-6)


def test_feedback_transformation_linearises_the_model(control):
    """phi'' = alpha + beta u = v (23) when the plant is the model: check phi'' independently,
    by finite differences of phi along q(t) = q + q' t + q'' t^2 / 2 with q'' from (15)."""
    path = control.path("paper-fig3")
    P = control.model.P
    # the plant is the ideal (15), so the law's screw-friction term is off (its own test:
    # test_screw_friction_model.py, u moves by exactly A^-1 tau_f)
    ctl = PathFollower(P, path, ideal_transmission(control).tfl_gains("robust"))
    plant = Plant(P)
    checked = 0
    for q, qd in random_states(control, path, 400, seed=7):  # most saturate 24 V at K + K0, Kp 120
        flags = ctl.step(q, qd, 0.0)
        if flags & L.F_SATURATED:
            continue  # clipped u no longer realises v
        qdd = plant.accel(q, qd, ctl.u)
        t = 1e-4
        ahead, behind = q + qd * t + 0.5 * qdd * t * t, q - qd * t + 0.5 * qdd * t * t
        phidd = (phi_of(ahead, P, path) - 2 * phi_of(q, P, path) + phi_of(behind, P, path)) / t**2
        v = ctl.diag[L.D_V : L.D_V + 4]
        assert np.allclose(phidd, v, rtol=1e-4, atol=1e-4 * (1 + np.abs(v).max()))
        checked += 1
    assert checked >= 10
