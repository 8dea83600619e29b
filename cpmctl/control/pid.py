"""Baseline: independent-joint PID trajectory tracking with inverse kinematics (paper Sec. V).

  theta(t) advances at theta' = eta_2^2ref / r; here the reference is held as the arc position
  s_ref = r theta, advancing at eta_2^2ref, so that any curve parametrised by arc length fits.
  y_ref  = sigma(s_ref)                                   (17)
  q_ref  = IK(y_ref), closed form, one fixed elbow branch sign(q3) = gains[PG_ELBOW]
  q'_ref = J^-1(q_ref) d sigma/dt,  d sigma/dt = (d sigma / d arc) eta_2^2ref    (docs/model.md#pid-reference)
  u_i    = Kp_i (q_ref,i - q_i) + Kd_i (q'_ref,i - q'_i) + Ki_i integral(q_ref,i - q_i) dt

The integral of each joint is clamped to |Ki_i integral_i| <= integral_limit and frozen while
u_i is clipped in the direction of its error (conditional integration). The same xi / eta
diagnostics as the path follower are computed from the measured q, q', so runs are comparable.
u = 0 is output when the reference is out of reach (F_IK), when J(q_ref) is near singular
(rcond_1 below the floor, F_SINGULAR), when an actuator has lost authority at the measured q
(|dl/dq| below the floor, F_AUTHORITY, as the path follower), when the reference has to start
from the projection pi(h(q)) closer than the centre tolerance to the circle's axis (F_CENTRE),
or on non-finite values.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.control.layout import (
    D_AUTHORITY,
    D_MARGIN,
    D_QREF,
    D_U_RAW,
    D_XI,
    D_XI_NORM,
    F_AUTHORITY,
    F_CENTRE,
    F_IK,
    F_NONFINITE,
    F_SATURATED,
    F_SINGULAR,
    F_ZERO_OUTPUT,
    PG_AUTH_FLOOR,
    PG_CENTRE_TOL,
    PG_ELBOW,
    PG_ILIM,
    PG_KD,
    PG_KI,
    PG_KP,
    PG_MARGIN_FLOOR,
    PG_SPEED_REF,
    PG_VLIM,
    PS_ARC,
    PS_ARC_REF,
    PS_ARC_STARTED,
    PS_INTEGRAL,
    PS_PI_PREV,
    PS_REF_STARTED,
    W_ACT,
    W_DSIG,
    W_INFO,
    W_LU,
    W_PHI,
    W_PIV,
    W_QDREF,
    W_QREF,
    W_RHS,
    W_SIG,
    W_TMP,
    W_X,
)
from cpmctl.control.linalg import lu_factor_k, lu_inverse_k, lu_solve_k, norm1_k, norm2_k
from cpmctl.control.saturation import clamp_integral_k, clip_k
from cpmctl.control.tfl import begin_step_k, finish_k, m4
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.actuators import actuator_maps_k
from cpmctl.model.kinematics import inverse_kinematics_k, output_jacobian_k
from cpmctl.paths.kernels import path_point_k
from cpmctl.paths.layout import INFO_REGULARITY, PATH_OK


@njit(cache=True)
def pid_track_step_k(q, qd, dt, P, path_kind, path_params, gains, state, work, u_out, diag_out):
    """One control cycle of the PID trajectory tracker: (q, q', dt, state) -> (u [V], diag); flags.

    Arrays as :func:`cpmctl.control.tfl.path_follow_step_k`, with gains (PID_GAINS_LEN,) and
    state (PID_STATE_LEN,) of :mod:`cpmctl.control.layout`. dt = 0 evaluates without advancing
    the reference or the integrators. Allocates nothing.
    """
    # measured xi / eta, for comparison with the path follower
    early, status = begin_step_k(q, qd, dt, P, path_kind, path_params, state, PS_ARC_STARTED, PS_ARC, PS_PI_PREV,
                                 work, u_out, diag_out)
    if early:
        return finish_k(early, u_out, diag_out)
    flags = 0
    diag_out[D_XI_NORM] = norm2_k(diag_out[D_XI : D_XI + 6], 6)
    act = work[W_ACT : W_ACT + 9].reshape((3, 3))
    actuator_maps_k(q, P, act[0], act[1], act[2])
    auth = math.inf
    for k in range(3):
        auth = min(auth, abs(act[1, k]))
    diag_out[D_AUTHORITY] = auth
    if auth < gains[PG_AUTH_FLOOR]:  # a joint the law cannot drive: u = 0 (as the path follower)
        return finish_k(flags | F_AUTHORITY, u_out, diag_out)

    # reference: s_ref -> sigma -> q_ref (IK), q'_ref = J^-1 sigma' eta_ref
    if state[PS_REF_STARTED] == 0.0:
        # s_ref starts at the projection pi(h(q)), which is undefined within centre_tolerance of
        # the circle's axis: then u = 0 and the reference waits (PidTracker.start_at presets it)
        if status != PATH_OK or work[W_INFO + INFO_REGULARITY] < gains[PG_CENTRE_TOL]:
            return finish_k(flags | F_CENTRE, u_out, diag_out)
        state[PS_ARC_REF] = work[W_PHI]
        state[PS_REF_STARTED] = 1.0
    sig = work[W_SIG : W_SIG + 4]
    dsig = work[W_DSIG : W_DSIG + 4]
    qref = work[W_QREF : W_QREF + 4]
    qdref = work[W_QDREF : W_QDREF + 4]
    path_point_k(path_kind, path_params, state[PS_ARC_REF], sig, dsig)
    if inverse_kinematics_k(sig, P, gains[PG_ELBOW], qref) != 0:
        return finish_k(flags | F_IK, u_out, diag_out)
    for i in range(4):
        diag_out[D_QREF + i] = qref[i]
    lu = m4(work, W_LU)
    piv = work[W_PIV : W_PIV + 4]
    rhs = work[W_RHS : W_RHS + 4]
    tmp = work[W_TMP : W_TMP + 4]
    output_jacobian_k(qref, P, lu)
    nj = norm1_k(lu, 4)
    margin = 0.0
    if lu_factor_k(lu, piv, 4):
        jinv = m4(work, W_X)
        lu_inverse_k(lu, piv, jinv, rhs, tmp, 4)
        margin = 1.0 / (nj * norm1_k(jinv, 4))
        if not math.isfinite(margin):
            margin = 0.0
    diag_out[D_MARGIN] = margin
    if not (margin >= gains[PG_MARGIN_FLOOR]):
        return finish_k(flags | F_SINGULAR, u_out, diag_out)
    vref = gains[PG_SPEED_REF]
    for i in range(4):
        rhs[i] = dsig[i] * vref  # d sigma / dt
    lu_solve_k(lu, piv, rhs, qdref, 4)

    # independent-joint PID with saturation and conditional integration
    vlim = gains[PG_VLIM]
    ilim = gains[PG_ILIM]
    for i in range(4):
        e = qref[i] - q[i]
        ui = (gains[PG_KP + i] * e + gains[PG_KD + i] * (qdref[i] - qd[i])
              + gains[PG_KI + i] * state[PS_INTEGRAL + i])
        diag_out[D_U_RAW + i] = ui
        if not math.isfinite(ui):
            flags |= F_NONFINITE
            continue
        saturated = ui > vlim or ui < -vlim
        if saturated:
            flags |= F_SATURATED
            ui = clip_k(ui, vlim)
        u_out[i] = ui
        if not (saturated and e * ui > 0.0):
            state[PS_INTEGRAL + i] = clamp_integral_k(state[PS_INTEGRAL + i] + e * dt, gains[PG_KI + i], ilim)
    if not (flags & F_ZERO_OUTPUT):
        state[PS_ARC_REF] += vref * dt
    return finish_k(flags, u_out, diag_out)


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
