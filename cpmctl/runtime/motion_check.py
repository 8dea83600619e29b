"""Following-error and stall detection in joint space, for every mode that drives the motors.

Two checks per joint i, each cycle (docs/fault-policy.md gives the reasoning and the defaults):

* FOLLOWING ERROR (modes with a joint reference: HOLD, JOG, TRAJECTORY), LinuxCNC's
  ``min_ferror + ferror * |v|``:  |q_ref,i - q_i| > following_error_min + following_error_per_speed *
  |q'_ref,i|.  After each mode change it arms once every joint first came within
  ``deviation_arm_fraction`` of ``following_error_min`` (the PID's approach from off the path),
  as the path-deviation check does.
* STALL (every driving mode, PATH and STOPPING included, where the TFL law has no joint reference):
  the part of the command that asks for motion, |u_i - u_g,i| with u_g = A(q)^-1 G(q) the voltage
  that holds the arm still against gravity in the nominal model (15), is at least
  ``stall_voltage`` while the measured joint speed |q'_i| stays below ``stall_speed``, for
  ``stall_time`` without a break. A frozen or jammed encoder, a seized joint or an end stop.

Both end in an immediate fault (0 V, latched): the sensor or the joint can no longer be trusted,
so a controlled stop on the same sensor would be no stop at all. Math only: no I/O, allocates nothing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cpmctl.config.runtime import SafetyConfig
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.actuators import actuator_maps_k
from cpmctl.model.layout import MOT_K, MOT_R, MOT_RHO, N_ACTUATORS, mot_index
from cpmctl.model.rigid_body import rb_gravity
from cpmctl.runtime.supervisor import JOINT_NAMES

# --- parameters C ----------------------------------------------------------------------------------
C_FERR_MIN = 0  # [rad]
C_FERR_PER_SPEED = 1  # [s]
C_STALL_VOLTAGE = 2  # [V]
C_STALL_SPEED = 3  # [rad/s]
C_STALL_TIME = 4  # [s]
C_ARM_FRACTION = 5  # TRAJECTORY: arm once every |e_i| < this * bound_i
C_LEN = 6

# --- state S ----------------------------------------------------------------------------------------
S_TIMER = 0  # (4) s of stall so far, per joint
S_ARMED = 4  # 1.0 once the following-error check is armed
S_JOINT = 5  # joint of the last finding
S_VALUE = 6  # |e| [rad] or |u - u_g| [V]
S_BOUND = 7  # the bound [rad] or |q'| [rad/s]
S_UG = 8  # (4) u_g of this cycle [V]
S_PEAK = 12  # the largest |e_i| / bound_i seen while armed (how close normal motion comes)
S_MAX_TIMER = 13  # the longest stall timer seen [s] (how close normal motion comes)
S_LEN = 14

# --- work ---------------------------------------------------------------------------------------------
W_G = 0  # (4) G(q)
W_ACT = 4  # (3,3) l, l', l''
W_LEN = 13

MC_OK = 0
MC_FOLLOWING = 1
MC_STALL = 2


@njit(cache=True)
def hold_voltage_k(q, P, work, out):
    """u_g = A(q)^-1 G(q) (15) at q' = 0: the volts that hold the arm still against gravity."""
    g = work[W_G : W_G + 4]
    act = work[W_ACT : W_ACT + 9].reshape((3, 3))
    rb_gravity(q, P, g)
    actuator_maps_k(q, P, act[0], act[1], act[2])
    out[0] = g[0] / (P[mot_index(0, MOT_R)] * P[mot_index(0, MOT_K)])
    for k in range(N_ACTUATORS):
        j = k + 1
        a = P[mot_index(j, MOT_R)] * P[mot_index(j, MOT_RHO)] * P[mot_index(j, MOT_K)] * act[1, k]
        out[j] = g[j] / a


@njit(cache=True)
def motion_check_k(q, qd, q_ref, qd_ref, has_ref, u, dt, P, C, S, work):
    """One cycle of both checks; returns MC_* (S_JOINT, S_VALUE, S_BOUND name the finding).

    has_ref: the mode has a joint reference (following error applies). After every mode change
    the following error arms only once every joint first came within C_ARM_FRACTION of the
    standstill bound C_FERR_MIN:
    at once when the reference starts at the measured pose (HOLD after a path law, JOG from rest);
    after the PID's approach from off the path; never when HOLD takes over a jog's reference that a
    frozen reading left behind (the stall check covers that case)."""
    if has_ref:
        if S[S_ARMED] == 0.0:
            inside = True
            for i in range(4):  # against the standstill bound: a spike of q'_ref must not arm it
                if not abs(q_ref[i] - q[i]) < C[C_ARM_FRACTION] * C[C_FERR_MIN]:
                    inside = False
            if inside:
                S[S_ARMED] = 1.0
        if S[S_ARMED] != 0.0:
            for i in range(4):
                bound = C[C_FERR_MIN] + C[C_FERR_PER_SPEED] * abs(qd_ref[i])
                e = abs(q_ref[i] - q[i])
                if e / bound > S[S_PEAK]:
                    S[S_PEAK] = e / bound
                if not e <= bound:  # also catches a non-finite error
                    S[S_JOINT] = i
                    S[S_VALUE] = e
                    S[S_BOUND] = bound
                    return MC_FOLLOWING
    ug = S[S_UG : S_UG + 4]
    hold_voltage_k(q, P, work, ug)
    for i in range(4):
        push = abs(u[i] - ug[i])
        if push >= C[C_STALL_VOLTAGE] and abs(qd[i]) < C[C_STALL_SPEED]:
            S[S_TIMER + i] += dt
            if S[S_TIMER + i] > S[S_MAX_TIMER]:
                S[S_MAX_TIMER] = S[S_TIMER + i]
            if S[S_TIMER + i] >= C[C_STALL_TIME] - 1e-9:
                S[S_JOINT] = i
                S[S_VALUE] = push
                S[S_BOUND] = abs(qd[i])
                return MC_STALL
        else:
            S[S_TIMER + i] = 0.0
    return MC_OK


def pack_motion_check(cfg: SafetyConfig) -> np.ndarray:
    C = np.zeros(C_LEN)
    C[C_FERR_MIN] = cfg.following_error_min
    C[C_FERR_PER_SPEED] = cfg.following_error_per_speed
    C[C_STALL_VOLTAGE] = cfg.stall_voltage
    C[C_STALL_SPEED] = cfg.stall_speed
    C[C_STALL_TIME] = cfg.stall_time
    C[C_ARM_FRACTION] = cfg.deviation_arm_fraction
    return C


class MotionCheck:
    """Stateful wrapper: ``check(...)`` per driving cycle, ``restart()`` on every mode change."""

    def __init__(self, cfg: SafetyConfig, P: np.ndarray):
        self.cfg = cfg
        self.P = P
        self.C = pack_motion_check(cfg)
        self.S = np.zeros(S_LEN)
        self.work = np.zeros(W_LEN)

    @property
    def max_timer(self) -> float:
        """The longest stall timer seen [s] (status; how close normal motion comes to stall_time)."""
        return float(self.S[S_MAX_TIMER])

    def restart(self) -> None:
        """A new mode or reference: disarm the following error, clear the stall timers."""
        self.S[S_TIMER : S_TIMER + 4] = 0.0
        self.S[S_ARMED] = 0.0

    def check(self, q, qd, q_ref, qd_ref, has_ref: bool, u, dt: float) -> int:
        return motion_check_k(q, qd, q_ref, qd_ref, has_ref, u, dt, self.P, self.C, self.S, self.work)

    def describe(self, code: int) -> str:
        """One line naming the joint, the value and the bound of the last finding."""
        S, cfg = self.S, self.cfg
        i = int(S[S_JOINT])
        name = f"{JOINT_NAMES[i]} joint q{i + 1}"
        if code == MC_FOLLOWING:
            return (f"{name} following error {S[S_VALUE]:.4f} rad exceeds the bound {S[S_BOUND]:.4f} rad "
                    f"({cfg.following_error_min:g} rad + {cfg.following_error_per_speed:g} s x |q'_ref|)")
        return (f"{name} stalled: {S[S_VALUE]:.1f} V beyond its gravity-hold voltage for {cfg.stall_time:g} s "
                f"(limit {cfg.stall_voltage:g} V) with |q'| = {S[S_BOUND]:.3f} rad/s "
                f"(below {cfg.stall_speed:g} rad/s): frozen encoder or jammed joint")


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
