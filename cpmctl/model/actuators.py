"""Linear-actuator maps of paper (14) and their derivatives.

d_i = l_i(q_i) = sqrt(a^2 + h^2 - 2 a h cos(q_i + beta_i)) - L_i          (14)
l'  = a h sin(q + beta) / (L + d)                             (docs/model.md#actuator-maps)
l'' = (a h cos(q + beta) - l'^2) / (L + d)
l^-1(d) = acos((a^2 + h^2 - (L + d)^2) / (2 a h)) - beta,  on the branch q + beta in (0, pi).

By virtual work the joint torque is tau_i = F_i l_i'(q_i) (the paper's zeta_i drops the a_i:
docs/paper-corrections.md#torque-map).
Kernels only; the range checks of the public API are in :mod:`cpmctl.model.checked`.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.layout import ACT_A, ACT_BETA, ACT_H, ACT_L, N_ACTUATORS, act_index


@njit(cache=True)
def actuator_maps_k(q, P, d, dl, ddl):
    """For actuators 0..2 (joints q[1..3]): d = l(q), dl = l'(q), ddl = l''(q), each (3,)."""
    for i in range(N_ACTUATORS):
        a = P[act_index(i, ACT_A)]
        h = P[act_index(i, ACT_H)]
        th = q[i + 1] + P[act_index(i, ACT_BETA)]
        length = math.sqrt(a * a + h * h - 2.0 * a * h * math.cos(th))  # L + d, pin to pin
        d[i] = length - P[act_index(i, ACT_L)]
        g = a * h * math.sin(th) / length
        dl[i] = g
        ddl[i] = (a * h * math.cos(th) - g * g) / length


@njit(cache=True)
def joint_angles_from_extension_k(d, P, q_out):
    """q_out[i] = l_i^-1(d[i]) for actuators 0..2 (joints 2..4). No range checks here."""
    for i in range(N_ACTUATORS):
        a = P[act_index(i, ACT_A)]
        h = P[act_index(i, ACT_H)]
        length = P[act_index(i, ACT_L)] + d[i]
        c = (a * a + h * h - length * length) / (2.0 * a * h)
        if c > 1.0:
            c = 1.0
        elif c < -1.0:
            c = -1.0
        q_out[i] = math.acos(c) - P[act_index(i, ACT_BETA)]


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
