"""Python holders for the per-cycle kernels: preallocated arrays plus ONE kernel call per step.

The daemon may call the kernels itself with its own arrays; these classes only bundle them::

    ctl = PathFollower(model.P, path, gains)      # gains from ControlConfig.tfl_gains(...)
    flags = ctl.step(q, qd, dt)                   # ctl.u (4,) [V], ctl.diag (DIAG_LEN,)

``step`` does no validation (it is the hot path): q and qd must be float64 (4,) arrays.
"""

from __future__ import annotations

import numpy as np

from cpmctl.control import layout as L
from cpmctl.control.pid import pid_track_step_k
from cpmctl.control.tfl import path_follow_step_k


class _KernelController:
    _kernel = None
    _state_len = 0
    _gains_len = 0
    _speed_index = 0  # where the packed gains hold eta_2^2ref

    def __init__(self, P: np.ndarray, path, gains: np.ndarray):
        gains = np.ascontiguousarray(gains, dtype=np.float64)
        if gains.shape != (self._gains_len,):
            raise ValueError(f"gains: expected shape ({self._gains_len},), got {gains.shape}")
        self.P = np.ascontiguousarray(P, dtype=np.float64)
        self.path = path
        self.path_kind = int(path.kind)
        self.path_params = np.ascontiguousarray(path.params(), dtype=np.float64)
        self.gains = gains
        self.state = np.zeros(self._state_len)
        self.work = np.zeros(L.WORK_LEN)
        self.u = np.zeros(4)
        self.diag = np.zeros(L.DIAG_LEN)

    @property
    def speed_ref(self) -> float:
        """eta_2^2ref now [m/s]: held once, in the packed gains the kernel reads (what STOPPING ramps)."""
        return float(self.gains[self._speed_index])  # a Python float: numpy scalar arithmetic is slower

    @speed_ref.setter
    def speed_ref(self, v: float) -> None:
        self.gains[self._speed_index] = v

    def reset(self) -> None:
        """Forget the integrators and the arc position (the next step starts afresh)."""
        self.state[:] = 0.0

    def step(self, q: np.ndarray, qd: np.ndarray, dt: float) -> int:
        """One control cycle; writes self.u [V] and self.diag; returns the flags (layout.F_*)."""
        return self._kernel(
            q, qd, dt, self.P, self.path_kind, self.path_params, self.gains, self.state, self.work,
            self.u, self.diag,
        )


class PathFollower(_KernelController):
    """The TFL path follower (22) with the tangential PI (24) and K xi or the robust law (27)."""

    _kernel = staticmethod(path_follow_step_k)
    _state_len = L.TFL_STATE_LEN
    _gains_len = L.TFL_GAINS_LEN
    _speed_index = L.G_SPEED_REF


class PidTracker(_KernelController):
    """The independent-joint PID trajectory-tracking baseline."""

    _kernel = staticmethod(pid_track_step_k)
    _state_len = L.PID_STATE_LEN
    _gains_len = L.PID_GAINS_LEN
    _speed_index = L.PG_SPEED_REF

    def start_at(self, arc: float) -> None:
        """Start the reference at arc position ``arc`` [m] instead of the measured projection."""
        self.state[L.PS_ARC_REF] = arc
        self.state[L.PS_REF_STARTED] = 1.0
