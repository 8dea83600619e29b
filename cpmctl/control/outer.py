"""Outer loops on the linearised coordinates (23): tangential PI (24) and transversal feedback.

* Tangential (24): v_par = Kp (eta_2^2ref - eta_2^2) + Ki * integral(eta_2^2ref - eta_2^2) dt, with
  the integral clamped to |Ki * integral| <= integral_limit and frozen (conditional integration)
  while the voltage saturates in the direction that more integration would deepen.
* Transversal: state feedback v_perp = K xi, or the robust Lyapunov redesign (27)
      v_perp = (K + K0) xi + K1 xi / ||xi||          for ||xi|| >= mu
      v_perp = (K + K0) xi + K2 ||xi|| xi            for ||xi|| <  mu,   K2 = K1 / mu^2,
  with K, K0, K1 in R^{3x6} (docs/paper-corrections.md#dimensions-of-27). K2 = K1 / mu^2 by construction, so the law
  is continuous at ||xi|| = mu (both branches give K1 xi / mu there).
"""

from __future__ import annotations

from numba import njit

from cpmctl.control.layout import (
    G_ILIM_T,
    G_K,
    G_K0,
    G_K1,
    G_KI_T,
    G_KP_T,
    G_MODE,
    G_MU,
    G_SPEED_REF,
    MODE_ROBUST,
    S_INTEGRAL,
)
from cpmctl.control.linalg import norm2_k
from cpmctl.control.saturation import clamp_integral_k
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout


@njit(cache=True)
def speed_error_k(speed, gains):
    """eta_2^2ref - eta_2^2 [m/s]."""
    return gains[G_SPEED_REF] - speed


@njit(cache=True)
def tangential_pi_k(speed, state, gains):
    """v_par of (24) [m/s^2] from the arc speed eta_2^2 [m/s] and the stored integral."""
    return gains[G_KP_T] * speed_error_k(speed, gains) + gains[G_KI_T] * state[S_INTEGRAL]


@njit(cache=True)
def integrate_tangential_k(state, gains, err, dt):
    """integral += err dt, clamped to |Ki * integral| <= integral_limit."""
    state[S_INTEGRAL] = clamp_integral_k(state[S_INTEGRAL] + err * dt, gains[G_KI_T], gains[G_ILIM_T])


@njit(cache=True)
def transversal_k(xi, gains, v, off):
    """v[off:off+3] = v_perp (state feedback or (27), by gains[G_MODE]); returns ||xi||."""
    n = norm2_k(xi, 6)
    robust = gains[G_MODE] == MODE_ROBUST
    mu = gains[G_MU]
    for r in range(3):
        acc = 0.0
        for c in range(6):
            acc += gains[G_K + 6 * r + c] * xi[c]
        if robust:
            k1xi = 0.0
            for c in range(6):
                acc += gains[G_K0 + 6 * r + c] * xi[c]
                k1xi += gains[G_K1 + 6 * r + c] * xi[c]
            if n >= mu:
                acc += k1xi / n  # K1 xi / ||xi||
            else:
                acc += k1xi * n / (mu * mu)  # K2 ||xi|| xi with K2 = K1 / mu^2
        v[off + r] = acc
    return n


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
