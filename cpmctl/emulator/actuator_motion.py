"""d pi_act / d q: how an actuator's inertial parameters in its parent frame change with its joint.

The true plant books each linear actuator to its parent link's DH frame with parameters
pi_act(q_j) that follow the extension d_j = l_j(q_j) (paper Sec. III; the nominal model averages
them over the stroke). D and P are linear in pi, so the true plant needs, beside pi_act itself
(:func:`cpmctl.model.inertia.actuator_pi_k`), its derivative for the total derivatives
dD_true/dq_j = dD/dq_j(q, pi) + D(q, dpi/dq_j) and G_true_j = G_j(q, pi) + P(q, dpi/dq_j).

Geometry as in :mod:`cpmctl.model.inertia`: housing pivot P_h fixed in the parent frame, rod-end
pin P_a = a (cos th, sin th) with th = q_j + beta + housing_angle, unit vector e = (P_a - P_h) /
(L + d); the housing is the segment [P_h, P_h + L e], the rod [P_h + d e, P_h + (d + L) e].
Differentiating in q_j (' = d/dq_j):
    P_a' = a (-sin th, cos th),  (L + d)' = d' = e . P_a' (= l'),  e' = (P_a' - d' e) / (L + d).
Pure numba kernels; nothing allocates.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.emulator import plant_layout as X
from cpmctl.model.inertia import _add_segment_pi  # the one definition of a segment's pi
from cpmctl.model.layout import ACT_A, ACT_BETA, ACT_L, PI_PER_LINK, act_index


@njit(cache=True)
def _add_segment_pi_partial(m, p0x, p0y, dp0x, dp0y, lx, ly, dlx, dly, out):
    """Add d pi / dq of a uniform slender segment from p0 along the vector l (z = 0).

    The segment's pi (see ``_add_segment_pi`` in cpmctl.model.inertia) is m [1, p0 + l/2, 0] and
    the second moments S = m (p0 p0^T + (p0 l^T + l p0^T)/2 + l l^T/3); differentiated here.
    """
    if m == 0.0:
        return
    d_sxx = m * (2.0 * p0x * dp0x + dp0x * lx + p0x * dlx + 2.0 * lx * dlx / 3.0)
    d_syy = m * (2.0 * p0y * dp0y + dp0y * ly + p0y * dly + 2.0 * ly * dly / 3.0)
    d_sxy = m * (
        dp0x * p0y + p0x * dp0y
        + 0.5 * (dp0x * ly + p0x * dly + dp0y * lx + p0y * dlx)
        + (dlx * ly + lx * dly) / 3.0
    )
    out[1] += m * (dp0x + 0.5 * dlx)
    out[2] += m * (dp0y + 0.5 * dly)
    out[4] += d_syy  # Ixx = syy + szz, szz = 0
    out[5] -= d_sxy  # Ixy = -sxy
    out[7] += d_sxx  # Iyy = sxx + szz
    out[9] += d_sxx + d_syy  # Izz = sxx + syy


@njit(cache=True)
def add_actuator_pi_and_partial_k(i, q_joint, P, housing_angle, phx, phy, m_housing, m_rod, pi_block, dpi_block):
    """pi_block (10,) += pi_act_i(q_joint); dpi_block (10,) = d pi_act_i / d q_joint (overwritten).

    (phx, phy): the housing pivot P_h = h (cos, sin)(housing_angle) in the parent frame [m],
    precomputed at start-up.
    The value part is :func:`cpmctl.model.inertia.actuator_pi_k`'s segment sum; both share one
    evaluation of the geometry. Mass does not change with q, so dpi_block[0] = 0.
    """
    a = P[act_index(i, ACT_A)]
    L = P[act_index(i, ACT_L)]
    th = q_joint + P[act_index(i, ACT_BETA)] + housing_angle
    c = math.cos(th)
    s = math.sin(th)
    dx = a * c - phx
    dy = a * s - phy
    length = math.sqrt(dx * dx + dy * dy)  # L + d
    ex = dx / length
    ey = dy / length
    d = length - L
    # value: housing over [P_h, P_h + L e], rod over [P_h + d e, P_a]
    _add_segment_pi(m_housing, phx, phy, ex, ey, L, pi_block)
    _add_segment_pi(m_rod, phx + d * ex, phy + d * ey, ex, ey, L, pi_block)
    # derivative
    for k in range(PI_PER_LINK):
        dpi_block[k] = 0.0
    dpax = -a * s
    dpay = a * c
    dd = ex * dpax + ey * dpay  # d' = l'(q)
    dex = (dpax - dd * ex) / length
    dey = (dpay - dd * ey) / length
    # housing: p0 = P_h (fixed), l = L e
    _add_segment_pi_partial(m_housing, phx, phy, 0.0, 0.0, L * ex, L * ey, L * dex, L * dey, dpi_block)
    # rod: p0 = P_h + d e, l = L e
    _add_segment_pi_partial(
        m_rod, phx + d * ex, phy + d * ey, dd * ex + d * dex, dd * ey + d * dey,
        L * ex, L * ey, L * dex, L * dey, dpi_block,
    )


_LAYOUT = X.LAYOUT


@njit(cache=True)
def layout_seen_k():
    """The parameter layout this module's cached kernels were compiled with."""
    return _LAYOUT
