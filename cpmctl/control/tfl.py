"""TFL inner loop (paper Sec. IV-A) and the per-cycle path-following kernel.

With the virtual output phi(q) = col(pi o h, s o h) (7), phi = [pi, s1, s2, s3]:

  J_phi      = (d phi/d y) J_h                                   (chain rule)
  dJ_phi q'  = (d phi/d y) (J_h' q') + (y'^T Hess(phi_k) y')_k,    y' = J_h q'
  alpha      = J_phi M^-1 (-C~ q' - G) + dJ_phi q'               (22), docs/model.md#lie-derivatives
  beta       = J_phi M^-1 A
  u          = beta^-1 (-alpha + v),   v = [v_par, v_perp]        (22)

so that in the model, phi'' = alpha + beta u = v (23). The coordinates (20) are
eta = [pi (unwrapped), L_f pi] and xi = [s1, L_f s1, s2, L_f s2, s3, L_f s3], L_f phi = J_phi q'.
All derivatives are analytic; nothing here differentiates numerically.

Singularities: the margin is the reciprocal 1-norm condition number of beta,
rcond_1 = 1 / (||beta||_1 ||beta^-1||_1) (0 when beta is singular to working precision). It drops
at the circle's axis (pi's gradient grows as r / rho_c), at the elbow singularity (J_h singular) and
when an actuator loses authority (dl/dq -> 0 makes a column of A vanish). The latter two and the
axis are also flagged directly. Whenever the margin is below the floor, a flag is raised or a value
is not finite, the kernel outputs u = 0, freezes the integrator and reports it. Volts are always
finite and clipped to the limit.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.control.layout import (
    D_AUTHORITY,
    D_DISTANCE,
    D_ETA,
    D_FLAGS,
    D_MARGIN,
    D_RHO_C,
    D_SATURATED,
    D_SINGULAR,
    D_U_RAW,
    D_V,
    D_XI,
    D_XI_NORM,
    DIAG_LEN,
    F_AUTHORITY,
    F_CENTRE,
    F_NONFINITE,
    F_PATH,
    F_SATURATED,
    F_SINGULAR,
    F_ZERO_OUTPUT,
    G_AUTH_FLOOR,
    G_CENTRE_TOL,
    G_MARGIN_FLOOR,
    G_SCREW_DIR,
    G_SCREW_LOWER,
    G_SCREW_ON,
    G_SCREW_RAISE,
    G_SCREW_VSCALE,
    G_SPEED_REF,
    G_VLIM,
    S_ARC,
    S_PI_PREV,
    S_STARTED,
    SCREW_DIR_BLENDED,
    W_A,
    W_ACT,
    W_ALPHA,
    W_BETA,
    W_BIAS,
    W_BINV,
    W_DD,
    W_DJPHI,
    W_G,
    W_GRAD,
    W_HPHI,
    W_INFO,
    W_JH,
    W_JHDQ,
    W_JPHI,
    W_LU,
    W_M,
    W_PHI,
    W_PIV,
    W_RHS,
    W_TMP,
    W_V,
    W_W,
    W_X,
    W_Y,
    W_YD,
)
from cpmctl.control.linalg import copy_matrix_k, lu_factor_k, lu_inverse_k, lu_solve_k, norm1_k
from cpmctl.control.outer import integrate_tangential_k, speed_error_k, tangential_pi_k, transversal_k
from cpmctl.control.saturation import clip_k
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.dynamics import combined_model_k
from cpmctl.model.kinematics import output_jacobian_dot_qd_k, output_jacobian_k, wrist_output_k
from cpmctl.model.power_screw import add_screw_friction_blended_k, add_screw_friction_k
from cpmctl.paths.kernels import path_eval_k
from cpmctl.paths.layout import INFO_DISTANCE, INFO_PERIOD, INFO_REGULARITY, PATH_OK, PATH_UNKNOWN_KIND


@njit(cache=True)
def m4(work, off):
    """A (4,4) view of work[off:off+16]."""
    return work[off : off + 16].reshape((4, 4))


@njit(cache=True)
def virtual_output_k(q, qd, P, kind, pp, work):
    """y, y', J_h, J_h' q', phi, d phi/dy, Hessian term, path info, J_phi, dJ_phi q' into work.

    Returns the path kernel's status.
    """
    y = work[W_Y : W_Y + 4]
    yd = work[W_YD : W_YD + 4]
    jh = m4(work, W_JH)
    jhdq = work[W_JHDQ : W_JHDQ + 4]
    grad = m4(work, W_GRAD)
    hphi = work[W_HPHI : W_HPHI + 4]
    jphi = m4(work, W_JPHI)
    djphi = work[W_DJPHI : W_DJPHI + 4]
    wrist_output_k(q, P, y)
    output_jacobian_k(q, P, jh)
    output_jacobian_dot_qd_k(q, qd, P, jhdq)
    for i in range(4):
        s = 0.0
        for j in range(4):
            s += jh[i, j] * qd[j]
        yd[i] = s
    status = path_eval_k(kind, pp, y, yd, work[W_PHI : W_PHI + 4], grad, hphi, work[W_INFO : W_INFO + 4])
    for i in range(4):
        s = hphi[i]
        for k in range(4):
            s += grad[i, k] * jhdq[k]
        djphi[i] = s  # dJ_phi/dt q' = grad (J_h' q') + y'^T Hess(phi_i) y'
        for j in range(4):
            t = 0.0
            for k in range(4):
                t += grad[i, k] * jh[k, j]
            jphi[i, j] = t  # J_phi = grad J_h
    return status


@njit(cache=True)
def transversal_states_k(work, xi):
    """xi (6,) of (20) from work (after virtual_output_k); returns the arc speed eta_2^2 = L_f pi."""
    phi = work[W_PHI : W_PHI + 4]
    grad = m4(work, W_GRAD)
    yd = work[W_YD : W_YD + 4]
    rates0 = 0.0
    for i in range(4):
        rate = 0.0
        for k in range(4):
            rate += grad[i, k] * yd[k]  # L_f phi_i = J_phi q' = grad y'
        if i == 0:
            rates0 = rate
        else:
            xi[2 * (i - 1)] = phi[i]
            xi[2 * (i - 1) + 1] = rate
    return rates0


@njit(cache=True)
def unwrap_arc_k(pi_raw, period, state, started_idx, arc_idx, prev_idx):
    """Accumulate increments of pi (wrapped to half a period) into a continuous arc position."""
    if state[started_idx] == 0.0:
        state[arc_idx] = pi_raw
        state[started_idx] = 1.0
    else:
        d = pi_raw - state[prev_idx]
        if period > 0.0:
            d -= period * math.floor(d / period + 0.5)
        state[arc_idx] += d
    state[prev_idx] = pi_raw


@njit(cache=True)
def decoupling_k(q, qd, P, gains, work):
    """M, C~q'+G, A of (15) and alpha, beta, beta^-1 of (22) into work; returns rcond_1(beta).
    With gains[G_SCREW_ON], C~q'+G also carries the drives' thread friction tau_f (power_screw).

    Leaves the LU factors of beta in work[W_LU], work[W_PIV]. Returns 0.0 when M or beta is
    singular to working precision.
    """
    M = m4(work, W_M)
    bias = work[W_BIAS : W_BIAS + 4]
    A = m4(work, W_A)
    act = work[W_ACT : W_ACT + 9].reshape((3, 3))
    combined_model_k(q, qd, P, M, bias, A, work[W_DD : W_DD + 64].reshape((4, 4, 4)), work[W_G : W_G + 4], act)
    lu = m4(work, W_LU)
    piv = work[W_PIV : W_PIV + 4]
    rhs = work[W_RHS : W_RHS + 4]
    tmp = work[W_TMP : W_TMP + 4]
    if gains[G_SCREW_ON] != 0.0:  # load L = G(q), left in work[W_G] by combined_model_k
        rf = gains[G_SCREW_RAISE : G_SCREW_RAISE + 4]
        lf = gains[G_SCREW_LOWER : G_SCREW_LOWER + 4]
        if gains[G_SCREW_DIR] == SCREW_DIR_BLENDED:
            # commanded q'_c = J_phi^-1 e_1 eta_2^2ref (the motion on the path at the reference
            # speed, (20)); 0 where J_phi is singular, which leaves the measured direction
            qc = work[W_W : W_W + 4]  # W_W is free until w = M^-1 (-bias) below
            copy_matrix_k(m4(work, W_JPHI), lu, 4)
            for i in range(4):
                rhs[i] = 0.0
                qc[i] = 0.0
            rhs[0] = gains[G_SPEED_REF]
            if lu_factor_k(lu, piv, 4):
                lu_solve_k(lu, piv, rhs, qc, 4)
            if not all_finite_k(qc, 4):
                for i in range(4):
                    qc[i] = 0.0
            add_screw_friction_blended_k(qd, qc, work[W_G : W_G + 4], rf, lf, gains[G_SCREW_VSCALE], bias)
        else:
            add_screw_friction_k(qd, work[W_G : W_G + 4], rf, lf, gains[G_SCREW_VSCALE], bias)
    X = m4(work, W_X)
    w = work[W_W : W_W + 4]
    copy_matrix_k(M, lu, 4)
    if not lu_factor_k(lu, piv, 4):
        return 0.0
    for j in range(4):  # X = M^-1 A, column by column
        for i in range(4):
            rhs[i] = A[i, j]
        lu_solve_k(lu, piv, rhs, tmp, 4)
        for i in range(4):
            X[i, j] = tmp[i]
    for i in range(4):
        rhs[i] = -bias[i]
    lu_solve_k(lu, piv, rhs, w, 4)  # w = M^-1 (-C~ q' - G) = f_v
    jphi = m4(work, W_JPHI)
    djphi = work[W_DJPHI : W_DJPHI + 4]
    beta = m4(work, W_BETA)
    alpha = work[W_ALPHA : W_ALPHA + 4]
    for i in range(4):
        s = djphi[i]
        for k in range(4):
            s += jphi[i, k] * w[k]
        alpha[i] = s  # alpha = J_phi f_v + dJ_phi q'
        for j in range(4):
            t = 0.0
            for k in range(4):
                t += jphi[i, k] * X[k, j]
            beta[i, j] = t  # beta = J_phi M^-1 A
    nb = norm1_k(beta, 4)
    copy_matrix_k(beta, lu, 4)
    if not lu_factor_k(lu, piv, 4):
        return 0.0
    binv = m4(work, W_BINV)
    lu_inverse_k(lu, piv, binv, rhs, tmp, 4)
    rc = 1.0 / (nb * norm1_k(binv, 4))
    if not math.isfinite(rc):
        return 0.0
    return rc


@njit(cache=True)
def all_finite_k(a, n):
    for i in range(n):
        if not math.isfinite(a[i]):
            return False
    return True


@njit(cache=True)
def finish_k(flags, u_out, diag):
    """Zero the output when a zero-output flag is set; sanitise the diagnostics; return flags."""
    if flags & F_ZERO_OUTPUT:
        for i in range(4):
            u_out[i] = 0.0
        diag[D_SINGULAR] = 1.0
    for i in range(DIAG_LEN):
        if not math.isfinite(diag[i]):
            diag[i] = 0.0
    diag[D_SATURATED] = 1.0 if flags & F_SATURATED else 0.0
    diag[D_FLAGS] = flags
    return flags


@njit(cache=True)
def begin_step_k(q, qd, dt, P, path_kind, path_params, state, i_started, i_arc, i_prev, work, u_out, diag_out):
    """The opening every step kernel shares: zero u and diag, refuse non-finite input, evaluate
    the virtual output (xi (20) into diag D_XI, eta_2^2 = L_f pi into D_ETA + 1), unwrap the arc
    eta_1 in state[i_arc] (i_started, i_prev: its bookkeeping), and report the distance and
    regularity of the projection. Returns (flags to finish with at once, or 0; path status)."""
    for i in range(DIAG_LEN):
        diag_out[i] = 0.0
    for i in range(4):
        u_out[i] = 0.0
    if not (all_finite_k(q, 4) and all_finite_k(qd, 4) and math.isfinite(dt)):
        return F_NONFINITE, PATH_UNKNOWN_KIND
    status = virtual_output_k(q, qd, P, path_kind, path_params, work)
    if status == PATH_UNKNOWN_KIND:
        return F_PATH, status
    speed = transversal_states_k(work, diag_out[D_XI : D_XI + 6])  # eta_2^2 = L_f pi
    info = work[W_INFO : W_INFO + 4]
    if status == PATH_OK:
        unwrap_arc_k(work[W_PHI], info[INFO_PERIOD], state, i_started, i_arc, i_prev)
    diag_out[D_ETA] = state[i_arc]
    diag_out[D_ETA + 1] = speed
    diag_out[D_DISTANCE] = info[INFO_DISTANCE]
    diag_out[D_RHO_C] = info[INFO_REGULARITY]
    return 0, status


@njit(cache=True)
def path_follow_step_k(q, qd, dt, P, path_kind, path_params, gains, state, work, u_out, diag_out):
    """One control cycle of the TFL path follower: (q, q', dt, state) -> (u [V], diag); returns flags.

    q, qd (4,) [rad, rad/s]; dt [s] (0 evaluates without advancing the integrator); P the model
    (:mod:`cpmctl.model.layout`); path_kind, path_params (:mod:`cpmctl.paths.layout`); gains
    (TFL_GAINS_LEN,), state (TFL_STATE_LEN,), work (WORK_LEN,), u_out (4,), diag_out (DIAG_LEN,)
    as laid out in :mod:`cpmctl.control.layout`. Allocates nothing.
    """
    early, status = begin_step_k(q, qd, dt, P, path_kind, path_params, state, S_STARTED, S_ARC, S_PI_PREV,
                                 work, u_out, diag_out)
    if early:
        return finish_k(early, u_out, diag_out)
    flags = 0
    xi = diag_out[D_XI : D_XI + 6]
    speed = diag_out[D_ETA + 1]  # eta_2^2
    info = work[W_INFO : W_INFO + 4]
    if status != PATH_OK or info[INFO_REGULARITY] < gains[G_CENTRE_TOL]:
        flags |= F_CENTRE

    margin = decoupling_k(q, qd, P, gains, work)
    diag_out[D_MARGIN] = margin
    auth = math.inf
    for k in range(3):
        a = abs(work[W_ACT + 3 + k])  # |dl_k/dq|
        if a < auth:
            auth = a
    diag_out[D_AUTHORITY] = auth
    if auth < gains[G_AUTH_FLOOR]:
        flags |= F_AUTHORITY
    if not (margin >= gains[G_MARGIN_FLOOR]):
        flags |= F_SINGULAR

    # outer loops: v = [v_par (24), v_perp (K xi or (27))]
    v = work[W_V : W_V + 4]
    v[0] = tangential_pi_k(speed, state, gains)
    diag_out[D_XI_NORM] = transversal_k(xi, gains, v, 1)
    for i in range(4):
        diag_out[D_V + i] = v[i]
    if not (all_finite_k(v, 4) and all_finite_k(work[W_ALPHA : W_ALPHA + 4], 4)):
        flags |= F_NONFINITE
    if flags & F_ZERO_OUTPUT:
        return finish_k(flags, u_out, diag_out)

    # inner loop (22): u = beta^-1 (v - alpha)
    rhs = work[W_RHS : W_RHS + 4]
    alpha = work[W_ALPHA : W_ALPHA + 4]
    for i in range(4):
        rhs[i] = v[i] - alpha[i]
    lu_solve_k(m4(work, W_LU), work[W_PIV : W_PIV + 4], rhs, u_out, 4)
    if not all_finite_k(u_out, 4):
        return finish_k(flags | F_NONFINITE, u_out, diag_out)

    # saturation, and anti-windup: do not integrate when that would push a clipped u_i further
    vlim = gains[G_VLIM]
    err = speed_error_k(speed, gains)
    binv = m4(work, W_BINV)
    deepens = False
    for i in range(4):
        ui = u_out[i]
        diag_out[D_U_RAW + i] = ui
        if ui > vlim or ui < -vlim:
            flags |= F_SATURATED
            # d u_i / d integral = beta^-1[i, 0] Ki (Ki >= 0): same sign as ui deepens saturation
            if ui * binv[i, 0] * err > 0.0:
                deepens = True
            u_out[i] = clip_k(ui, vlim)
    if not deepens:
        integrate_tangential_k(state, gains, err, dt)
    return finish_k(flags, u_out, diag_out)


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
