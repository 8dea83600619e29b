"""Validated path definitions, their packing into ``(kind, params)`` for the kernels, their
controller.yaml sections, and the NumPy geometry the rest of cpmctl asks of a path.

Every path spec (this circle, :class:`cpmctl.paths.ellipse_spec.EllipsePath`) answers the same
questions, so nothing outside :mod:`cpmctl.paths` tests which kind it has: ``params()``,
``period``, ``point(arc)``, ``to_frame(y)``, ``transversal_distance(y)``, ``inside_depth(y)``,
``tangential_speed(y, yd)``, ``nearest_point(y, axis_tolerance)``, ``offset_point(theta, radial,
normal)``, ``outline(n)`` and ``axis_clearance`` (how far the curve keeps from the set where its
projection is undefined). The kinds are listed in :mod:`cpmctl.paths.registry`.

:class:`CirclePath` checks what the paper assumes but does not enforce (docs/paper-corrections.md#fig-3-frame):
the frame [Y_c1 Y_c2 Y_c3] must be orthonormal AND right-handed (Y_c3 = Y_c1 x Y_c2, det +1).
A frame that is not is refused with a :class:`~cpmctl.errors.PathError` naming the path and the
defect; it is never "fixed" silently (the paper's Fig. 3 caption frame is left-handed).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import cpmctl.paths.layout as L
from cpmctl.config.schema import gt, param
from cpmctl.errors import PathError

FRAME_TOL = 1e-6  # allowed deviation of Y^T Y from I and of det Y from +1


def path_error(name: str, field: str, message: str) -> PathError:
    """A PathError naming the path and field; ``.path_name``, ``.field``, ``.detail`` are set."""
    err = PathError(f"path {name!r}: {field}: {message}")
    err.path_name = name  # type: ignore[attr-defined]
    err.field = field  # type: ignore[attr-defined]
    err.detail = message  # type: ignore[attr-defined]
    return err


@dataclass(frozen=True)
class CirclePath:
    """A circle (16)-(17): centre o_c [m], radius r [m], frame Y_c1..Y_c3, pitch psi [rad]."""

    name: str
    centre: tuple[float, float, float]
    radius: float
    frame: tuple[tuple[float, float, float], ...]  # (Y_c1, Y_c2, Y_c3), each a unit 3-vector
    psi: float = 0.0

    kind = L.PATH_CIRCLE

    def __post_init__(self) -> None:
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and self.radius > 0):
            raise path_error(self.name, "radius", f"must be > 0 m, got {self.radius!r}")
        check_placement(self.name, self.centre, self.psi, self.frame)

    @property
    def period(self) -> float:
        """Arc length of the circle, 2 pi r [m]."""
        return 2.0 * math.pi * self.radius

    def params(self) -> np.ndarray:
        """The packed parameter vector (CIRCLE_LEN,) of :mod:`cpmctl.paths.layout`."""
        pp = pack_placement(L.CIRCLE_LEN, L.C_CENTRE, L.C_FRAME, L.C_PSI, self.centre, self.frame, self.psi)
        pp[L.C_RADIUS] = self.radius
        return pp

    def point(self, arc: float) -> np.ndarray:
        """sigma (17) at arc position ``arc`` [m] (theta = arc / r): (4,) wrist position and pitch
        (the kernel's own :func:`cpmctl.paths.circle.circle_point_k`)."""
        from cpmctl.paths.circle import circle_point_k

        sig = np.zeros(4)
        circle_point_k(self.params(), float(arc), sig, np.zeros(4))
        return sig

    # --- NumPy geometry (experiments, approach, displays); rows of y are wrist points [m] ---------
    @property
    def axis_clearance(self) -> float:
        """Distance from the circle to its axis, where pi (19) is undefined: r [m]."""
        return float(self.radius)

    def to_frame(self, y: np.ndarray) -> np.ndarray:
        """y_c = Y^T (y - o_c), row-wise for y of shape (n, 3); inverse of (16)."""
        return (np.asarray(y) - np.asarray(self.centre, float)) @ np.asarray(self.frame, float).T

    def transversal_distance(self, y: np.ndarray) -> np.ndarray:
        """Euclidean distance [m] from each wrist position (n, 3) to the nearest point of the circle."""
        yc = self.to_frame(y)
        rho = np.hypot(yc[:, 0], yc[:, 1])
        return np.hypot(rho - float(self.radius), yc[:, 2])

    def inside_depth(self, y: np.ndarray) -> np.ndarray:
        """How far [m] inside the cylinder of radius r (toward its axis) each point is; 0 outside."""
        yc = self.to_frame(y)
        return np.maximum(0.0, float(self.radius) - np.hypot(yc[:, 0], yc[:, 1]))

    def tangential_speed(self, y: np.ndarray, yd: np.ndarray) -> np.ndarray:
        """Speed [m/s] along the circle's direction of travel (counter-clockwise about Y_c3)."""
        yc = self.to_frame(y)
        vc = np.asarray(yd) @ np.asarray(self.frame, float).T
        rho = np.maximum(np.hypot(yc[:, 0], yc[:, 1]), 1e-12)
        return (yc[:, 0] * vc[:, 1] - yc[:, 1] * vc[:, 0]) / rho

    def nearest_point(self, y: np.ndarray, axis_tolerance: float) -> np.ndarray:
        """The point of the circle (16)-(17) nearest the wrist point y (3,) [m]. Within
        ``axis_tolerance`` of the axis every circle point is (nearly) as near; sigma(0) = o_c + r Y_c1
        is taken there."""
        Y = np.asarray(self.frame, dtype=float)
        c = np.asarray(self.centre, dtype=float)
        local = Y @ (np.asarray(y, dtype=float)[:3] - c)  # y_c = T^-1(y)
        rho = math.hypot(local[0], local[1])
        u = np.array([1.0, 0.0]) if rho < axis_tolerance else local[:2] / rho
        return c + self.radius * (u[0] * Y[0] + u[1] * Y[1])

    def offset_point(self, theta: float, radial: float, normal: float) -> np.ndarray:
        """(4,) output: ``radial`` [m] beyond the circle at angle ``theta``, ``normal`` [m] along
        Y_c3, at the path's pitch (where the experiments start)."""
        local = np.array([(self.radius + radial) * math.cos(theta), (self.radius + radial) * math.sin(theta), normal])
        return np.r_[np.asarray(self.centre, float) + np.asarray(self.frame, float).T @ local, self.psi]

    def outline(self, n: int = 128) -> np.ndarray:
        """(n, 3) points of the circle (17) at equal angles from theta = 0 (for drawing)."""
        Y = np.asarray(self.frame, dtype=float)
        th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        return np.asarray(self.centre, float) + self.radius * (np.cos(th)[:, None] * Y[0] + np.sin(th)[:, None] * Y[1])


def pack_placement(length: int, centre_at: int, frame_at: int, psi_at: int, centre, frame, psi: float) -> np.ndarray:
    """A path's packed parameter vector of ``length`` with its placement filled in: the centre
    o_c, the frame (Y_c1, Y_c2, Y_c3 row after row) and the pitch psi at the given indices."""
    pp = np.zeros(length)
    pp[centre_at : centre_at + 3] = centre
    pp[frame_at : frame_at + 9] = np.asarray(frame, dtype=float).reshape(9)
    pp[psi_at] = psi
    return pp


def check_placement(name: str, centre, psi: float, frame) -> None:
    """The placement every planar path kind shares: the centre o_c, the pitch psi, the frame."""
    c = np.asarray(centre, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise path_error(name, "centre", f"must be 3 finite numbers [m], got {centre!r}")
    if not math.isfinite(psi):
        raise path_error(name, "psi", f"must be finite, got {psi!r}")
    check_frame(name, frame)


def check_frame(name: str, frame) -> None:
    """Raise PathError unless ``frame`` = (Y_c1, Y_c2, Y_c3) is orthonormal and right-handed."""
    Y = np.asarray(frame, dtype=float)
    if Y.shape != (3, 3) or not np.all(np.isfinite(Y)):
        raise path_error(name, "frame", f"must be three finite 3-vectors Y_c1, Y_c2, Y_c3, got {frame!r}")
    for k in range(3):
        n = float(np.linalg.norm(Y[k]))
        if abs(n - 1.0) > FRAME_TOL:
            raise path_error(name, "frame", f"Y_c{k + 1} = {Y[k].tolist()} is not a unit vector (norm {n:.6g})")
    for i in range(3):
        for j in range(i + 1, 3):
            d = float(Y[i] @ Y[j])
            if abs(d) > FRAME_TOL:
                raise path_error(
                    name, "frame", f"Y_c{i + 1} and Y_c{j + 1} are not orthogonal (dot product {d:.6g})"
                )
    det = float(np.linalg.det(Y))
    if det < 0:
        cross = np.cross(Y[0], Y[1])
        raise path_error(
            name,
            "frame",
            f"is left-handed (det = {det:.6g}): Y_c3 = {Y[2].tolist()} but Y_c1 x Y_c2 = "
            f"{[float(x) + 0.0 for x in cross]}; the frame must be right-handed (Y_c3 = Y_c1 x Y_c2)",
        )


# --- controller.yaml sections (the `paths:` entries; cpmctl.paths.registry picks one by `kind`) ----
Err = Callable[[str, str], None]


@dataclass(frozen=True)
class FrameSection:
    """The path's frame (16): unit vectors in the output frame {Y1, Y2, Y3}; right-handed."""

    Y_c1: tuple[float, ...] = param(shape=(3,), doc="first in-plane axis (theta = 0 direction)")
    Y_c2: tuple[float, ...] = param(shape=(3,), doc="second in-plane axis")
    Y_c3: tuple[float, ...] = param(shape=(3,), doc="plane normal; must equal Y_c1 x Y_c2")

    def rows(self) -> tuple[tuple[float, ...], ...]:
        return (self.Y_c1, self.Y_c2, self.Y_c3)


def check_section(section, err: Err) -> None:
    """A section's ``_check``: build its spec, report a PathError as a config error at its field."""
    try:
        section.to_path("")
    except PathError as e:
        err(getattr(e, "field", ""), getattr(e, "detail", str(e)))


@dataclass(frozen=True)
class CircleSection:
    """``kind: circle``: the circle of (16)-(19)."""

    centre: tuple[float, ...] = param(unit="m", shape=(3,), doc="o_c in the output frame")
    radius: float = param(unit="m", rule=gt(0), doc="r")
    frame: FrameSection
    psi: float = param(unit="rad", default=0.0, doc="end-effector pitch y4 along the path")
    kind: str = param(default="circle", choices=("circle",))

    _check = check_section

    def to_path(self, name: str) -> CirclePath:
        return CirclePath(name, tuple(self.centre), self.radius, self.frame.rows(), self.psi)
