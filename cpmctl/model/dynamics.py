"""Combined manipulator + motor model, paper (15), derived correctly (docs/model.md#combined-model):

    M(q) q'' + C~(q, q') q' + G(q) = A(q) u

from the rigid-body (12) D q'' + C q' + G = tau and the motor equations (13) with
d_i = l_i(q_i), d_i' = l_i' q_i', d_i'' = l_i' q_i'' + l_i'' q_i'^2, tau_i = F_i l_i':

  waist (worm ratio r_1):  M_11 += r_1^2 J_m1,   C~ q' gains r_1^2 B_1 q_1',   A_11 = r_1 K_1
  joints i = 2..4:         M_ii += r_i rho_i J_mi l_i'^2
                           C~ q' gains r_i rho_i l_i' (J_mi l_i'' q_i' + B_i l_i') q_i'
                           A_ii  = r_i rho_i K_i l_i'

C q' comes from the Christoffel symbols of D (:func:`cpmctl.model.rigid_body.rb_coriolis`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.actuators import actuator_maps_k
from cpmctl.model.layout import MOT_B, MOT_JM, MOT_K, MOT_R, MOT_RHO, N_ACTUATORS, mot_index
from cpmctl.model.rigid_body import rb_coriolis, rb_gravity, rb_mass_matrix_and_partials


def make_scratch():
    """Preallocated work arrays for :func:`combined_model_k`: (dD (4,4,4), g (4,), act (3,3))."""
    return np.zeros((4, 4, 4)), np.zeros(4), np.zeros((3, 3))


@njit(cache=True)
def add_motor_terms_k(q, qd, P, act, M, bias, A):
    """Add the motor/lead-screw terms of (13)-(15) to M and bias = C~ q' + G; write A (diagonal).

    ``act`` (3,3) holds rows l(q), l'(q), l''(q) of the three actuators (from actuator_maps_k).
    """
    for i in range(4):
        for j in range(4):
            A[i, j] = 0.0
    r1 = P[mot_index(0, MOT_R)]
    M[0, 0] += r1 * r1 * P[mot_index(0, MOT_JM)]
    bias[0] += r1 * r1 * P[mot_index(0, MOT_B)] * qd[0]
    A[0, 0] = r1 * P[mot_index(0, MOT_K)]
    for k in range(N_ACTUATORS):
        j = k + 1
        rr = P[mot_index(j, MOT_R)] * P[mot_index(j, MOT_RHO)]
        jm = P[mot_index(j, MOT_JM)]
        dl = act[1, k]
        ddl = act[2, k]
        M[j, j] += rr * jm * dl * dl
        bias[j] += rr * dl * (jm * ddl * qd[j] + P[mot_index(j, MOT_B)] * dl) * qd[j]
        A[j, j] = rr * P[mot_index(j, MOT_K)] * dl


@njit(cache=True)
def combined_model_k(q, qd, P, M, bias, A, dD, g, act):
    """M (4,4), bias = C~(q,q') q' + G(q) (4,), A (4,4) of (15). dD, g, act: scratch arrays."""
    rb_mass_matrix_and_partials(q, P, M, dD)
    rb_coriolis(q, qd, dD, bias)
    rb_gravity(q, P, g)
    for i in range(4):
        bias[i] += g[i]
    actuator_maps_k(q, P, act[0], act[1], act[2])
    add_motor_terms_k(q, qd, P, act, M, bias, A)


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
