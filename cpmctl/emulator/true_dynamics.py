"""The true plant's equations of motion and its fixed-step RK4 integrator (numba kernels).

    M_true(q) q'' + C~_true(q, q') q' + G_true(q) = A(q) sat(u) + tau_friction + tau_end_stops

* Rigid body (11)-(12) with the TRUE inertial parameters pi(q) = pi_links + pi_act(q): the
  actuators' centre of mass and inertia follow the extension d_j (Sec. III; the nominal model
  averages them). D and P are linear in pi, so with ``dpi_j = d pi_act / d q_j``
  (:mod:`cpmctl.emulator.actuator_motion`):
      D_true(q)            = D(q, pi(q))
      dD_true/dq_j         = dD/dq_j(q, pi) + D(q, dpi_j)      (total derivative)
      G_true_j = dV_true/dq_j = G_j(q, pi) + V(q, dpi_j)
  and C_true q' is the Christoffel contraction of dD_true, so the plant conserves
  1/2 q'^T M q' + V exactly (up to the integrator) with input, damping and friction off.
  (The actuator bodies' kinetic energy of motion relative to their parent frame is not
  modelled: it is about 0.2 % of M_jj, which the reflected rotor inertia dominates.)
* Motor and lead screw, (13) -> (15), with the TRUE J_m, B, K, r, rho
  (:func:`cpmctl.model.dynamics.add_motor_terms_k`).
* Friction and end stops: :mod:`cpmctl.emulator.friction`. Voltage clipped at the limit.
* The self-locking screws and worm gear: :mod:`cpmctl.emulator.self_lock`, a friction element
  whose capacity follows the rigid-body load C~_rb q' + G of each joint (motor terms excluded).

One call of :func:`advance_k` integrates one whole control period (all substeps); nothing
allocates. State x = [q (4) rad, q' (4) rad/s], plus the drives' friction anchors (4,) [rad],
which slide after each RK4 step (the plastic part of the elasto-plastic lock, fixed within it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cpmctl.control.linalg import lu_factor_k, lu_solve_k
from cpmctl.emulator import plant_layout as X
from cpmctl.emulator.actuator_motion import add_actuator_pi_and_partial_k
from cpmctl.emulator.amplifier import clip_voltages_k
from cpmctl.emulator.friction import end_stop_energy_k, end_stop_torque_k, joint_friction_k
from cpmctl.emulator.self_lock import add_lock_torque_k, lock_spring_energy_k, slide_anchors_k
from cpmctl.model import layout as L
from cpmctl.model._generated_rigid_body import (
    rb_gravity_pi,
    rb_mass_matrix_and_partials_pi,
    rb_mass_matrix_pi,
    rb_potential_pi,
)
from cpmctl.model.actuators import actuator_maps_k
from cpmctl.model.dynamics import add_motor_terms_k
from cpmctl.model.rigid_body import rb_coriolis
from cpmctl.model.robot_model import ACTUATOR_PARENT_LINK

_GEO0 = L.D1
_GEO1 = L.D1 + 4
_PI0 = L.PI0
_PI_LEN = L.PI_LEN
_PER = L.PI_PER_LINK
_PARENT = ACTUATOR_PARENT_LINK
_IYY = 7  # index of Iyy in a body's pi (cpmctl.model.layout)
_WAIST_RATIO = L.mot_index(0, L.MOT_R)


def make_work(P: np.ndarray) -> tuple:
    """Preallocated scratch arrays for :func:`advance_k` and :func:`terms_k` (one set per plant
    and P). Kernels unpack the tuple once and pass its arrays on one by one: handing a tuple of
    arrays to another jitted function costs a reference-count update per member and call."""
    return (
        P[_PI0 : _PI0 + _PI_LEN].copy(),  # 0 pi: true inertial parameters at q
        np.zeros((3, _PI_LEN)),  # 1 dpi[j]: d pi / d q_(j+1)
        np.zeros((4, 4)),  # 2 D(q, dpi_j), scratch
        np.zeros((4, 4, 4)),  # 3 dD_true[k, i, j] = dD_ij/dq_k
        np.zeros(4),  # 4 G_true
        np.zeros((3, 3)),  # 5 actuator maps l, l', l''
        np.zeros((4, 4)),  # 6 M
        np.zeros(4),  # 7 bias = C~ q' + G
        np.zeros((4, 4)),  # 8 A
        np.zeros(4),  # 9 generalised force
        np.zeros(4),  # 10 pivots
        np.zeros((5, X.STATE_LEN)),  # 11 RK4 stages k1..k4 and the stage state
        np.zeros(4),  # 12 saturated voltage
        np.zeros(8),  # 13 q, q' of the stage being evaluated
        np.zeros(4),  # 14 what the encoders see at the end: r_1 q_1 [rad], d_2..d_4 [m]
        np.zeros(4),  # 15 rigid-body load C~_rb q' + G of each joint (the lock's normal load)
        np.zeros((2, 4)),  # 16 the lock's joint-space stiffness and damping
    )


@njit(cache=True)
def _true_inertial_params(q, P, Xp, pi, dpi):
    """pi = pi(q) and dpi = d pi / dq. Returns False (pi left as P's, averaged actuators) when the
    actuators are averaged into P. Only the actuators' parent-link blocks are rewritten:
    make_work initialises pi from P and dpi to zero outside those blocks."""
    if Xp[X.VARYING] == 0.0:
        return False
    for j in range(3):
        base = _PER * _PARENT[j]
        for k in range(_PER):
            pi[base + k] = P[_PI0 + base + k]
        add_actuator_pi_and_partial_k(
            j, q[j + 1], P, Xp[X.HOUSING_ANGLE + j], Xp[X.HOUSING_X + j], Xp[X.HOUSING_Y + j],
            Xp[X.M_HOUSING + j], Xp[X.M_ROD + j], pi[base : base + _PER], dpi[j, base : base + _PER],
        )
    return True


@njit(cache=True)
def _add_actuator_motion_terms(q, geo, g, dpi, Dk, dD, G):
    """dD[j+1] += D(q, dpi_j) and G[j+1] += V(q, dpi_j): the total derivatives through pi_act(q).

    The turret (link 1) turns only about the waist axis, its DH y axis, so its parameters enter
    D only as D_11 += Iyy (tests/emulator/test_plant_dynamics.py checks this against the generated
    kernel); the shoulder actuator, booked to the turret, needs no full D evaluation.
    """
    for j in range(3):
        if _PARENT[j] == 0:
            dD[j + 1, 0, 0] += dpi[j, _IYY]
        else:
            rb_mass_matrix_pi(q, geo, dpi[j], Dk)
            for a in range(4):
                for b in range(4):
                    dD[j + 1, a, b] += Dk[a, b]
        G[j + 1] += rb_potential_pi(q, geo, dpi[j], g)


@njit(cache=True)
def true_terms_k(q, qd, P, Xp, pi, dpi, Dk, dD, G, act, M, bias, A, load):
    """M, bias = C~_true q' + G_true, A and the actuator maps act (rows l, l', l'') at (q, q');
    load = the rigid-body part of bias (C_rb q' + G, before the motor terms)."""
    geo = P[_GEO0:_GEO1]
    g = P[L.GRAVITY]
    varying = _true_inertial_params(q, P, Xp, pi, dpi)
    rb_mass_matrix_and_partials_pi(q, geo, pi, M, dD)
    rb_gravity_pi(q, geo, pi, g, G)
    if varying:
        _add_actuator_motion_terms(q, geo, g, dpi, Dk, dD, G)
    rb_coriolis(q, qd, dD, bias)
    for i in range(4):
        bias[i] += G[i]
        load[i] = bias[i]
    actuator_maps_k(q, P, act[0], act[1], act[2])
    add_motor_terms_k(q, qd, P, act, M, bias, A)


@njit(cache=True)
def terms_k(q, qd, P, Xp, w):
    """:func:`true_terms_k` with the scratch tuple; results in w[6] (M), w[7] (bias), w[8] (A)."""
    true_terms_k(q, qd, P, Xp, w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[15])


@njit(cache=True)
def saturate_k(u, Xp, out):
    """out = u clipped to +-voltage limit; returns a bit mask of the clipped axes."""
    return clip_voltages_k(u, Xp[X.VOLTAGE_LIMIT], out)


@njit(cache=True)
def state_derivative_k(x, anchor, usat, P, Xp, qq, pi, dpi, Dk, dD, G, act, M, bias, A, tau, piv, load, gains,
                       xdot):
    """xdot = [q', q''] with q'' from M q'' = A u + tau_f + tau_stop + tau_lock - bias. qq: (8,) scratch."""
    for i in range(8):
        qq[i] = x[i]
    q = qq[0:4]
    qd = qq[4:8]
    true_terms_k(q, qd, P, Xp, pi, dpi, Dk, dD, G, act, M, bias, A, load)
    joint_friction_k(qd, Xp, tau)
    end_stop_torque_k(qd, P, Xp, act, tau)
    add_lock_torque_k(q, qd, load, act[1], anchor, Xp, gains, tau)
    for i in range(4):
        tau[i] += A[i, i] * usat[i] - bias[i]
    lu_factor_k(M, piv, 4)
    lu_solve_k(M, piv, tau, xdot[4:8], 4)
    for i in range(4):
        xdot[i] = qd[i]


@njit(cache=True)
def advance_k(x, anchor, u, P, Xp, n_sub, h, w):
    """Integrate x over n_sub RK4 steps of h [s] with constant voltage u (clipped); the lock's
    anchors (4,) slide after each step. Returns the clip mask (bit i: axis i was limited); w[14]
    gets the encoders' view of the final state."""
    pi, dpi, Dk, dD, G, act, M, bias, A, tau, piv, st, usat, qq, meas, load, gains = (
        w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9], w[10], w[11], w[12], w[13], w[14], w[15],
        w[16])
    mask = saturate_k(u, Xp, usat)
    k1 = st[0]
    k2 = st[1]
    k3 = st[2]
    k4 = st[3]
    xs = st[4]
    n = X.STATE_LEN
    for _ in range(n_sub):
        state_derivative_k(x, anchor, usat, P, Xp, qq, pi, dpi, Dk, dD, G, act, M, bias, A, tau, piv, load,
                           gains, k1)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k1[i]
        state_derivative_k(xs, anchor, usat, P, Xp, qq, pi, dpi, Dk, dD, G, act, M, bias, A, tau, piv, load,
                           gains, k2)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k2[i]
        state_derivative_k(xs, anchor, usat, P, Xp, qq, pi, dpi, Dk, dD, G, act, M, bias, A, tau, piv, load,
                           gains, k3)
        for i in range(n):
            xs[i] = x[i] + h * k3[i]
        state_derivative_k(xs, anchor, usat, P, Xp, qq, pi, dpi, Dk, dD, G, act, M, bias, A, tau, piv, load,
                           gains, k4)
        for i in range(n):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        slide_anchors_k(x, load, anchor, Xp, gains)  # load, gains: of the k4 stage, near the step's end
    encoder_view_k(x, P, act, meas)
    return mask


@njit(cache=True)
def encoder_view_k(x, P, act, meas):
    """meas = [r_1 q_1, d_2, d_3, d_4]: the waist motor-shaft angle and the extensions (14)."""
    actuator_maps_k(x[0:4], P, act[0], act[1], act[2])
    meas[0] = P[_WAIST_RATIO] * x[0]
    for i in range(3):
        meas[i + 1] = act[0, i]


@njit(cache=True)
def total_energy_k(x, anchor, P, Xp, w):
    """1/2 q'^T M_true q' + V_true(q) + end-stop and lock spring energy [J] (rotor kinetic energy is
    in M)."""
    q = x[0:4]
    qd = x[4:8]
    terms_k(q, qd, P, Xp, w)
    M = w[6]
    kin = 0.0
    for i in range(4):
        for j in range(4):
            kin += 0.5 * qd[i] * M[i, j] * qd[j]
    pot = rb_potential_pi(q, P[_GEO0:_GEO1], w[0], P[L.GRAVITY])
    return kin + pot + end_stop_energy_k(P, Xp, w[5]) + lock_spring_energy_k(q, anchor, w[5][1], Xp, w[16])


_LAYOUT = X.LAYOUT


@njit(cache=True)
def layout_seen_k():
    """The parameter layout this module's cached kernels were compiled with."""
    return _LAYOUT
