"""Circle path of paper Sec. IV-A: transversal functions s (18), projection pi (19), derivatives.

In the circle's frame, y_c = [Y_c1 Y_c2 Y_c3]^T (p - o_c) with p = y[0:3] (the inverse of (16)).

  pi = r atan2(y_c2, y_c1)                       (19)  arc position, in (-r pi, r pi]
  s1 = (y_c1^2 + y_c2^2 - r^2) / (2 r)           (18)  cylinder term, scaled by the constant 1/(2r)
  s2 = y_c3                                      (18)  plane
  s3 = y4 - psi                                  (18)  end-effector pitch

The 1/(2r) scaling of s1 leaves the zero set and its regularity unchanged; it makes xi_1^1
~ the radial error in metres, like xi_2^1 (the plane error), so ||xi|| in (27) weighs cylinder and
plane errors alike. pi is undefined on the circle's axis (rho_c = 0), where its gradient blows up
as r / rho_c; the kernel then returns PATH_PROJECTION_UNDEFINED with pi's row set to zero.
Analytic derivatives only (tests compare them with finite differences).
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.paths.layout import (
    C_CENTRE,
    C_FRAME,
    C_PSI,
    C_RADIUS,
    INFO_DISTANCE,
    INFO_PERIOD,
    INFO_REGULARITY,
    PATH_OK,
    PATH_PROJECTION_UNDEFINED,
)
from cpmctl.paths.plane_frame import frame_coords_k

# Below this rho_c / r the projection is treated as undefined (its gradient would exceed 1e12).
_AXIS_EPS = 1e-12


@njit(cache=True)
def circle_eval_k(pp, y, yd, phi, grad, hphi, info):
    """phi (4,), grad = d phi/d y (4,4), hphi = (yd^T Hess phi_k yd)_k (4,), info; returns status.

    ``pp`` is the circle's parameter vector (:mod:`cpmctl.paths.layout`), y and yd (4,) the
    output and its velocity.
    """
    r = pp[C_RADIUS]
    f = C_FRAME
    c1, c2, c3, d1, d2 = frame_coords_k(pp, C_CENTRE, f, y, yd)  # y_c = Y^T (p - o_c), yc' = Y^T p'
    rho2 = c1 * c1 + c2 * c2
    rho = math.sqrt(rho2)

    # s (18), with s1 scaled by 1/(2r)
    phi[1] = (rho2 - r * r) / (2.0 * r)
    phi[2] = c3
    phi[3] = y[3] - pp[C_PSI]
    for j in range(3):
        grad[1, j] = (c1 * pp[f + j] + c2 * pp[f + 3 + j]) / r  # (y_c1 Y_c1 + y_c2 Y_c2) / r
        grad[2, j] = pp[f + 6 + j]  # Y_c3
        grad[3, j] = 0.0
    grad[1, 3] = 0.0
    grad[2, 3] = 0.0
    grad[3, 3] = 1.0
    hphi[1] = (d1 * d1 + d2 * d2) / r  # Hess s1 = (Y_c1 Y_c1^T + Y_c2 Y_c2^T) / r
    hphi[2] = 0.0
    hphi[3] = 0.0

    info[INFO_DISTANCE] = math.sqrt((rho - r) * (rho - r) + c3 * c3)
    info[INFO_REGULARITY] = rho
    info[INFO_PERIOD] = 2.0 * math.pi * r

    if rho < _AXIS_EPS * r:
        phi[0] = 0.0
        for j in range(4):
            grad[0, j] = 0.0
        hphi[0] = 0.0
        return PATH_PROJECTION_UNDEFINED
    # pi (19) and its derivatives: d pi = r (y_c1 d y_c2 - y_c2 d y_c1) / rho^2
    phi[0] = r * math.atan2(c2, c1)
    for j in range(3):
        grad[0, j] = r * (c1 * pp[f + 3 + j] - c2 * pp[f + j]) / rho2
    grad[0, 3] = 0.0
    # d/dt of r (c1 d2 - c2 d1) / rho^2 with the second derivatives of y left out
    hphi[0] = -2.0 * r * (c1 * d2 - c2 * d1) * (c1 * d1 + c2 * d2) / (rho2 * rho2)
    return PATH_OK


@njit(cache=True)
def circle_point_k(pp, arc, sig, dsig):
    """sigma (17) at arc position ``arc`` [m] (theta = arc / r) and d sigma / d arc, each (4,).

    d sigma / d arc is the unit tangent (positions) with 0 for the pitch.
    """
    r = pp[C_RADIUS]
    th = arc / r
    ct = math.cos(th)
    st = math.sin(th)
    f = C_FRAME
    for j in range(3):
        sig[j] = pp[C_CENTRE + j] + r * (ct * pp[f + j] + st * pp[f + 3 + j])
        dsig[j] = -st * pp[f + j] + ct * pp[f + 3 + j]
    sig[3] = pp[C_PSI]
    dsig[3] = 0.0


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
