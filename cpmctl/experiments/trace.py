"""What one experiment run records, per control cycle (arrays, SI units)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RunTrace:
    t: np.ndarray  # (n,) time since the start of the run [s]
    y: np.ndarray  # (n, 3) TRUE wrist position [m]
    yd: np.ndarray  # (n, 3) TRUE wrist velocity [m/s]
    pitch: np.ndarray  # (n,) TRUE end-effector pitch y4 [rad]
    u: np.ndarray  # (n, 4) voltages applied by the firmware [V]
    xi: np.ndarray  # (n, 6) transversal states the controller computed (20): [lam1, lam1', lam2, ...]
    mode: np.ndarray  # (n,) controller mode (cpmctl.runtime.modes)
