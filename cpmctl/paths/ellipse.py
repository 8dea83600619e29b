"""Ellipse path: the intersection of an elliptic cylinder and a plane, like the circle of Sec. IV-A.

In the path's frame, y_c = [Y_c1 Y_c2 Y_c3]^T (p - o_c) (the inverse of (16)); semi-axes a along
Y_c1, b along Y_c2; u = y_c1 / a, v = y_c2 / b, rho_e^2 = u^2 + v^2 (rho_e = 1 on the cylinder).

  sigma(theta) = o_c + a cos(theta) Y_c1 + b sin(theta) Y_c2      the curve, (17) with r -> (a, b)
  s1 = (sqrt(a b) / 2) (rho_e^2 - 1)     elliptic cylinder; a = b = r gives (rho^2 - r^2)/(2 r) (18)
  s2 = y_c3                              plane (18)
  s3 = y4 - psi                          pitch (18)
  theta(y) = atan2(v, u)                 the ray angle in the scaled frame (the eccentric anomaly
                                         of the point where the ray meets the ellipse)
  pi = arc(theta) = int_0^theta f(t) dt, f(t) = |d sigma/d t| = sqrt(a^2 sin^2 t + b^2 cos^2 t)

so pi (6) is the arc length, as (19) is for the circle (a = b = r: pi = r theta), and eta_2^2 =
d pi / dt is the speed along the path in m/s for every law and limit that reads it. f is even
and pi-periodic, f = f0 + sum_k f_k cos(2 k t), so arc(theta) = f0 theta + sum_k f_k / (2k)
sin(2 k theta): the spec (:mod:`cpmctl.paths.ellipse_spec`) computes the series once and packs it
(the coefficients fall as ((a - b)/(a + b))^k; the aspect ratio is bounded so 64 terms reach
round-off). The scale sqrt(a b)/2 makes |grad s1| on the path the geometric mean of 2k/a and 2k/b,
so xi_1^1 is about the normal error in metres, like the circle's.

Derivatives (analytic; tests compare them with central differences and with sympy):
  grad s1 = sqrt(a b) (y_c1 / a^2 Y_c1 + y_c2 / b^2 Y_c2),  yd^T Hess s1 yd = sqrt(a b) (d1^2/a^2 + d2^2/b^2)
  grad theta = (-v / a Y_c1 + u / b Y_c2) / rho_e^2,        grad pi = f(theta) grad theta
  yd^T Hess pi yd = f'(theta) theta'^2 + f(theta) theta'',  f' = (a^2 - b^2) sin cos / f,
  theta' = (u v' - v u') / rho_e^2, theta'' = -2 (u v' - v u')(u u' + v v') / rho_e^4 (y'' left out)
with d = Y^T yd, u' = d1 / a, v' = d2 / b. pi is undefined on the axis (rho_e = 0).
info: the true distance to the ellipse (:func:`ellipse_nearest_k`), the regularity margin
min(a, b) rho_e (rho_c for a circle; never above the distance from the axis), the perimeter.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.paths.layout import (
    E_A,
    E_B,
    E_CENTRE,
    E_COEF,
    E_F0,
    E_FRAME,
    E_NCOEF,
    E_PSI,
    INFO_DISTANCE,
    INFO_PERIOD,
    INFO_REGULARITY,
    PATH_OK,
    PATH_PROJECTION_UNDEFINED,
)
from cpmctl.paths.plane_frame import frame_coords_k

_AXIS_EPS = 1e-12  # below this rho_e the projection is treated as undefined (as the circle's)
_ROOT_ITERS = 200  # bisection steps at most (it stops when the bracket stops shrinking, ~60)
_NEWTON_ITERS = 30


@njit(cache=True)
def arc_k(pp, th):
    """arc(theta) [m]: the series f0 theta + sum g_k sin(2 k theta), by Clenshaw's recurrence."""
    x = 2.0 * th
    c = 2.0 * math.cos(x)
    b1 = 0.0
    b2 = 0.0
    for k in range(E_NCOEF - 1, -1, -1):
        b0 = pp[E_COEF + k] + c * b1 - b2
        b2 = b1
        b1 = b0
    return pp[E_F0] * th + b1 * math.sin(x)


@njit(cache=True)
def _speed(a, b, st, ct):
    return math.sqrt(a * a * st * st + b * b * ct * ct)


@njit(cache=True)
def _root_k(r0, z0, z1, g):
    """The root s of (r0 z0 / (s + r0))^2 + (z1 / (s + 1))^2 = 1 by bisection (Eberly, "Distance
    from a point to an ellipse"): the left side falls monotonically on the bracket."""
    n0 = r0 * z0
    s0 = z1 - 1.0
    s1 = 0.0 if g < 0.0 else math.hypot(n0, z1) - 1.0
    s = 0.0
    for _ in range(_ROOT_ITERS):
        s = 0.5 * (s0 + s1)
        if s == s0 or s == s1:
            break
        r_0 = n0 / (s + r0)
        r_1 = z1 / (s + 1.0)
        g = r_0 * r_0 + r_1 * r_1 - 1.0
        if g > 0.0:
            s0 = s
        elif g < 0.0:
            s1 = s
        else:
            break
    return s


@njit(cache=True)
def ellipse_nearest_k(a, b, x, y, out):
    """The point (out[0], out[1]) of the ellipse x^2/a^2 + y^2/b^2 = 1 nearest (x, y); returns the
    distance. Exact up to round-off (a bracketed root), for any point, the centre included."""
    swap = a < b
    if swap:
        e0, e1, y0, y1 = b, a, abs(y), abs(x)
    else:
        e0, e1, y0, y1 = a, b, abs(x), abs(y)
    if y1 > 0.0:
        if y0 > 0.0:
            z0 = y0 / e0
            z1 = y1 / e1
            g = z0 * z0 + z1 * z1 - 1.0
            if g != 0.0:
                r0 = (e0 / e1) * (e0 / e1)
                s = _root_k(r0, z0, z1, g)
                x0 = r0 * y0 / (s + r0)
                x1 = y1 / (s + 1.0)
            else:
                x0, x1 = y0, y1
        else:
            x0, x1 = 0.0, e1
    else:
        numer = e0 * y0
        denom = e0 * e0 - e1 * e1
        if numer < denom:
            xd = numer / denom
            x0 = e0 * xd
            x1 = e1 * math.sqrt(1.0 - xd * xd)
        else:
            x0, x1 = e0, 0.0
    dist = math.hypot(x0 - y0, x1 - y1)
    if swap:
        out[0] = math.copysign(x1, x)
        out[1] = math.copysign(x0, y)
    else:
        out[0] = math.copysign(x0, x)
        out[1] = math.copysign(x1, y)
    return dist


@njit(cache=True)
def ellipse_eval_k(pp, y, yd, phi, grad, hphi, info):
    """phi (4,), grad = d phi/d y (4,4), hphi = (yd^T Hess phi_k yd)_k (4,), info; returns status.

    Same contract as :func:`cpmctl.paths.circle.circle_eval_k`; ``pp`` the ellipse's parameters.
    """
    a = pp[E_A]
    b = pp[E_B]
    f = E_FRAME
    c1, c2, c3, d1, d2 = frame_coords_k(pp, E_CENTRE, f, y, yd)  # y_c = Y^T (p - o_c), yc' = Y^T p'
    u = c1 / a
    v = c2 / b
    rho2 = u * u + v * v
    rho = math.sqrt(rho2)
    k2 = math.sqrt(a * b)  # 2 x the scale of s1

    phi[1] = 0.5 * k2 * (rho2 - 1.0)
    phi[2] = c3
    phi[3] = y[3] - pp[E_PSI]
    for j in range(3):
        grad[1, j] = k2 * (c1 / (a * a) * pp[f + j] + c2 / (b * b) * pp[f + 3 + j])
        grad[2, j] = pp[f + 6 + j]
        grad[3, j] = 0.0
    grad[1, 3] = 0.0
    grad[2, 3] = 0.0
    grad[3, 3] = 1.0
    hphi[1] = k2 * (d1 * d1 / (a * a) + d2 * d2 / (b * b))
    hphi[2] = 0.0
    hphi[3] = 0.0

    near = info[INFO_DISTANCE : INFO_DISTANCE + 2]  # scratch for the nearest point, then overwritten
    planar = ellipse_nearest_k(a, b, c1, c2, near)
    info[INFO_DISTANCE] = math.sqrt(planar * planar + c3 * c3)
    info[INFO_REGULARITY] = min(a, b) * rho
    info[INFO_PERIOD] = 2.0 * math.pi * pp[E_F0]

    if rho < _AXIS_EPS:
        phi[0] = 0.0
        for j in range(4):
            grad[0, j] = 0.0
        hphi[0] = 0.0
        return PATH_PROJECTION_UNDEFINED
    th = math.atan2(v, u)
    sp = _speed(a, b, v / rho, u / rho)  # f(theta): sin theta = v / rho_e, cos theta = u / rho_e
    phi[0] = arc_k(pp, th)
    ga = -v / (a * rho2)
    gb = u / (b * rho2)
    for j in range(3):
        grad[0, j] = sp * (ga * pp[f + j] + gb * pp[f + 3 + j])
    grad[0, 3] = 0.0
    ud = d1 / a
    vd = d2 / b
    cross = u * vd - v * ud
    thd = cross / rho2
    thdd = -2.0 * cross * (u * ud + v * vd) / (rho2 * rho2)
    fp = (a * a - b * b) * (u * v / rho2) / sp
    hphi[0] = fp * thd * thd + sp * thdd
    return PATH_OK


@njit(cache=True)
def theta_of_arc_k(pp, arc):
    """theta with arc(theta) = ``arc`` [m]: Newton's method on the series (arc' = f >= min(a, b))."""
    period = 2.0 * math.pi * pp[E_F0]
    n = math.floor(arc / period + 0.5)
    s = arc - n * period
    th = s / pp[E_F0]
    a = pp[E_A]
    b = pp[E_B]
    for _ in range(_NEWTON_ITERS):
        step = (arc_k(pp, th) - s) / _speed(a, b, math.sin(th), math.cos(th))
        th -= step
        if abs(step) <= 1e-15 * (1.0 + abs(th)):
            break
    return th + 2.0 * math.pi * n


@njit(cache=True)
def ellipse_point_k(pp, arc, sig, dsig):
    """sigma at arc position ``arc`` [m] and d sigma / d arc (the unit tangent, 0 for the pitch)."""
    th = theta_of_arc_k(pp, arc)
    a = pp[E_A]
    b = pp[E_B]
    ct = math.cos(th)
    st = math.sin(th)
    sp = _speed(a, b, st, ct)
    f = E_FRAME
    for j in range(3):
        sig[j] = pp[E_CENTRE + j] + a * ct * pp[f + j] + b * st * pp[f + 3 + j]
        dsig[j] = (-a * st * pp[f + j] + b * ct * pp[f + 3 + j]) / sp
    sig[3] = pp[E_PSI]
    dsig[3] = 0.0


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
