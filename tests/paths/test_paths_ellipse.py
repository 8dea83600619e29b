"""Ellipse path kind: points on both surfaces, pi is the arc length, analytic derivatives against
central differences and against sympy, the circle as its special case to 1e-12, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.errors import PathError
from cpmctl.paths import CirclePath, EllipsePath
from cpmctl.paths.ellipse import ellipse_nearest_k
from cpmctl.paths.kernels import path_eval_k, path_point_k
from cpmctl.paths.layout import INFO_DISTANCE, INFO_PERIOD, INFO_REGULARITY, PATH_OK, PATH_PROJECTION_UNDEFINED

_c, _s = math.cos(0.7), math.sin(0.7)
TILTED_FRAME = ((_c, _s, 0.0), (-_s * 0.6, _c * 0.6, 0.8), (_s * 0.8, -_c * 0.8, 0.6))
TILTED = EllipsePath("tilted", (0.1, 0.4, 0.3), (0.12, 0.07), TILTED_FRAME, 0.3)
TALL = EllipsePath("tall", (0.5, 0.0, 0.0), (0.06, 0.15), ((1, 0, 0), (0, 0, 1), (0, -1, 0)), 0.0)  # b > a


def evaluate(path, y, yd=(0.0, 0.0, 0.0, 0.0)):
    phi, grad, hphi, info = np.zeros(4), np.zeros((4, 4)), np.zeros(4), np.zeros(4)
    st = path_eval_k(path.kind, path.params(), np.asarray(y, float), np.asarray(yd, float), phi, grad, hphi, info)
    return st, phi, grad, hphi, info


def sigma(path, th):
    """The parametrised ellipse o_c + a cos th Y_c1 + b sin th Y_c2, written out here."""
    Y = np.asarray(path.frame, float)
    return np.asarray(path.centre) + path.a * math.cos(th) * Y[0] + path.b * math.sin(th) * Y[1]


def polyline_arc(path, th0, th1, n=200001):
    """Arc length between two eccentric anomalies by a fine polyline (independent of the series)."""
    th = np.linspace(th0, th1, n)
    x, y = path.a * np.cos(th), path.b * np.sin(th)
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))))


@pytest.mark.parametrize("path", [TILTED, TALL], ids=["tilted", "tall"])
def test_points_of_the_parametrised_ellipse_lie_on_both_surfaces(path):
    Y = np.asarray(path.frame, float)
    for th in np.linspace(-3.0, 3.0, 13):
        p = sigma(path, th)
        yc = Y @ (p - np.asarray(path.centre))
        assert (yc[0] / path.a) ** 2 + (yc[1] / path.b) ** 2 == pytest.approx(1.0, abs=1e-14)  # cylinder
        assert abs(yc[2]) < 1e-15  # plane
        st, phi, _, _, info = evaluate(path, [*p, path.psi])
        assert st == PATH_OK
        assert np.allclose(phi[1:], 0.0, atol=1e-15)
        assert info[INFO_DISTANCE] < 1e-15


@pytest.mark.parametrize("path", [TILTED, TALL], ids=["tilted", "tall"])
def test_pi_is_the_arc_length_and_point_inverts_it(path):
    assert path.period == pytest.approx(polyline_arc(path, 0.0, 2 * math.pi), rel=1e-9)
    for th in (0.3, 1.2, 2.9, -2.0):
        _, phi, _, _, _ = evaluate(path, [*sigma(path, th), path.psi])
        assert phi[0] == pytest.approx(math.copysign(polyline_arc(path, 0.0, abs(th)), th), abs=1e-10)
        back = np.zeros(4)
        path_point_k(path.kind, path.params(), phi[0], back, np.zeros(4))
        assert np.allclose(back[:3], sigma(path, th), atol=1e-13)
    # beyond one turn the point repeats with the perimeter
    assert np.allclose(path.point(0.05 + 3 * path.period), path.point(0.05), atol=1e-12)


def test_tangent_of_point_is_the_unit_derivative_by_arc():
    path = TILTED
    sig, dsig = np.zeros(4), np.zeros(4)
    h = 1e-6
    for arc in (0.0, 0.1, 0.37):
        path_point_k(path.kind, path.params(), arc, sig, dsig)
        fd = (path.point(arc + h)[:3] - path.point(arc - h)[:3]) / (2 * h)
        assert np.allclose(dsig[:3], fd, atol=1e-8)
        assert np.linalg.norm(dsig[:3]) == pytest.approx(1.0, abs=1e-12)


def test_distance_is_the_true_distance_by_brute_force():
    rng = np.random.default_rng(5)
    th = np.linspace(0, 2 * math.pi, 200001)
    for path in (TILTED, TALL):
        curve = np.stack([sigma(path, t) for t in th[::50]])
        dense_ab = np.stack([path.a * np.cos(th), path.b * np.sin(th)], 1)
        for _ in range(20):
            y = sigma(path, rng.uniform(0, 6.3)) + rng.normal(0, 0.04, 3)
            _, _, _, _, info = evaluate(path, [*y, 0.0])
            Y = np.asarray(path.frame, float)
            yc = Y @ (y - np.asarray(path.centre))
            brute = np.min(np.hypot(np.hypot(dense_ab[:, 0] - yc[0], dense_ab[:, 1] - yc[1]), yc[2]))
            assert info[INFO_DISTANCE] == pytest.approx(brute, abs=1e-9)
            assert info[INFO_DISTANCE] <= np.min(np.linalg.norm(curve - y, axis=1)) + 1e-12
    # the centre: the nearest points are the ends of the minor axis
    out = np.zeros(2)
    assert ellipse_nearest_k(0.12, 0.07, 0.0, 0.0, out) == pytest.approx(0.07)
    assert abs(out[0]) < 1e-15 and abs(out[1]) == pytest.approx(0.07)


@pytest.mark.parametrize("path", [TILTED, TALL], ids=["tilted", "tall"])
def test_gradient_and_hessian_term_match_central_differences(path):
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(20):
        y = path.point(rng.uniform(0, path.period))
        y[:3] += rng.normal(0, 0.02, 3)
        y[3] += rng.normal(0, 0.2)
        yd = rng.normal(0, 0.2, 4)
        st, phi, grad, hphi, _ = evaluate(path, y, yd)
        assert st == PATH_OK
        fd_grad = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            fd_grad[:, j] = (evaluate(path, y + e)[1] - evaluate(path, y - e)[1]) / (2 * h)
        assert np.allclose(grad, fd_grad, atol=1e-6)
        # yd^T Hess(phi_k) yd = d^2/dt^2 phi_k(y + t yd) at t = 0
        fd_h = (evaluate(path, y + h * yd)[1] - 2 * phi + evaluate(path, y - h * yd)[1]) / h**2
        assert np.allclose(hphi, fd_h, atol=2e-3)


def test_gradient_and_hessian_match_a_sympy_derivation():
    sp = pytest.importorskip("sympy")
    path = TILTED
    y = sp.symbols("y0:4", real=True)
    Y = sp.Matrix(path.frame)
    c = Y * (sp.Matrix(y[:3]) - sp.Matrix(path.centre))
    a, b = sp.Float(path.a, 30), sp.Float(path.b, 30)
    u, v = c[0] / a, c[1] / b
    th = sp.atan2(v, u)
    t = sp.symbols("t", real=True)
    arc_integrand = sp.sqrt(a**2 * sp.sin(t) ** 2 + b**2 * sp.cos(t) ** 2)
    s = [None, sp.sqrt(a * b) / 2 * (u**2 + v**2 - 1), c[2], y[3] - path.psi]
    rng = np.random.default_rng(11)
    for _ in range(4):
        yv = path.point(rng.uniform(0, path.period))
        yv[:3] += rng.normal(0, 0.02, 3)
        ydv = rng.normal(0, 0.2, 4)
        st, phi, grad, hphi, _ = evaluate(path, yv, ydv)
        subs = dict(zip(y, yv, strict=True))
        thv = float(th.subs(subs))
        f_th = float(arc_integrand.subs(t, thv))
        # pi: grad = f(theta) grad theta, Hessian = f'(theta) grad theta grad theta^T + f(theta) Hess theta
        g_th = [sp.diff(th, yi) for yi in y]
        gv = np.array([float(g.subs(subs)) for g in g_th])
        H_th = np.array([[float(sp.diff(g, yj).subs(subs)) for yj in y] for g in g_th])
        fp = float(sp.diff(arc_integrand, t).subs(t, thv))
        assert np.allclose(grad[0], f_th * gv, atol=1e-10)
        assert hphi[0] == pytest.approx(fp * (gv @ ydv) ** 2 + f_th * ydv @ H_th @ ydv, abs=1e-9)
        for k in (1, 2, 3):
            gk = np.array([float(sp.diff(s[k], yi).subs(subs)) for yi in y])
            Hk = np.array([[float(sp.diff(s[k], yi, yj).subs(subs)) for yj in y] for yi in y])
            assert phi[k] == pytest.approx(float(s[k].subs(subs)), abs=1e-14)
            assert np.allclose(grad[k], gk, atol=1e-12)
            assert hphi[k] == pytest.approx(ydv @ Hk @ ydv, abs=1e-12)


def test_equal_semi_axes_give_the_circle_in_every_kernel_output():
    rng = np.random.default_rng(7)
    for centre, r, frame, psi in (((0.5, 0.0, 0.0), 0.1, ((1, 0, 0), (0, 0, 1), (0, -1, 0)), 0.0),
                                  ((0.1, 0.4, 0.3), 0.08, TILTED_FRAME, 0.3)):
        circle = CirclePath("c", centre, r, frame, psi)
        ellipse = EllipsePath("e", centre, (r, r), frame, psi)
        assert ellipse.period == pytest.approx(circle.period, abs=1e-12)
        for _ in range(50):
            y = circle.point(rng.uniform(-1.5, 1.5) * circle.period)
            y[:3] += rng.normal(0, 0.03, 3)
            y[3] += rng.normal(0, 0.2)
            yd = rng.normal(0, 0.3, 4)
            out_c, out_e = evaluate(circle, y, yd), evaluate(ellipse, y, yd)
            assert out_c[0] == out_e[0] == PATH_OK
            for xc, xe in zip(out_c[1:], out_e[1:], strict=True):
                assert np.allclose(xc, xe, rtol=0, atol=1e-12)
            arc = rng.uniform(-3, 3) * circle.period
            pc, dc, pe, de = np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4)
            path_point_k(circle.kind, circle.params(), arc, pc, dc)
            path_point_k(ellipse.kind, ellipse.params(), arc, pe, de)
            assert np.allclose(pc, pe, rtol=0, atol=1e-12) and np.allclose(dc, de, rtol=0, atol=1e-12)
        # the NumPy geometry agrees too (metrics, approach)
        pts = circle.point(0.02)[:3] + rng.normal(0, 0.02, (30, 3))
        vel = rng.normal(0, 0.1, (30, 3))
        for name in ("transversal_distance", "inside_depth"):
            assert np.allclose(getattr(circle, name)(pts), getattr(ellipse, name)(pts), rtol=0, atol=1e-12)
        assert np.allclose(circle.tangential_speed(pts, vel), ellipse.tangential_speed(pts, vel), rtol=0, atol=1e-12)
        assert np.allclose(circle.nearest_point(pts[0], 1e-3), ellipse.nearest_point(pts[0], 1e-3), atol=1e-12)


def test_on_the_axis_the_projection_is_undefined():
    st, phi, grad, hphi, info = evaluate(TILTED, [*TILTED.centre, 0.0], [0.1, 0.0, 0.0, 0.0])
    assert st == PATH_PROJECTION_UNDEFINED
    assert phi[0] == 0.0 and not grad[0].any() and hphi[0] == 0.0
    assert info[INFO_REGULARITY] == 0.0 and info[INFO_PERIOD] == pytest.approx(TILTED.period)


@pytest.mark.parametrize(("kwargs", "field"), [
    (dict(semi_axes=(0.1, 0.0)), "semi_axes"),
    (dict(semi_axes=(0.1, 0.02)), "semi_axes"),  # aspect ratio 5 > 4
    (dict(frame=((1, 0, 0), (0, 0, 1), (0, 1, 0))), "frame"),  # left-handed
    (dict(centre=(0.0, math.nan, 0.0)), "centre"),
])
def test_bad_ellipses_are_refused_naming_the_field(kwargs, field):
    base = dict(name="bad", centre=(0.5, 0.0, 0.0), semi_axes=(0.1, 0.08), frame=((1, 0, 0), (0, 0, 1), (0, -1, 0)))
    with pytest.raises(PathError, match=f"path 'bad': {field}"):
        EllipsePath(**{**base, **kwargs})
