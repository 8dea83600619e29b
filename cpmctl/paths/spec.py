"""Validated path definitions and their packing into ``(kind, params)`` for the kernels.

:class:`CirclePath` checks what the paper assumes but does not enforce (docs/paper-corrections.md#fig-3-frame):
the frame [Y_c1 Y_c2 Y_c3] must be orthonormal AND right-handed (Y_c3 = Y_c1 x Y_c2, det +1).
A frame that is not is refused with a :class:`~cpmctl.errors.PathError` naming the path and the
defect; it is never "fixed" silently (the paper's Fig. 3 caption frame is left-handed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cpmctl.errors import PathError
from cpmctl.paths import layout as L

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
        c = np.asarray(self.centre, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise path_error(self.name, "centre", f"must be 3 finite numbers [m], got {self.centre!r}")
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and self.radius > 0):
            raise path_error(self.name, "radius", f"must be > 0 m, got {self.radius!r}")
        if not math.isfinite(self.psi):
            raise path_error(self.name, "psi", f"must be finite, got {self.psi!r}")
        check_frame(self.name, self.frame)

    @property
    def period(self) -> float:
        """Arc length of the circle, 2 pi r [m]."""
        return 2.0 * math.pi * self.radius

    def params(self) -> np.ndarray:
        """The packed parameter vector (CIRCLE_LEN,) of :mod:`cpmctl.paths.layout`."""
        pp = np.zeros(L.CIRCLE_LEN)
        pp[L.C_CENTRE : L.C_CENTRE + 3] = self.centre
        pp[L.C_FRAME : L.C_FRAME + 9] = np.asarray(self.frame, dtype=float).reshape(9)
        pp[L.C_RADIUS] = self.radius
        pp[L.C_PSI] = self.psi
        return pp

    def point(self, arc: float) -> np.ndarray:
        """sigma (17) at arc position ``arc`` [m] (theta = arc / r): (4,) wrist position and pitch."""
        Y = np.asarray(self.frame, dtype=float)
        th = arc / self.radius
        p = np.asarray(self.centre) + self.radius * (math.cos(th) * Y[0] + math.sin(th) * Y[1])
        return np.array([p[0], p[1], p[2], self.psi])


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
