"""The safety supervisor: THE fault codes, and the checks that raise them.

Every check that fails yields a :class:`FaultRecord` (code + reason naming the value and the
limit); the controller latches FAULT with it. What each fault does to the output:

  Category 0 (0 V and firmware DISABLE in the same cycle): the data or the actuators can no longer
    be trusted -- ENCODER_STALE, ENCODER_IMPLAUSIBLE, ENCODER_FAULT, FIRMWARE_FAULT, FIRMWARE_STATE,
    BUS_ERROR, TRANSPORT, LOOP_OVERRUN, LAW_FAULT, FOLLOWING_ERROR, STALL (the joint-space checks
    of :mod:`.motion_check`).
  Category 1 (controlled stop: the joint servo holds the pose reached for
    ``safety.controlled_stop_time``, then 0 V and DISABLE): sensors and actuators are fine but the
    motion is not -- JOINT_LIMIT, STROKE_LIMIT, PATH_DEVIATION, APPROACH_TIMEOUT, SINGULARITY.

The path-deviation check is LinuxCNC's following error on the transversal error: the distance of
the wrist to the path must stay below ``deviation_limit + deviation_per_speed * |speed ref|``. It is
generous during the initial approach from off the path: it arms only once the error first falls
below ``deviation_arm_fraction`` of the bound (so the overshoot of the approach does not trip it),
and ``approach_timeout`` bounds how long that may take.

The controller reads its inputs, computes and writes; it raises no fault itself: every
:class:`FaultRecord` comes from a method here, fed with what the cycle read (link and bus errors,
the estimator's verdict, the firmware's bits and state) and what the laws returned (flags, margin,
transversal error, the joint-space findings of :mod:`.motion_check`, the approach's failure).

Output saturation is not a fault; the controller counts it. Stale encoder data is judged by its
age in time and is a fault only while a mode drives the motors; while DISABLED it is a not-ready
condition (:attr:`Supervisor.not_ready`). docs/fault-policy.md gives every code's bound and default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from cpmctl.config.runtime import SafetyConfig
from cpmctl.control import layout as CL
from cpmctl.model.layout import ACT_DMAX, ACT_DMIN, act_index
from cpmctl.runtime.estimator import EST_NOT_NEWER, EST_OK
from cpmctl.runtime.firmware_session import fault_names
from firmware_protocol import DeviceState

JOINT_NAMES = ("waist", "shoulder", "elbow", "wrist")
SINGULAR_FLAGS = CL.F_SINGULAR | CL.F_CENTRE | CL.F_AUTHORITY  # a zero output for lack of authority
ACTUATOR_NAMES = ("shoulder", "elbow", "wrist")
LIMIT_ALLOWANCE = 0.01  # rad: how much further out than at entry a joint may go in HOLD / JOG
STROKE_ALLOWANCE = 0.0005  # m: the same for an actuator extension


def _widen(allow_lo, allow_hi, lo, hi, x, allowance) -> None:
    for i in range(len(x)):
        allow_lo[i] = min(lo[i], x[i] - allowance)
        allow_hi[i] = max(hi[i], x[i] + allowance)


def _joint_outside(q, i: int, lo, hi) -> str:
    """The line naming joint i, outside the limits [lo[i], hi[i]]."""
    return (f"{JOINT_NAMES[i]} joint q{i + 1} = {q[i]:.4f} rad is outside the soft limits "
            f"[{lo[i]:.4f}, {hi[i]:.4f}] rad")


def _check(allow_lo, allow_hi, lo, hi, x, allowance) -> int:
    """Ratchet widened limits in as x moves back inside (never out again); the first index
    outside, or -1."""
    for i in range(len(x)):
        if allow_lo[i] < lo[i]:
            allow_lo[i] = max(allow_lo[i], min(lo[i], x[i] - allowance))
        if allow_hi[i] > hi[i]:
            allow_hi[i] = min(allow_hi[i], max(hi[i], x[i] + allowance))
        if not allow_lo[i] <= x[i] <= allow_hi[i]:
            return i
    return -1


class FaultCode(IntEnum):
    ENCODER_STALE = 1  # no fresh encoder data for safety.stale_timeout while a mode drives the motors
    ENCODER_IMPLAUSIBLE = 2  # outside the stroke, rate too high, not finite
    ENCODER_FAULT = 3  # the firmware flags an encoder reading invalid
    JOINT_LIMIT = 4  # q outside the soft joint limits
    STROKE_LIMIT = 5  # an extension inside the stroke-end margin
    PATH_DEVIATION = 6  # following error: transversal error beyond the bound
    APPROACH_TIMEOUT = 7  # never came within the bound of the path
    SINGULARITY = 8  # beta (or J for PID) ill-conditioned, circle axis, lost actuator authority
    FIRMWARE_FAULT = 9  # the firmware latched fault bits
    FIRMWARE_STATE = 10  # the firmware is not ENABLED when it must be
    BUS_ERROR = 11  # CAN error frames, error-passive, bus-off, full transmit queue
    TRANSPORT = 12  # the link failed (I/O error, device gone)
    LOOP_OVERRUN = 13  # too many consecutive cycles that missed their deadline
    LAW_FAULT = 14  # the law produced no usable output (non-finite, IK failed, unknown path)
    FOLLOWING_ERROR = 15  # a joint lags its reference beyond min_ferror + ferror |q'_ref|
    STALL = 16  # a large command and no measured motion of a joint for safety.stall_time


CONTROLLED_STOP = frozenset({FaultCode.JOINT_LIMIT, FaultCode.STROKE_LIMIT, FaultCode.PATH_DEVIATION,
                             FaultCode.APPROACH_TIMEOUT, FaultCode.SINGULARITY})


@dataclass(frozen=True, slots=True)
class FaultRecord:
    code: FaultCode
    reason: str
    time: float  # s, controller clock

    @property
    def controlled_stop(self) -> bool:
        return self.code in CONTROLLED_STOP

    def as_dict(self) -> dict:
        return {"code": self.code.name, "number": int(self.code), "reason": self.reason,
                "time": round(self.time, 6), "stop": "controlled" if self.controlled_stop else "immediate"}


class Supervisor:
    """Stateful checks; each returns None or a FaultRecord."""

    def __init__(self, cfg: SafetyConfig, P: np.ndarray, joint_limits: np.ndarray, period: float,
                 voltage_limit: float | None = None, top_speeds=None):
        self.cfg = cfg
        self.period = period
        # the stale bound's drive fraction (stale_bound): |u| / voltage_limit, |q'| / the joint's top
        # speed at the voltage limit where it is slowest (cpmctl.config.physics.joint_top_speeds);
        # without them the bound is stale_timeout at every speed
        self.voltage_limit = voltage_limit
        self.top_speeds = None if top_speeds is None else np.asarray(top_speeds, dtype=float)
        tol = cfg.joint_limit_tolerance
        self.q_lo = np.asarray(joint_limits, dtype=float)[:, 0] - tol
        self.q_hi = np.asarray(joint_limits, dtype=float)[:, 1] + tol
        # the limits in force: the soft limits, or (HOLD / JOG entered outside them) widened to
        # the pose at entry and ratcheted back in as the joint returns (see allow_from)
        self.allow_lo = self.q_lo.copy()
        self.allow_hi = self.q_hi.copy()
        m = cfg.stroke_margin
        self.d_lo = np.array([P[act_index(k, ACT_DMIN)] + m for k in range(3)])
        self.d_hi = np.array([P[act_index(k, ACT_DMAX)] - m for k in range(3)])
        self.allow_d_lo = self.d_lo.copy()
        self.allow_d_hi = self.d_hi.copy()
        self.stale = 0  # consecutive cycles without a fresh encoder sample
        self.stale_age = 0.0  # s the encoder is blamed for: at most one period per cycle (see sample)
        self.stale_wall = 0.0  # s of controller time since the last fresh sample
        self.not_ready: str | None = None  # why a start / jog is refused now (stale data while idle)
        self.bus_errors = 0
        self.armed = False  # path-deviation check armed
        self.path_since = 0.0  # s, when the path run started
        self.max_stale = 0
        self.max_stale_age = 0.0

    # --- encoder freshness --------------------------------------------------------------------
    def sample(self, fresh: bool, now: float, gap: float, driving: bool, u=None, qd=None) -> FaultRecord | None:
        """Age the encoder data by the time since the last fresh sample, judged against
        ``safety.stale_timeout`` scaled by how fast the motors are driven (:meth:`stale_bound`).

        ``gap`` [s] is this cycle's ``now`` minus the previous cycle's. The firmware answers each
        voltage command, so in one cycle the encoder had one period to deliver: a gap longer than
        a period is the daemon's own lateness (its loop was not running, so it sent nothing to be
        answered) and is not blamed on the encoder. ``driving``: a mode applies voltages; then
        data older than the bound is an ENCODER_STALE fault. Otherwise (0 V, nothing commanded)
        it is a not-ready condition (:attr:`not_ready`) that clears with the next fresh sample."""
        if fresh:
            self.stale = 0
            self.stale_age = 0.0
            self.stale_wall = 0.0
            self.not_ready = None
            return None
        self.stale += 1
        if self.stale > self.max_stale:
            self.max_stale = self.stale
        self.stale_age += min(max(gap, 0.0), self.period)
        self.stale_wall += max(gap, 0.0)
        if self.stale_age > self.max_stale_age:
            self.max_stale_age = self.stale_age
        limit = self.cfg.stale_timeout
        if self.stale_age < limit - 1e-9:
            return None
        if driving:
            limit = self.stale_bound(u, qd)
            if self.stale_age < limit - 1e-9:
                return None
        own = self.stale_wall - self.stale_age
        why = (f"no fresh encoder data for {self.stale_age * 1e3:.1f} ms (limit {limit * 1e3:g} ms)"
               + (f"; {own * 1e3:.1f} ms more of the gap was the control loop's own lateness" if own > 1e-6 else ""))
        if driving:
            return FaultRecord(FaultCode.ENCODER_STALE, why, now)
        self.not_ready = why
        return None

    def stale_bound(self, u, qd) -> float:
        """The stale bound [s] while driving with the last command ``u`` [V] and velocity estimate
        ``qd`` [rad/s] (docs/fault-policy.md, "The stale bound and the drive").

        Blind, a joint moves at most as fast as its motor's steady state at the applied voltage
        ((13): B d' = K u, a fraction |u| / V of the top speed) or as it already moved, whichever
        is faster. With f the largest of these fractions over the joints, the data may be
        stale_timeout / f old before the blind travel exceeds what stale_timeout at top speed
        allows (2 mm of stroke in 20 ms), capped at stale_timeout_max (below the watchdog)."""
        cfg = self.cfg
        base, cap = cfg.stale_timeout, cfg.stale_timeout_max
        if cap <= base or u is None or self.voltage_limit is None:
            return base
        f = float(np.max(np.abs(u))) / self.voltage_limit
        if qd is not None and self.top_speeds is not None:
            f = max(f, float(np.max(np.abs(qd) / self.top_speeds)))
        return cap if f * cap <= base else base / f

    # --- soft limits ----------------------------------------------------------------------------
    def allow_from(self, q: np.ndarray, d: np.ndarray) -> None:
        """HOLD or JOG begins at (q, d), possibly outside the soft limits (e.g. the arm sagged
        while disabled): tolerate that excursion, not a larger one, so the operator can jog back."""
        _widen(self.allow_lo, self.allow_hi, self.q_lo, self.q_hi, q, LIMIT_ALLOWANCE)
        _widen(self.allow_d_lo, self.allow_d_hi, self.d_lo, self.d_hi, d, STROKE_ALLOWANCE)

    def strict(self) -> None:
        """The soft limits exactly (path modes)."""
        self.allow_lo[:] = self.q_lo
        self.allow_hi[:] = self.q_hi
        self.allow_d_lo[:] = self.d_lo
        self.allow_d_hi[:] = self.d_hi

    def outside(self, q: np.ndarray) -> str | None:
        """A line naming the first joint outside the soft limits, or None."""
        for i in range(4):
            if not self.q_lo[i] <= q[i] <= self.q_hi[i]:
                return _joint_outside(q, i, self.q_lo, self.q_hi)
        return None

    def limits(self, q: np.ndarray, d: np.ndarray, now: float) -> FaultRecord | None:
        """q (4,) against the joint limits in force, d (3,) against the stroke less the margin."""
        i = _check(self.allow_lo, self.allow_hi, self.q_lo, self.q_hi, q, LIMIT_ALLOWANCE)
        if i >= 0:
            return FaultRecord(FaultCode.JOINT_LIMIT, _joint_outside(q, i, self.allow_lo, self.allow_hi), now)
        lo, hi = self.allow_d_lo, self.allow_d_hi
        k = _check(lo, hi, self.d_lo, self.d_hi, d, STROKE_ALLOWANCE)
        if k >= 0:
            return FaultRecord(
                FaultCode.STROKE_LIMIT,
                f"{ACTUATOR_NAMES[k]} actuator extension {d[k] * 1e3:.3f} mm is outside the soft stroke "
                f"[{lo[k] * 1e3:.3f}, {hi[k] * 1e3:.3f}] mm", now)
        return None

    # --- path deviation (following error) -----------------------------------------------------
    def start_path(self, now: float) -> None:
        """A new path run: disarm the deviation check until the error first falls below the bound."""
        self.armed = False
        self.path_since = now

    def deviation_bound(self, speed_ref: float) -> float:
        return self.cfg.deviation_limit + self.cfg.deviation_per_speed * abs(speed_ref)

    def deviation(self, distance: float, speed_ref: float, now: float) -> FaultRecord | None:
        bound = self.deviation_bound(speed_ref)
        if not math.isfinite(distance):
            return FaultRecord(FaultCode.LAW_FAULT, "transversal error is not finite", now)
        if not self.armed:
            if distance < self.cfg.deviation_arm_fraction * bound:
                self.armed = True
                return None
            t = now - self.path_since
            if self.cfg.approach_timeout > 0.0 and t > self.cfg.approach_timeout:
                return FaultRecord(
                    FaultCode.APPROACH_TIMEOUT,
                    f"transversal error still {distance * 1e3:.1f} mm after {t:.1f} s "
                    f"(must fall below {bound * 1e3:.1f} mm within {self.cfg.approach_timeout:g} s)", now)
            return None
        if distance > bound:
            return FaultRecord(
                FaultCode.PATH_DEVIATION,
                f"transversal error {distance * 1e3:.2f} mm exceeds the bound {bound * 1e3:.2f} mm "
                f"({self.cfg.deviation_limit * 1e3:g} mm + {self.cfg.deviation_per_speed:g} s x "
                f"{abs(speed_ref) * 1e3:.0f} mm/s)", now)
        return None

    # --- singularity ----------------------------------------------------------------------------
    def margin(self, margin: float, what: str, now: float) -> FaultRecord | None:
        """The law's singularity margin (rcond_1 of beta, or of J for the PID baseline)."""
        if not margin >= self.cfg.singularity_margin_floor:
            return FaultRecord(
                FaultCode.SINGULARITY,
                f"singularity margin rcond_1({what}) = {margin:.3g} is below the floor "
                f"{self.cfg.singularity_margin_floor:g}", now)
        return None

    # --- bus errors -------------------------------------------------------------------------------
    def bus_error(self, detail: str, now: float) -> FaultRecord | None:
        self.bus_errors += 1
        if self.bus_errors >= self.cfg.max_bus_errors:
            return FaultRecord(FaultCode.BUS_ERROR, f"CAN bus error ({self.bus_errors}): {detail}", now)
        return None

    # --- loop overruns ----------------------------------------------------------------------------
    @staticmethod
    def overrun(late_cycles: int, limit: int, now: float) -> FaultRecord | None:
        """``late_cycles``: consecutive cycles that each missed a deadline (woke a period or more
        late, or ran past the next deadline), each counted once however many periods it skipped.
        The loop that persistently cannot keep its rate is the hazard; one long host stall is one
        late cycle (the firmware watchdog covers a stall longer than its timeout)."""
        if late_cycles >= limit:
            return FaultRecord(FaultCode.LOOP_OVERRUN,
                               f"{late_cycles} consecutive control cycles missed their deadline (limit {limit})", now)
        return None

    # --- what the cycle read ------------------------------------------------------------------
    @staticmethod
    def transport(link_error: str | None, now: float) -> FaultRecord | None:
        """The link failed (I/O error, device gone): ``link_error`` names how."""
        return FaultRecord(FaultCode.TRANSPORT, link_error, now) if link_error else None

    @staticmethod
    def encoder(code: int, est, now: float, what: str = "") -> FaultRecord | None:
        """The estimator's verdict on a sample (EST_*; a repeated sequence number is no fault)."""
        if code == EST_OK or code == EST_NOT_NEWER:
            return None
        return FaultRecord(FaultCode.ENCODER_IMPLAUSIBLE, what + est.describe_rejection(), now)

    @staticmethod
    def encoder_flags(flags, now: float) -> FaultRecord | None:
        """The firmware's per-axis encoder-invalid flags of a fresh encoder cycle."""
        if not (flags[0] or flags[1] or flags[2] or flags[3]):
            return None
        axes = ", ".join(n for n, b in zip(JOINT_NAMES, flags, strict=True) if b)
        return FaultRecord(FaultCode.ENCODER_FAULT, f"firmware flags the encoder of {axes} invalid", now)

    @staticmethod
    def firmware(fw_faults: int, state: int, now: float) -> FaultRecord | None:
        """The firmware's latched fault bits, or its FAULT state."""
        if fw_faults:
            return FaultRecord(FaultCode.FIRMWARE_FAULT,
                               f"firmware reports faults: {', '.join(fault_names(fw_faults))}", now)
        if state == DeviceState.FAULT:
            return FaultRecord(FaultCode.FIRMWARE_FAULT, "firmware is in FAULT", now)
        return None

    def firmware_state(self, fw, enabled_at: float, now: float) -> FaultRecord | None:
        """A driving mode: the firmware must be ENABLED within ``safety.enable_timeout`` of ENABLE."""
        if fw.state == DeviceState.ENABLED or not now - enabled_at > self.cfg.enable_timeout:
            return None
        st = fw.status
        why = "" if st is None else f"; last command result {st.cmd_result.name}"
        return FaultRecord(FaultCode.FIRMWARE_STATE,
                           f"firmware is {DeviceState(fw.state).name}, not ENABLED, "
                           f"{now - enabled_at:.3f} s after ENABLE (so since {now - fw.state_since:.3f} s, "
                           f"per its {fw.state_source or 'first report'}){why}", now)

    # --- what the laws returned ----------------------------------------------------------------
    def law_output(self, flags: int, law: str, what: str, diag, speed_ref: float, now: float) -> FaultRecord | None:
        """A path law's cycle: no output (SINGULARITY or LAW_FAULT), else its margin on ``what``
        (beta, or J(q_ref) for the PID) and the transversal error against the deviation bound."""
        if flags & CL.F_ZERO_OUTPUT:
            names = ", ".join(CL.flag_names(flags & CL.F_ZERO_OUTPUT))
            if flags & SINGULAR_FLAGS:
                return FaultRecord(FaultCode.SINGULARITY, f"the {law} law reports {names} "
                                   f"(margin {diag[CL.D_MARGIN]:.3g})", now)
            return FaultRecord(FaultCode.LAW_FAULT, f"the {law} law gave no output: {names}", now)
        return self.margin(diag[CL.D_MARGIN], what, now) or self.deviation(diag[CL.D_DISTANCE], speed_ref, now)

    @staticmethod
    def servo_output(nonfinite: bool, now: float) -> FaultRecord | None:
        """The joint servo's voltage is not finite."""
        return FaultRecord(FaultCode.LAW_FAULT, "the joint servo produced a non-finite voltage", now) \
            if nonfinite else None

    @staticmethod
    def motion(stalled: bool, detail: str, now: float) -> FaultRecord:
        """A finding of :mod:`.motion_check`: a joint stalls, or lags its reference."""
        return FaultRecord(FaultCode.STALL if stalled else FaultCode.FOLLOWING_ERROR, detail, now)

    @staticmethod
    def approach_failed(detail: str, now: float) -> FaultRecord:
        """The approach move did not reach the path in time (:mod:`.approach`)."""
        return FaultRecord(FaultCode.APPROACH_TIMEOUT, detail, now)

    def reset(self) -> None:
        """After ``reset``: the latched checks start afresh. The encoder data's age is a fact about
        the data, not a latch: it stays (a start stays refused until the data is fresh)."""
        self.bus_errors = 0
        self.armed = False
