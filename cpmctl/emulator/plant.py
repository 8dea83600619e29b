"""The true CPM plant of a scenario: state, one-call-per-period integration, readable truth.

:class:`TruePlant` packs the scenario's true parameters once and advances the state one control
period per :meth:`TruePlant.step` call (a single numba call running all RK4 substeps, at
``plant.substeps`` per period, >= 5 kHz). The true joint state, the applied (clipped) voltages
and the true actuator extensions are always readable, for the status socket and for the
experiments, which measure the TRUE wrist path.
"""

from __future__ import annotations

import numpy as np

from cpmctl.config.emulator import EmulatorConfig
from cpmctl.config.robot import RobotParams
from cpmctl.emulator import actuator_motion, friction, self_lock, true_dynamics
from cpmctl.emulator import plant_layout as X
from cpmctl.emulator.self_lock import preload_anchors_k
from cpmctl.emulator.true_dynamics import advance_k, encoder_view_k, make_work, terms_k, total_energy_k
from cpmctl.emulator.true_params import pack_true_plant
from cpmctl.errors import ModelError
from cpmctl.model.actuators import actuator_maps_k
from cpmctl.model.kinematics import wrist_output_k
from cpmctl.model.layout import MOT_R, mot_index


def _vec4(x, what: str) -> np.ndarray:
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.shape != (4,):
        raise ModelError(f"TruePlant: {what} must have shape (4,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ModelError(f"TruePlant: {what} must be finite, got {a.tolist()}")
    return a


_layout_checked = False


def _check_layout() -> None:
    global _layout_checked
    if not _layout_checked:
        X.check_compiled_layout(actuator_motion.layout_seen_k, friction.layout_seen_k, self_lock.layout_seen_k,
                                true_dynamics.layout_seen_k)
        _layout_checked = True


class TruePlant:
    """The true plant: ``step(u)`` advances one control period with voltages u [V]."""

    def __init__(self, cfg: EmulatorConfig):
        _check_layout()
        self.cfg = cfg
        self.P, self.X, self.params = pack_true_plant(cfg)
        self.period = cfg.firmware.control_period
        self.substeps = cfg.plant.substeps
        self.h = self.period / self.substeps
        self.voltage_limit = float(self.X[X.VOLTAGE_LIMIT])
        self.waist_ratio = float(self.P[mot_index(0, MOT_R)])
        self._work = make_work(self.P)
        self._act = np.zeros((3, 3))
        self.x = np.zeros(X.STATE_LEN)
        self.lock_anchor = np.zeros(4)  # the self-locking drives' friction anchors [rad] (plant state)
        self.u_applied = np.zeros(4)
        self.limited_mask = 0
        self.cycles = 0
        self.encoder_view = self._work[14]  # [r_1 q_1 rad, d_2, d_3, d_4 m] after the last step
        self.reset(cfg.plant.initial_q)
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile) the period kernel now, on a scratch state, not in the first cycle."""
        x = self.x.copy()
        advance_k(x, x[:4].copy(), np.zeros(4), self.P, self.X, self.substeps, self.h, make_work(self.P))

    # --- state --------------------------------------------------------------------------------
    def reset(self, q, qd=(0.0, 0.0, 0.0, 0.0)) -> None:
        self.x[:4] = _vec4(q, "q")
        self.x[4:] = _vec4(qd, "qd")
        # the drives' contact springs start carrying the load at (q, q'), as after standing still
        w = self._work
        terms_k(self.x[:4], self.x[4:], self.P, self.X, w)
        preload_anchors_k(self.x[:4], w[15], w[5][1], self.lock_anchor, self.X, w[16])
        encoder_view_k(self.x, self.P, self._act, self._work[14])
        self.u_applied[:] = 0.0
        self.limited_mask = 0
        self.cycles = 0

    @property
    def q(self) -> np.ndarray:
        """True joint angles [rad] (a copy)."""
        return self.x[:4].copy()

    @property
    def qd(self) -> np.ndarray:
        """True joint velocities [rad/s] (a copy)."""
        return self.x[4:].copy()

    @property
    def time(self) -> float:
        """Plant time [s]: cycles x control period."""
        return self.cycles * self.period

    def step(self, u) -> int:
        """Advance one control period with voltages u (4,) [V], clipped at the voltage limit.

        Returns the clip mask (bit i set: axis i was limited). Hot path: no validation beyond
        the kernel's NaN handling (a NaN voltage applies 0 V and counts as limited).
        """
        u_arr = u if isinstance(u, np.ndarray) and u.dtype == np.float64 else np.asarray(u, dtype=np.float64)
        self.limited_mask = advance_k(self.x, self.lock_anchor, u_arr, self.P, self.X, self.substeps, self.h,
                                      self._work)
        self.u_applied[:] = self._work[12]
        self.encoder_view = self._work[14]
        self.cycles += 1
        return self.limited_mask

    # --- readable truth -------------------------------------------------------------------------
    def extensions(self) -> np.ndarray:
        """True actuator extensions d (3,) [m] of shoulder, elbow, wrist (true geometry, (14))."""
        a = self._act
        actuator_maps_k(self.x[:4], self.P, a[0], a[1], a[2])
        return a[0].copy()

    def actuator_slopes(self, q) -> np.ndarray:
        """l'(q) (3,) [m/rad] of the true actuators at q."""
        a = self._act
        actuator_maps_k(_vec4(q, "q"), self.P, a[0], a[1], a[2])
        return a[1].copy()

    def waist_motor_angle(self) -> float:
        """The waist motor-shaft angle r_1 q_1 [rad] (what the waist encoder reads)."""
        return self.waist_ratio * float(self.x[0])

    def wrist_output(self) -> np.ndarray:
        """h(q) (4,) at the TRUE q: wrist position [m] and pitch [rad]."""
        y = np.empty(4)
        wrist_output_k(self.x[:4], self.P, y)
        return y

    def energy(self, x=None) -> float:
        """Total mechanical energy [J] (kinetic incl. rotors, potential, end-stop springs, and for the
        plant's own state the drives' contact springs; a given x is taken with them relaxed)."""
        if x is None:
            return float(total_energy_k(self.x, self.lock_anchor, self.P, self.X, self._work))
        xx = np.ascontiguousarray(x, dtype=np.float64)
        return float(total_energy_k(xx, xx[:4].copy(), self.P, self.X, self._work))

    def terms(self, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, bias = C~ q' + G, A) of the TRUE plant at (q, q'), fresh arrays (tests, tools)."""
        w = make_work(self.P)
        terms_k(_vec4(q, "q"), _vec4(qd, "qd"), self.P, self.X, w)
        return w[6].copy(), w[7].copy(), w[8].copy()

    @property
    def true_params(self) -> RobotParams:
        return self.params


def make_plant(cfg: EmulatorConfig):
    """The scenario's plant engine: :class:`TruePlant` (native) or the independent pinocchio engine."""
    if cfg.plant.engine == "pinocchio":
        from cpmctl.emulator.engine_pinocchio import PinocchioPlant

        return PinocchioPlant(cfg)
    return TruePlant(cfg)
