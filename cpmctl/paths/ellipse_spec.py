"""The ellipse path kind: its validated spec, its packing, its NumPy geometry and its config section.

An ellipse (``kind: ellipse`` in controller.yaml) is the circle of (16)-(17) with two semi-axes:
centre o_c, frame Y_c1..Y_c3 (right-handed, as the circle's), ``semi_axes: [a, b]`` along Y_c1 and
Y_c2, pitch psi. The kernels and the derivation are in :mod:`cpmctl.paths.ellipse`; with a = b = r
every kernel output equals the circle's (a test checks it to 1e-12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import cpmctl.paths.layout as L
from cpmctl.config.schema import each, gt, param
from cpmctl.paths.spec import FrameSection, check_placement, check_section, pack_placement, path_error

MAX_ASPECT = 4.0  # max(a, b) / min(a, b): the arc-length series of E_NCOEF terms is exact to round-off
_SAMPLES = 512  # samples of f(t) over [0, pi) for the series (exact for its first 255 harmonics)


def arc_series(a: float, b: float) -> tuple[float, np.ndarray]:
    """(f0, g (E_NCOEF,)): arc(theta) = f0 theta + sum_k g_k sin(2 k theta), from the Fourier
    series of f(t) = sqrt(a^2 sin^2 t + b^2 cos^2 t) = f0 + sum_k f_k cos(2 k t), g_k = f_k / (2 k)."""
    t = np.pi * np.arange(_SAMPLES) / _SAMPLES
    f = np.sqrt((a * np.sin(t)) ** 2 + (b * np.cos(t)) ** 2)
    F = np.fft.rfft(f)
    f0 = float(F[0].real / _SAMPLES)
    k = np.arange(1, L.E_NCOEF + 1)
    fk = 2.0 * F[1 : L.E_NCOEF + 1].real / _SAMPLES
    return f0, fk / (2.0 * k)


@dataclass(frozen=True)
class EllipsePath:
    """An ellipse: centre o_c [m], semi-axes a (along Y_c1), b (along Y_c2) [m], frame, pitch psi."""

    name: str
    centre: tuple[float, float, float]
    semi_axes: tuple[float, float]
    frame: tuple[tuple[float, float, float], ...]  # (Y_c1, Y_c2, Y_c3), each a unit 3-vector
    psi: float = 0.0

    kind = L.PATH_ELLIPSE

    def __post_init__(self) -> None:
        ab = np.asarray(self.semi_axes, dtype=float)
        if ab.shape != (2,) or not np.all(np.isfinite(ab)) or np.any(ab <= 0):
            raise path_error(self.name, "semi_axes", f"must be two numbers > 0 m, got {self.semi_axes!r}")
        if ab.max() > MAX_ASPECT * ab.min():
            raise path_error(self.name, "semi_axes", f"aspect ratio {ab.max() / ab.min():.3g} exceeds {MAX_ASPECT:g}")
        check_placement(self.name, self.centre, self.psi, self.frame)
        object.__setattr__(self, "_series", arc_series(float(ab[0]), float(ab[1])))

    @property
    def a(self) -> float:
        return float(self.semi_axes[0])

    @property
    def b(self) -> float:
        return float(self.semi_axes[1])

    @property
    def period(self) -> float:
        """The perimeter [m]."""
        return 2.0 * math.pi * self._series[0]  # type: ignore[attr-defined]

    @property
    def axis_clearance(self) -> float:
        """Distance from the ellipse to its axis, where the projection is undefined: min(a, b) [m]."""
        return min(self.a, self.b)

    def params(self) -> np.ndarray:
        """The packed parameter vector (ELLIPSE_LEN,) of :mod:`cpmctl.paths.layout`."""
        pp = pack_placement(L.ELLIPSE_LEN, L.E_CENTRE, L.E_FRAME, L.E_PSI, self.centre, self.frame, self.psi)
        pp[L.E_A] = self.a
        pp[L.E_B] = self.b
        f0, g = self._series  # type: ignore[attr-defined]
        pp[L.E_F0] = f0
        pp[L.E_COEF : L.E_COEF + L.E_NCOEF] = g
        return pp

    def point(self, arc: float) -> np.ndarray:
        """sigma at arc position ``arc`` [m]: (4,) wrist position and pitch."""
        from cpmctl.paths.ellipse import ellipse_point_k

        sig = np.zeros(4)
        ellipse_point_k(self.params(), float(arc), sig, np.zeros(4))
        return sig

    # --- NumPy geometry, as CirclePath's ---------------------------------------------------------
    def to_frame(self, y: np.ndarray) -> np.ndarray:
        """y_c = Y^T (y - o_c), row-wise for y of shape (n, 3)."""
        return (np.asarray(y) - np.asarray(self.centre, float)) @ np.asarray(self.frame, float).T

    def _nearest_planar(self, yc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest ellipse points (n, 2) in the plane and their planar distances (n,)."""
        from cpmctl.paths.ellipse import ellipse_nearest_k

        near = np.zeros((len(yc), 2))
        dist = np.empty(len(yc))
        for i in range(len(yc)):
            dist[i] = ellipse_nearest_k(self.a, self.b, float(yc[i, 0]), float(yc[i, 1]), near[i])
        return near, dist

    def transversal_distance(self, y: np.ndarray) -> np.ndarray:
        """Euclidean distance [m] from each wrist position (n, 3) to the nearest point of the ellipse."""
        yc = self.to_frame(y)
        _, planar = self._nearest_planar(yc)
        return np.hypot(planar, yc[:, 2])

    def inside_depth(self, y: np.ndarray) -> np.ndarray:
        """How far [m] inside the elliptic cylinder each point is (its distance to it); 0 outside."""
        yc = self.to_frame(y)
        _, planar = self._nearest_planar(yc)
        inside = (yc[:, 0] / self.a) ** 2 + (yc[:, 1] / self.b) ** 2 < 1.0
        return np.where(inside, planar, 0.0)

    def tangential_speed(self, y: np.ndarray, yd: np.ndarray) -> np.ndarray:
        """Speed [m/s] along the unit tangent at the nearest ellipse point (counter-clockwise about Y_c3)."""
        yc = self.to_frame(y)
        vc = np.asarray(yd) @ np.asarray(self.frame, float).T
        near, _ = self._nearest_planar(yc)
        # at (a cos t, b sin t) the tangent is (-a sin t, b cos t) = (-a x1 / b, b x0 / a)
        tx, ty = -self.a * near[:, 1] / self.b, self.b * near[:, 0] / self.a
        n = np.maximum(np.hypot(tx, ty), 1e-12)
        return (vc[:, 0] * tx + vc[:, 1] * ty) / n

    def nearest_point(self, y: np.ndarray, axis_tolerance: float) -> np.ndarray:
        """The point of the ellipse nearest the wrist point y (3,) [m], projected into its plane first.
        Unlike the circle's, it is unique at the centre too (for a != b), so the tolerance is unused."""
        yc = self.to_frame(np.asarray(y, float)[None, :3])
        near, _ = self._nearest_planar(yc)
        Y = np.asarray(self.frame, float)
        return np.asarray(self.centre, float) + near[0, 0] * Y[0] + near[0, 1] * Y[1]

    def offset_point(self, theta: float, radial: float, normal: float) -> np.ndarray:
        """(4,) output on the ellipse of semi-axes (a + radial, b + radial) at eccentric anomaly
        ``theta``, ``normal`` [m] along Y_c3, at the path's pitch (where the experiments start)."""
        local = np.array([(self.a + radial) * math.cos(theta), (self.b + radial) * math.sin(theta), normal])
        return np.r_[np.asarray(self.centre, float) + np.asarray(self.frame, float).T @ local, self.psi]

    def outline(self, n: int = 128) -> np.ndarray:
        """(n, 3) points of the ellipse at equal eccentric anomalies from theta = 0 (for drawing)."""
        Y = np.asarray(self.frame, dtype=float)
        th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        return np.asarray(self.centre, float) + (self.a * np.cos(th))[:, None] * Y[0] + \
            (self.b * np.sin(th))[:, None] * Y[1]


@dataclass(frozen=True)
class EllipseSection:
    """``kind: ellipse``: the intersection of an elliptic cylinder and a plane (cpmctl.paths.ellipse)."""

    centre: tuple[float, ...] = param(unit="m", shape=(3,), doc="o_c in the output frame")
    semi_axes: tuple[float, ...] = param(unit="m", shape=(2,), rule=each(gt(0)),
                                         doc=f"[a, b] along Y_c1 and Y_c2; aspect ratio <= {MAX_ASPECT:g}")
    frame: FrameSection
    psi: float = param(unit="rad", default=0.0, doc="end-effector pitch y4 along the path")
    kind: str = param(default="ellipse", choices=("ellipse",))

    _check = check_section

    def to_path(self, name: str) -> EllipsePath:
        return EllipsePath(name, tuple(self.centre), tuple(self.semi_axes), self.frame.rows(), self.psi)
