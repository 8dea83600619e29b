"""Metrics of one experiment run, computed from the TRUE plant's trajectory (pure NumPy, no I/O).

All inputs are SI; the metric names carry their display unit (mm, deg, V) as the JSON contract
of issue 7 asks. The path is a path spec (:mod:`cpmctl.paths.registry`: circle (16)-(17),
ellipse), whose own geometry gives the distance, the depth inside its cylinder and the speed
along it.
"""

from __future__ import annotations

import numpy as np


def run_metrics(
    path,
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
    dist = path.transversal_distance(y)
    speed = path.tangential_speed(y, yd)
    u = np.asarray(u, dtype=float)
    duration = t[-1] - t[0]
    return {
        "settle_s": float(settle_s),
        "transversal_max_mm": float(1e3 * dist[after].max()),
        "transversal_rms_mm": float(1e3 * np.sqrt(np.mean(dist[after] ** 2))),
        "psi_max_deg": float(np.degrees(np.abs(np.asarray(pitch)[after] - path.psi).max())),
        "speed_rms_error_mm_s": float(1e3 * np.sqrt(np.mean((speed[after] - speed_ref) ** 2))),
        "inside_cylinder_max_mm": float(1e3 * path.inside_depth(y).max()),
        "voltage_tv_V_per_s": float(np.abs(np.diff(u, axis=0)).sum() / duration),
        "voltage_rms_V": float(np.sqrt(np.mean(u**2))),
        "voltage_max_V": float(np.abs(u).max()),
        "duration_s": float(duration),
    }
