"""Inertial parameters: link bodies, the actuators' extension-dependent contribution, and the
stroke average the paper uses for its nominal model (Sec. III).

Inertial parameter vector of one body in a frame (see :mod:`cpmctl.model.layout`):
pi = [m, m cx, m cy, m cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz], inertia about the frame ORIGIN.

Each actuator is two uniform slender segments on the line from its housing pivot P_h (on the
parent link) to its rod-end pin P_a (on the driven link): the housing over [P_h, P_h + L e] and
the push rod over [P_h + d e, P_a], with e the unit vector P_h -> P_a and |P_a - P_h| = L + d.
Following the paper, the actuator is booked to the parent link's DH frame, so its centre of
mass and inertia there vary with d (the true plant) or are averaged over the stroke (nominal).
Pure math: numba kernels plus a NumPy start-up helper.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.layout import (
    ACT_A,
    ACT_BETA,
    ACT_DMAX,
    ACT_DMIN,
    ACT_H,
    ACT_L,
    N_ACTUATORS,
    PI_PER_LINK,
    act_index,
)


def body_pi(mass: float, com, inertia_com) -> np.ndarray:
    """pi (10,) of a rigid body from mass, COM (3,) and inertia about the COM (3,3), all in one frame.

    Parallel-axis theorem: I_o = I_c + m (|c|^2 I - c c^T).
    """
    c = np.asarray(com, dtype=float)
    Ic = np.asarray(inertia_com, dtype=float)
    Io = Ic + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([mass, *(mass * c), Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2], Io[2, 2]], dtype=float)


@njit(cache=True)
def _add_segment_pi(m, p0x, p0y, ux, uy, length, out):
    """Add a uniform slender segment (mass m, from p0 along unit u for ``length``; z = 0) to pi."""
    if m == 0.0:
        return
    # Centre and second moments S = m * int_0^1 r r^T ds, r = p0 + s length u.
    lx = length * ux
    ly = length * uy
    cx = p0x + 0.5 * lx
    cy = p0y + 0.5 * ly
    sxx = m * (p0x * p0x + p0x * lx + lx * lx / 3.0)
    syy = m * (p0y * p0y + p0y * ly + ly * ly / 3.0)
    sxy = m * (p0x * p0y + 0.5 * (p0x * ly + p0y * lx) + lx * ly / 3.0)
    out[0] += m
    out[1] += m * cx
    out[2] += m * cy
    # I_o = tr(S) 1 - S (szz = 0 in the plane z = 0)
    out[4] += syy
    out[5] += -sxy
    out[7] += sxx
    out[9] += sxx + syy


@njit(cache=True)
def actuator_pi_k(i, q_joint, P, housing_angle, m_housing, m_rod, out):
    """pi (10,) of actuator i in its PARENT link's frame at joint angle q_joint (overwrites out)."""
    for k in range(PI_PER_LINK):
        out[k] = 0.0
    a = P[act_index(i, ACT_A)]
    h = P[act_index(i, ACT_H)]
    L = P[act_index(i, ACT_L)]
    phx = h * math.cos(housing_angle)
    phy = h * math.sin(housing_angle)
    ang_a = q_joint + P[act_index(i, ACT_BETA)] + housing_angle  # rod-end pin direction
    pax = a * math.cos(ang_a)
    pay = a * math.sin(ang_a)
    dx = pax - phx
    dy = pay - phy
    length = math.sqrt(dx * dx + dy * dy)  # = L + d
    ux = dx / length
    uy = dy / length
    d = length - L
    _add_segment_pi(m_housing, phx, phy, ux, uy, L, out)
    _add_segment_pi(m_rod, phx + d * ux, phy + d * uy, ux, uy, L, out)


def stroke_average_actuator_pi(P: np.ndarray, housing_angles, m_housing, m_rod) -> np.ndarray:
    """(3, 10): each actuator's pi averaged uniformly over its stroke d in [d_min, d_max].

    The paper's bar I_LA, bar m_c_LA: (1/stroke) int I_LA(d) dd, by 32-point Gauss-Legendre.
    """
    nodes, weights = np.polynomial.legendre.leggauss(32)
    out = np.zeros((N_ACTUATORS, PI_PER_LINK))
    tmp = np.zeros(PI_PER_LINK)
    for i in range(N_ACTUATORS):
        a, h, L, beta = (P[act_index(i, k)] for k in (ACT_A, ACT_H, ACT_L, ACT_BETA))
        d0, d1 = P[act_index(i, ACT_DMIN)], P[act_index(i, ACT_DMAX)]
        for x, w in zip(nodes, weights, strict=True):
            d = 0.5 * (d1 - d0) * x + 0.5 * (d1 + d0)
            c = (a * a + h * h - (L + d) ** 2) / (2 * a * h)
            q = math.acos(max(-1.0, min(1.0, c))) - beta
            actuator_pi_k(i, q, P, housing_angles[i], m_housing[i], m_rod[i], tmp)
            out[i] += 0.5 * w * tmp  # weights sum to 2
    return out


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
