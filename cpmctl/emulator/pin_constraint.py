"""The closed actuator loops of the pinocchio tree: phi_j and s_j as functions of q (numba kernels).

Actuator j drives joint q_(j+1). In its parent's DH frame (z = 0 plane) the housing pivot is
P_h = h (cos, sin)(housing_angle) and the rod-end pin, fixed on the driven link, is
P_a = a (cos, sin)(theta), theta = q_(j+1) + beta + housing_angle. With the complex number
w = P_a - P_h = rho e^(i phi) (rho = L + d, the pin-to-pin length of (14)):

    log w = ln rho + i phi,   (log w)' = z = w'/w,   (log w)'' = w''/w - z^2,   ' = d/dq_(j+1)
    w' = i a e^(i theta),     w'' = -a e^(i theta)
    phi' = Im z,   phi'' = Im(w''/w - z^2),   rho' = rho Re z,   rho'' = rho (Re(w''/w - z^2) + (Re z)^2)

Derived here afresh (not taken from :mod:`cpmctl.model.actuators`). The tree's velocities are
Q' = G(q) q' (rows q_i: identity; rows phi_j, s_j: dphi/dq, ds/dq in column j + 1) and
Q'' = G q'' + gamma (gamma: 0 on the q_i, phi'' q'^2 and s'' q'^2 on the actuator rows).
Pure kernels, nothing allocates.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.emulator.pin_chain import ARM_Q, HOUSING_Q, ROD_Q
from cpmctl.emulator.structural import LAYOUT as _LAYOUT

# A (15,) row of actuator constants: per actuator [a, h, beta, L, housing_angle]
PER_ACT = 5


@njit(cache=True)
def loop_closure_k(q, qd, C, Q, QD, g_phi, g_s, gamma):
    """Q (10,), QD (10,) of the tree; g_phi, g_s (3,): dphi/dq, ds/dq; gamma (10,) = G' q'."""
    for i in range(4):
        Q[ARM_Q[i]] = q[i]
        QD[ARM_Q[i]] = qd[i]
        gamma[ARM_Q[i]] = 0.0
    for j in range(3):
        a = C[PER_ACT * j]
        h = C[PER_ACT * j + 1]
        beta = C[PER_ACT * j + 2]
        L = C[PER_ACT * j + 3]
        ha = C[PER_ACT * j + 4]
        th = q[j + 1] + beta + ha
        ct = math.cos(th)
        st = math.sin(th)
        wr = a * ct - h * math.cos(ha)
        wi = a * st - h * math.sin(ha)
        n2 = wr * wr + wi * wi
        rho = math.sqrt(n2)
        # z = w'/w with w' = i a e^(i th) = (-a st, a ct)
        dr = -a * st
        di = a * ct
        zr = (dr * wr + di * wi) / n2
        zi = (di * wr - dr * wi) / n2
        # w''/w with w'' = (-a ct, -a st)
        er = -a * ct
        ei = -a * st
        yr = (er * wr + ei * wi) / n2 - (zr * zr - zi * zi)
        yi = (ei * wr - er * wi) / n2 - 2.0 * zr * zi
        dphi = zi
        ds = rho * zr
        ddphi = yi
        dds = rho * (yr + zr * zr)
        v = qd[j + 1]
        kp = HOUSING_Q[j]
        ks = ROD_Q[j]
        Q[kp] = math.atan2(wi, wr)
        Q[ks] = rho - L
        QD[kp] = dphi * v
        QD[ks] = ds * v
        g_phi[j] = dphi
        g_s[j] = ds
        gamma[kp] = ddphi * v * v
        gamma[ks] = dds * v * v


@njit(cache=True)
def layout_seen_k():
    """The index layout this module's cached kernels were compiled with."""
    return _LAYOUT
