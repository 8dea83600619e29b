"""Circle path (16)-(19): values against geometry, derivatives against finite differences,
and validation of the frame and radius."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.errors import PathError
from cpmctl.paths import CirclePath
from cpmctl.paths.kernels import path_eval_k, path_point_k
from cpmctl.paths.layout import (
    INFO_DISTANCE,
    INFO_PERIOD,
    INFO_REGULARITY,
    PATH_OK,
    PATH_PROJECTION_UNDEFINED,
    PATH_UNKNOWN_KIND,
)

FIG3 = CirclePath("fig3", (0.5, 0.0, 0.0), 0.1, ((1, 0, 0), (0, 0, 1), (0, -1, 0)), 0.0)
# a tilted frame and non-zero psi, so no term hides behind a zero
_c, _s = math.cos(0.7), math.sin(0.7)
TILTED = CirclePath("tilted", (0.1, 0.4, 0.3), 0.08,
                    ((_c, _s, 0.0), (-_s * 0.6, _c * 0.6, 0.8), (_s * 0.8, -_c * 0.8, 0.6)), 0.3)


def evaluate(path, y, yd=(0.0, 0.0, 0.0, 0.0)):
    phi, grad, hphi, info = np.zeros(4), np.zeros((4, 4)), np.zeros(4), np.zeros(4)
    st = path_eval_k(path.kind, path.params(), np.asarray(y, float), np.asarray(yd, float), phi, grad, hphi, info)
    return st, phi, grad, hphi, info


def test_points_of_sigma_are_on_the_path_and_pi_is_their_arc_position():
    for path in (FIG3, TILTED):
        for arc in np.linspace(-0.9, 0.9, 7) * math.pi * path.radius:
            st, phi, _, _, info = evaluate(path, path.point(arc))
            assert st == PATH_OK
            assert np.allclose(phi[1:], 0.0, atol=1e-15)
            assert phi[0] == pytest.approx(arc, abs=1e-14)
            assert info[INFO_DISTANCE] < 1e-15
            assert info[INFO_PERIOD] == pytest.approx(2 * math.pi * path.radius)


def test_fig3_values_against_hand_geometry():
    # 3 cm outside the circle along Y_c1 = x, 2 cm along the normal Y_c3 = -y, pitch 0.1 rad
    st, phi, _, _, info = evaluate(FIG3, [0.5 + 0.13, -0.02, 0.0, 0.1])
    assert st == PATH_OK
    assert phi[0] == 0.0
    assert phi[1] == pytest.approx((0.13**2 - 0.1**2) / 0.2)  # (rho^2 - r^2) / (2r) = 0.0345
    assert phi[2] == pytest.approx(0.02)
    assert phi[3] == pytest.approx(0.1)
    assert info[INFO_DISTANCE] == pytest.approx(math.hypot(0.03, 0.02))
    assert info[INFO_REGULARITY] == pytest.approx(0.13)
    # a quarter turn: wrist above the centre (Y_c2 = z) -> pi = r pi/2
    _, phi, _, _, _ = evaluate(FIG3, [0.5, 0.0, 0.1, 0.0])
    assert phi[0] == pytest.approx(0.1 * math.pi / 2)


def test_s1_is_the_radial_error_to_first_order():
    path = TILTED
    Y = np.array(path.frame)
    for dr in (1e-4, -1e-4):
        y = path.point(0.0)
        y[:3] += dr * Y[0]
        _, phi, _, _, _ = evaluate(path, y)
        assert phi[1] == pytest.approx(dr, rel=1e-3)


@pytest.mark.parametrize("path", [FIG3, TILTED], ids=["fig3", "tilted"])
def test_gradient_and_hessian_term_match_finite_differences(path):
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(20):
        y = path.point(rng.uniform(0, path.period))
        y[:3] += rng.normal(0, 0.03, 3)
        y[3] += rng.normal(0, 0.2)
        yd = rng.normal(0, 0.2, 4)
        _, phi, grad, hphi, _ = evaluate(path, y, yd)
        num = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            num[:, j] = (evaluate(path, y + e)[1] - evaluate(path, y - e)[1]) / (2 * h)
        assert np.allclose(grad, num, rtol=1e-6, atol=1e-7)
        # yd^T Hess yd = d^2/dt^2 phi(y + t yd) at t = 0
        t = 1e-4
        second = (evaluate(path, y + t * yd)[1] - 2 * phi + evaluate(path, y - t * yd)[1]) / t**2
        assert np.allclose(hphi, second, rtol=1e-4, atol=1e-6)


def test_point_kernel_gives_unit_tangent_matching_finite_differences():
    sig, dsig = np.zeros(4), np.zeros(4)
    sp, sm = np.zeros(4), np.zeros(4)
    for arc in (0.0, 0.05, 0.2):
        assert path_point_k(TILTED.kind, TILTED.params(), arc, sig, dsig) == PATH_OK
        assert np.allclose(sig, TILTED.point(arc), atol=1e-15)
        path_point_k(TILTED.kind, TILTED.params(), arc + 1e-6, sp, np.zeros(4))
        path_point_k(TILTED.kind, TILTED.params(), arc - 1e-6, sm, np.zeros(4))
        assert np.allclose(dsig, (sp - sm) / 2e-6, atol=1e-8)
        assert np.linalg.norm(dsig[:3]) == pytest.approx(1.0)


def test_on_the_axis_the_projection_is_reported_undefined_not_nan():
    st, phi, grad, hphi, info = evaluate(FIG3, [0.5, 0.3, 0.0, 0.0], [0.1, 0.1, 0.1, 0.0])
    assert st == PATH_PROJECTION_UNDEFINED
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(grad)) and np.all(np.isfinite(hphi))
    assert np.all(grad[0] == 0.0)
    assert info[INFO_REGULARITY] == 0.0


def test_unknown_kind_is_reported():
    phi, grad, hphi, info = np.zeros(4), np.zeros((4, 4)), np.zeros(4), np.zeros(4)
    assert path_eval_k(99, FIG3.params(), np.zeros(4), np.zeros(4), phi, grad, hphi, info) == PATH_UNKNOWN_KIND


def test_paper_fig3_caption_frame_is_refused_as_left_handed():
    match = r"path 'fig3-caption': frame: is left-handed.*Y_c1 x Y_c2 = \[0.0, -1.0, 0.0\]"
    with pytest.raises(PathError, match=match):
        CirclePath("fig3-caption", (0.5, 0, 0), 0.1, ((1, 0, 0), (0, 0, 1), (0, 1, 0)))


@pytest.mark.parametrize(
    "frame, match",
    [
        (((1, 0, 0), (0, 1.01, 0), (0, 0, 1)), "Y_c2 .* is not a unit vector"),
        (((1, 0, 0), (0.6, 0.8, 0), (0, 0, 1)), "Y_c1 and Y_c2 are not orthogonal"),
        (((1, 0, 0), (0, 1, 0)), "three finite 3-vectors"),
        (((1, 0, 0), (0, 1, 0), (0, 0, float("nan"))), "three finite 3-vectors"),
    ],
)
def test_bad_frames_are_refused_naming_the_defect(frame, match):
    with pytest.raises(PathError, match=match):
        CirclePath("p", (0, 0, 0), 0.1, frame)


@pytest.mark.parametrize("r", [0.0, -0.1, float("nan")])
def test_radius_must_be_positive(r):
    with pytest.raises(PathError, match="path 'p': radius: must be > 0"):
        CirclePath("p", (0, 0, 0), r, ((1, 0, 0), (0, 1, 0), (0, 0, 1)))
