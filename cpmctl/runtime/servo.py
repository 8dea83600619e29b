"""The joint-space servo of HOLD and JOG: computed torque on the nominal model (15), to volts.

    e   = q_ref - q,   e' = q'_ref - q'
    a   = kp e + kd e' + ki int(e) dt                   (per joint, kp = w^2, kd = 2 z w)
    tau = M(q) a + C~(q, q') q' + G(q)                   (15)
    u   = A(q)^-1 tau,   clipped to +-voltage_limit      (A is diagonal: A_ii = r_i rho_i K_i l_i')

so each joint behaves, in the model, like e'' + kd e' + kp e + ki int(e) = 0, whatever its
gearing; the integral removes the steady error the model does not explain (friction, mass error).
The integrator is frozen on joints whose volts are clipped in the direction it would deepen.
One jitted call per cycle over preallocated arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cpmctl.config.runtime import HoldConfig
from cpmctl.control.layout import W_A, W_ACT, W_BIAS, W_DD, W_G, W_LU, W_M, W_PIV, W_RHS, W_X, WORK_LEN
from cpmctl.control.linalg import lu_factor_k, lu_solve_k
from cpmctl.control.saturation import clamp_integral_k, clip_k
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.dynamics import combined_model_k

# --- gains H ------------------------------------------------------------------------------------
H_KP = 0  # (4) [1/s^2]
H_KD = 4  # (4) [1/s]
H_KI = 8  # (4) [1/s^3]
H_ILIM = 12  # (4) |ki * integral| <= this [rad/s^2]
H_VLIM = 16  # voltage limit [V]
H_LEN = 17

# --- state: the integral of e dt per joint [rad s] -------------------------------------------------
SERVO_STATE_LEN = 4

# --- work: the same blocks as the path laws' work array, laid out once in cpmctl.control.layout --------
SERVO_WORK_LEN = WORK_LEN

SERVO_SATURATED = 1  # some |u_i| was clipped
SERVO_NONFINITE = 2  # a non-finite value: u = 0


@njit(cache=True)
def joint_servo_k(q, qd, q_ref, qd_ref, dt, P, H, state, work, u_out):
    """One servo cycle: volts u_out (4,) from q, q', q_ref, q'_ref [rad, rad/s]; returns flags."""
    M = work[W_M : W_M + 16].reshape((4, 4))
    bias = work[W_BIAS : W_BIAS + 4]
    A = work[W_A : W_A + 16].reshape((4, 4))
    dD = work[W_DD : W_DD + 64].reshape((4, 4, 4))
    combined_model_k(q, qd, P, M, bias, A, dD, work[W_G : W_G + 4], work[W_ACT : W_ACT + 9].reshape((3, 3)))
    flags = 0
    vlim = H[H_VLIM]
    for i in range(4):
        e = q_ref[i] - q[i]
        ed = qd_ref[i] - qd[i]
        acc = H[H_KP + i] * e + H[H_KD + i] * ed + H[H_KI + i] * state[i]
        u_out[i] = acc  # commanded joint acceleration, turned into volts below
    for i in range(4):
        tau = bias[i]
        for j in range(4):
            tau += M[i, j] * u_out[j]
        work[W_G + i] = tau  # tau of (15), in the (now free) gravity scratch
    for i in range(4):
        u = work[W_G + i] / A[i, i]
        if not math.isfinite(u):
            for k in range(4):
                u_out[k] = 0.0
            return SERVO_NONFINITE
        e = q_ref[i] - q[i]
        clipped = u > vlim or u < -vlim
        if clipped:
            flags |= SERVO_SATURATED
            u = clip_k(u, vlim)
        # conditional integration: not while clipped in the direction e pushes (A_ii > 0)
        if not (clipped and e * u > 0.0) and H[H_KI + i] > 0.0:
            state[i] = clamp_integral_k(state[i] + e * dt, H[H_KI + i], H[H_ILIM + i])
        work[W_G + i] = u
    for i in range(4):
        u_out[i] = work[W_G + i]
    return flags


@njit(cache=True)
def bumpless_integral_k(q, qd, u_last, P, H, state, work):
    """Set the integral so that, at zero error, the servo outputs ``u_last`` (bumpless transfer).

    At e = e' = 0 the servo gives A u = M ki I + C~ q' + G, so I = M^-1 (A u_last - C~ q' - G) / ki,
    clamped to the integral limit. Used when HOLD takes over from the path law, so the joint
    servo starts with the effort that was holding the arm (against friction and model error)."""
    M = work[W_M : W_M + 16].reshape((4, 4))
    bias = work[W_BIAS : W_BIAS + 4]
    A = work[W_A : W_A + 16].reshape((4, 4))
    dD = work[W_DD : W_DD + 64].reshape((4, 4, 4))
    combined_model_k(q, qd, P, M, bias, A, dD, work[W_G : W_G + 4], work[W_ACT : W_ACT + 9].reshape((3, 3)))
    lu = work[W_LU : W_LU + 16].reshape((4, 4))
    piv = work[W_PIV : W_PIV + 4]
    rhs = work[W_RHS : W_RHS + 4]
    acc = work[W_X : W_X + 4]
    for i in range(4):
        rhs[i] = A[i, i] * u_last[i] - bias[i]
        for j in range(4):
            lu[i, j] = M[i, j]
    if not lu_factor_k(lu, piv, 4):
        for i in range(4):
            state[i] = 0.0
        return
    lu_solve_k(lu, piv, rhs, acc, 4)
    for i in range(4):
        ki = H[H_KI + i]
        if ki > 0.0 and math.isfinite(acc[i]):
            state[i] = clamp_integral_k(acc[i] / ki, ki, H[H_ILIM + i])
        else:
            state[i] = 0.0


def pack_servo(cfg: HoldConfig, voltage_limit: float) -> np.ndarray:
    """The gains vector H from the ``hold:`` section."""
    H = np.zeros(H_LEN)
    w = np.asarray(cfg.natural_frequency, dtype=float)
    H[H_KP : H_KP + 4] = w * w
    H[H_KD : H_KD + 4] = 2.0 * cfg.damping_ratio * w
    H[H_KI : H_KI + 4] = w * w * cfg.integral_rate
    H[H_ILIM : H_ILIM + 4] = w * w * cfg.integral_limit
    H[H_VLIM] = voltage_limit
    return H


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
