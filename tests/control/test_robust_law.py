"""The outer transversal laws: state feedback and the robust Lyapunov redesign (27) with the
dimension fix (3x6 gains) and K2 = K1 / mu^2, continuous at ||xi|| = mu."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.control import layout as L
from cpmctl.control.gains import pack_tfl_gains
from cpmctl.control.outer import transversal_k

RNG = np.random.default_rng(21)
K = -np.kron(np.eye(3), [[450.0, 45.0]])
K0 = RNG.normal(0, 5, (3, 6)) - np.kron(np.eye(3), [[300.0, 0.0]])
K1 = RNG.normal(0, 5, (3, 6))
MU = 2e-3


def gains(robust):
    return pack_tfl_gains(K=K, K0=K0, K1=K1, mu=MU, robust=robust, kp=1.0, ki=1.0, integral_limit=1.0,
                          speed_ref=0.1, voltage_limit=24.0, margin_floor=1e-3, centre_tolerance=1e-3,
                          authority_floor=1e-3)


def v_perp(xi, robust=True):
    v = np.zeros(4)
    n = transversal_k(np.asarray(xi, float), gains(robust), v, 1)
    assert n == pytest.approx(np.linalg.norm(xi))
    return v[1:]


def test_outside_the_boundary_layer_the_law_is_27_with_unit_vector_term():
    for scale in (MU, 3 * MU, 1.0):
        xi = RNG.normal(size=6)
        xi *= scale / np.linalg.norm(xi)
        expected = (K + K0) @ xi + K1 @ xi / np.linalg.norm(xi)
        assert np.allclose(v_perp(xi), expected, rtol=1e-12, atol=1e-15)


def test_inside_the_boundary_layer_k2_is_k1_over_mu_squared():
    xi = RNG.normal(size=6)
    xi *= 0.3 * MU / np.linalg.norm(xi)
    K2 = K1 / MU**2
    expected = (K + K0) @ xi + K2 @ xi * np.linalg.norm(xi)
    assert np.allclose(v_perp(xi), expected, rtol=1e-12, atol=1e-15)


def test_law_is_continuous_at_the_boundary():
    d = RNG.normal(size=6)
    d /= np.linalg.norm(d)
    for eps in (1e-6, 1e-9):
        below = v_perp(d * MU * (1 - eps))
        above = v_perp(d * MU * (1 + eps))
        lipschitz = np.abs(K + K0).sum() + 3 * np.abs(K1).sum() / MU  # bound on |dv/dxi|
        assert np.abs(above - below).max() <= lipschitz * 2 * eps * MU


def test_robust_term_is_bounded_by_k1_far_from_the_path():
    for scale in (1.0, 1e3):
        xi = RNG.normal(size=6) * scale
        extra = v_perp(xi) - (K + K0) @ xi
        assert np.linalg.norm(extra) <= np.linalg.norm(K1, 2) * (1 + 1e-12)


def test_state_feedback_mode_uses_only_k():
    xi = RNG.normal(size=6) * 1e-3
    assert np.allclose(v_perp(xi, robust=False), K @ xi, rtol=1e-13)


def test_gains_layout_keeps_k_k0_k1_row_major():
    g = gains(True)
    assert np.array_equal(g[L.G_K : L.G_K + 18].reshape(3, 6), K)
    assert np.array_equal(g[L.G_K0 : L.G_K0 + 18].reshape(3, 6), K0)
    assert np.array_equal(g[L.G_K1 : L.G_K1 + 18].reshape(3, 6), K1)
    assert g[L.G_MU] == MU and g[L.G_MODE] == L.MODE_ROBUST
