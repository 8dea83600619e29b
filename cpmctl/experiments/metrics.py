"""Metrics of one experiment run, computed from the TRUE plant's trajectory (pure NumPy, no I/O).

All inputs are SI; the metric names carry their display unit (mm, deg, V) as the JSON contract
of issue 7 asks. The circle is (o_c, Y = [Y_c1 Y_c2 Y_c3], r, psi) as in (16)-(17).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Circle:
    centre: np.ndarray  # o_c (3,) [m]
    frame: np.ndarray  # [Y_c1 Y_c2 Y_c3] as columns (3, 3)
    radius: float  # r [m]
    psi: float  # end-effector pitch [rad]

    def to_circle_frame(self, y: np.ndarray) -> np.ndarray:
        """y_c = T^-1(y) = Y^T (y - o_c), row-wise for y of shape (n, 3); inverse of (16)."""
        return (np.asarray(y) - self.centre) @ self.frame

    def transversal_distance(self, y: np.ndarray) -> np.ndarray:
        """Euclidean distance [m] from each wrist position to the nearest point of the circle."""
        yc = self.to_circle_frame(y)
        rho = np.hypot(yc[:, 0], yc[:, 1])
        return np.hypot(rho - self.radius, yc[:, 2])

    def inside_depth(self, y: np.ndarray) -> np.ndarray:
        """How far [m] inside the cylinder of radius r (toward its axis) each point is; 0 outside."""
        yc = self.to_circle_frame(y)
        return np.maximum(0.0, self.radius - np.hypot(yc[:, 0], yc[:, 1]))

    def tangential_speed(self, y: np.ndarray, yd: np.ndarray) -> np.ndarray:
        """Speed [m/s] along the circle's direction of travel (counter-clockwise about Y_c3)."""
        yc = self.to_circle_frame(y)
        vc = np.asarray(yd) @ self.frame
        rho = np.maximum(np.hypot(yc[:, 0], yc[:, 1]), 1e-12)
        return (yc[:, 0] * vc[:, 1] - yc[:, 1] * vc[:, 0]) / rho


def run_metrics(
    circle: Circle,
    t: np.ndarray,
    y: np.ndarray,
    yd: np.ndarray,
    pitch: np.ndarray,
    u: np.ndarray,
    speed_ref: float,
    settle_s: float,
) -> dict:
    """The METRICS object of issue 7 from sampled true outputs.

    t (n,) [s]; y, yd (n, 3) wrist position [m] and velocity [m/s]; pitch (n,) y4 [rad];
    u (n, 4) applied voltages [V]; speed_ref eta_2^2ref [m/s]; settle_s: metrics of the
    converged behaviour use only t >= t[0] + settle_s.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError("run_metrics needs at least two samples")
    after = t >= t[0] + settle_s
    if not np.any(after):
        raise ValueError(f"the run ({t[-1] - t[0]:.3g} s) is shorter than the settle time {settle_s:g} s")
    dist = circle.transversal_distance(y)
    speed = circle.tangential_speed(y, yd)
    u = np.asarray(u, dtype=float)
    duration = t[-1] - t[0]
    return {
        "settle_s": float(settle_s),
        "transversal_max_mm": float(1e3 * dist[after].max()),
        "transversal_rms_mm": float(1e3 * np.sqrt(np.mean(dist[after] ** 2))),
        "psi_max_deg": float(np.degrees(np.abs(np.asarray(pitch)[after] - circle.psi).max())),
        "speed_rms_error_mm_s": float(1e3 * np.sqrt(np.mean((speed[after] - speed_ref) ** 2))),
        "inside_cylinder_max_mm": float(1e3 * circle.inside_depth(y).max()),
        "voltage_tv_V_per_s": float(np.abs(np.diff(u, axis=0)).sum() / duration),
        "voltage_rms_V": float(np.sqrt(np.mean(u**2))),
        "voltage_max_V": float(np.abs(u).max()),
        "duration_s": float(duration),
    }
