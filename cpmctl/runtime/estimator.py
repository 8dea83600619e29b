"""Encoders -> joint angles q and filtered joint velocities q' (paper Sec. V: "the inverse mapping
of (14), l_i^-1, is used to retrieve the states x_c ... the derivative of x_c is numerically
computed to retrieve the x_v states").

Per sample, before any conversion, the plausibility checks:
  * the sequence number advances (firmware_protocol.sequence.is_newer, mod 2^8; otherwise the
    sample is not fresh);
  * each extension d_i lies inside the actuator stroke, within a tolerance;
  * each rate |d_i(k) - d_i(k-1)| / dt and |q1(k) - q1(k-1)| / dt is bounded.
A sample that fails is not used (q and q' keep their last values) and the reason is reported.

Conversion: q1 = (waist motor-shaft angle) / r_1 (worm gear), q_{2..4} = l^-1(d) of (14).
Velocity: first-order low-pass of the finite difference, exactly discretised for the sample
interval dt (the time between the voltage commands the samples answer, which the firmware
samples on; without those times, the sequence gap times the period):  q'_f += (1 - exp(-dt / tau)) (dq/dt - q'_f),
tau = 1 / (2 pi f_c). Note that one 2 um encoder count per 1 ms cycle is 2 mm/s of d' noise:
the cutoff trades that noise against phase lag.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cpmctl.config.runtime import EstimatorConfig
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.actuators import joint_angles_from_extension_k
from cpmctl.model.layout import ACT_DMAX, ACT_DMIN, MOT_R, act_index, mot_index
from firmware_protocol.messages import SEQ_BITS
from firmware_protocol.sequence import is_newer, seq_distance

# --- the packed estimator parameters E --------------------------------------------------------
E_PERIOD = 0  # control period [s]
E_TAU = 1  # low-pass time constant [s]
E_STROKE_TOL = 2  # [m]
E_MAX_EXT_RATE = 3  # [m/s]
E_MAX_WAIST_RATE = 4  # [rad/s] (joint)
E_LEN = 5

# --- the estimator state S (ES_: not the path laws' state of cpmctl.control.layout) --------------
ES_Q = 0  # (4) q [rad]
ES_QD = 4  # (4) filtered q' [rad/s]
ES_RAW = 8  # (4) the last accepted raw reading (motor angle [rad], d2, d3, d4 [m])
ES_STARTED = 12  # 1.0 once a sample was accepted
ES_BAD_AXIS = 13  # axis (0..3) of the last rejected sample, -1 if none
ES_BAD_VALUE = 14  # the offending value (extension [m] or rate [m/s | rad/s])
ES_LEN = 15

# --- result codes -----------------------------------------------------------------------------
EST_OK = 0
EST_STROKE = 1  # an extension outside the stroke (+ tolerance)
EST_RATE = 2  # a rate above its bound
EST_NONFINITE = 3  # a reading that is not a finite number
EST_NOT_NEWER = 4  # the sequence number did not advance (set by the wrapper, not the kernel)
EST_NAMES = {EST_OK: "ok", EST_STROKE: "outside stroke", EST_RATE: "rate too high",
             EST_NONFINITE: "not finite", EST_NOT_NEWER: "sequence number did not advance"}

AXES = ("waist", "shoulder", "elbow", "wrist")


@njit(cache=True)
def estimate_k(raw, dt, P, E, S, dtmp, qtmp):
    """Check and convert one encoder sample; update S. Returns an EST_* code. Allocates nothing.

    raw (4,): waist motor-shaft angle [rad], extensions d2, d3, d4 [m]. dt: time since the
    previously accepted sample [s] (> 0). dtmp, qtmp: (3,) scratch.
    """
    for i in range(4):
        if not math.isfinite(raw[i]):
            S[ES_BAD_AXIS] = i
            S[ES_BAD_VALUE] = 0.0
            return EST_NONFINITE
    tol = E[E_STROKE_TOL]
    for k in range(3):
        d = raw[k + 1]
        if d < P[act_index(k, ACT_DMIN)] - tol or d > P[act_index(k, ACT_DMAX)] + tol:
            S[ES_BAD_AXIS] = k + 1
            S[ES_BAD_VALUE] = d
            return EST_STROKE
    r1 = P[mot_index(0, MOT_R)]
    started = S[ES_STARTED] != 0.0
    if started:
        rate = abs(raw[0] - S[ES_RAW]) / r1 / dt
        if rate > E[E_MAX_WAIST_RATE]:
            S[ES_BAD_AXIS] = 0
            S[ES_BAD_VALUE] = rate
            return EST_RATE
        for k in range(1, 4):
            rate = abs(raw[k] - S[ES_RAW + k]) / dt
            if rate > E[E_MAX_EXT_RATE]:
                S[ES_BAD_AXIS] = k
                S[ES_BAD_VALUE] = rate
                return EST_RATE
    # conversion: q1 = motor angle / r_1, q_{2..4} = l^-1(d) (14)
    for k in range(3):
        dtmp[k] = raw[k + 1]
    joint_angles_from_extension_k(dtmp, P, qtmp)
    q1 = raw[0] / r1
    a = 1.0 - math.exp(-dt / E[E_TAU]) if started else 0.0
    for i in range(4):
        qi = q1 if i == 0 else qtmp[i - 1]
        if started:
            fd = (qi - S[ES_Q + i]) / dt  # finite difference
            S[ES_QD + i] += a * (fd - S[ES_QD + i])  # first-order low-pass
        else:
            S[ES_QD + i] = 0.0
        S[ES_Q + i] = qi
        S[ES_RAW + i] = raw[i]
    S[ES_STARTED] = 1.0
    S[ES_BAD_AXIS] = -1.0
    return EST_OK


def pack_estimator(cfg: EstimatorConfig, period: float) -> np.ndarray:
    E = np.zeros(E_LEN)
    E[E_PERIOD] = period
    E[E_TAU] = 1.0 / (2.0 * math.pi * cfg.velocity_cutoff_hz)
    E[E_STROKE_TOL] = cfg.stroke_tolerance
    E[E_MAX_EXT_RATE] = cfg.max_extension_rate
    E[E_MAX_WAIST_RATE] = cfg.max_waist_rate
    return E


class Estimator:
    """Stateful wrapper: ``update(seq, position)`` per fresh encoder cycle; ``q``, ``qd`` views."""

    def __init__(self, P: np.ndarray, cfg: EstimatorConfig, period: float, seq_bits: int = SEQ_BITS):
        self.P = P
        self.E = pack_estimator(cfg, period)
        self.S = np.zeros(ES_LEN)
        self.S[ES_BAD_AXIS] = -1.0
        self.q = self.S[ES_Q : ES_Q + 4]
        self.qd = self.S[ES_QD : ES_QD + 4]
        self._raw = np.zeros(4)
        self._dtmp = np.zeros(3)
        self._qtmp = np.zeros(3)
        self.seq_bits = seq_bits
        self.last_seq: int | None = None
        self.last_time: float | None = None
        self.last_code = EST_OK
        self.rejected = 0

    @property
    def started(self) -> bool:
        return self.S[ES_STARTED] != 0.0

    def reset(self) -> None:
        """Forget the history (after a fault or a transport restart): the next sample is taken as is."""
        self.S[:] = 0.0
        self.S[ES_BAD_AXIS] = -1.0
        self.last_seq = None
        self.last_time = None

    def update(self, seq: int, position, sampled_at: float | None = None) -> int:
        """Check and take one sample; returns an EST_* code (EST_OK when q, q' were updated).

        ``sampled_at`` [s]: when the sample was taken (the send time of the voltage command it
        answers); the interval to the previous sample then comes from the clock, so a loop that
        stalled does not make a normal motion look like an implausible jump."""
        if self.last_seq is None:
            gap = 1
        else:
            if not is_newer(seq, self.last_seq, self.seq_bits):
                self.last_code = EST_NOT_NEWER
                self.rejected += 1
                return EST_NOT_NEWER
            gap = seq_distance(seq, self.last_seq, self.seq_bits)
        raw = self._raw
        raw[0], raw[1], raw[2], raw[3] = position
        dt = gap * self.E[E_PERIOD]
        last = self.last_time
        if sampled_at is not None and last is not None and sampled_at - last > 0.0:
            dt = sampled_at - last
        code = estimate_k(raw, dt, self.P, self.E, self.S, self._dtmp, self._qtmp)
        self.last_code = code
        if code == EST_OK:
            self.last_seq = seq
            self.last_time = sampled_at
        else:
            self.rejected += 1
        return code

    def describe_rejection(self) -> str:
        """One line naming what was wrong with the last rejected sample."""
        code = self.last_code
        if code == EST_NOT_NEWER:
            return f"encoder sequence number did not advance (last accepted {self.last_seq})"
        axis = int(self.S[ES_BAD_AXIS])
        name = AXES[axis] if 0 <= axis < 4 else "?"
        value = self.S[ES_BAD_VALUE]
        if code == EST_STROKE:
            k = axis - 1
            lo, hi = self.P[act_index(k, ACT_DMIN)], self.P[act_index(k, ACT_DMAX)]
            return (f"{name} extension {value * 1e3:.3f} mm is outside the stroke "
                    f"[{lo * 1e3:g}, {hi * 1e3:g}] mm (+- {self.E[E_STROKE_TOL] * 1e3:g} mm)")
        if code == EST_RATE:
            if axis == 0:
                return f"waist rate {value:.3g} rad/s exceeds {self.E[E_MAX_WAIST_RATE]:g} rad/s"
            return f"{name} extension rate {value:.3g} m/s exceeds {self.E[E_MAX_EXT_RATE]:g} m/s"
        if code == EST_NONFINITE:
            return f"{name} reading is not a finite number"
        return "ok"


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
