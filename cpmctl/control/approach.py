"""The approach governor's math: a joint-space move from the pose at ``start`` to the nearest
point of the path, as a bounded-speed, bounded-acceleration reference for the joint servo.

Why a joint-space move (docs/approach.md): the transversal coordinates of TFL are only valid
near the path -- pi (19) is undefined on the circle's axis and beta loses conditioning away from
the circle -- and a saturated transversal reference would still ask the arm to slide along the
cylinder and plane surfaces of (18) rather than move straight. In joint space the move is a
straight line between two poses inside the (box-shaped) joint limits, so every pose on it is
inside them too, and its speed is known in closed form.

    target   y* = the path point nearest the wrist (the path spec's nearest_point: for a circle the
                  radial projection onto its plane; on its axis, where that is undefined,
                  sigma(0) = o_c + r Y_c1), pitch psi
             q* = IK(y*) on the model's elbow branch (closed form, cpmctl.model.kinematics)
    line     q(s) = q0 + s dq,  dq = q* - q0,  s in [0, 1]
    profile  s(tau): a trapezoid in s' with raised-cosine blends of length Ta (continuous
             acceleration, bounded jerk):
                 0 <= tau < Ta:      s' = (V/2)(1 - cos(pi tau / Ta))
                 Ta <= tau < T - Ta: s' = V
                 the last Ta mirrored;  T = 1/V + Ta,  max s'' = pi V / (2 Ta)
    bounds   joint i:  |dq_i| V <= max_joint_velocity_i,  |dq_i| pi V / (2 Ta) <= max_joint_acceleration_i
             wrist:    max_s |J_h(q(s)) dq|_{1:3} V <= max_wrist_speed   (sampled, J_h = dh/dq)

The wrist speed along the move is exactly |J_h(q(s)) dq| s' (q' = dq s'), so sampling s bounds
it; APPROACH_SAMPLES points plus the margin WRIST_MARGIN cover what lies between the samples.

Plan vector (PLAN_LEN,): q0 (4), dq (4), V [1/s], Ta [s], T [s]. No I/O here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cpmctl.errors import CpmError
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.kinematics import inverse_kinematics_k, output_jacobian_k

PL_Q0 = 0
PL_DQ = 4
PL_V = 8  # cruise rate of s [1/s]
PL_TA = 9  # blend time [s]
PL_T = 10  # duration [s]
PLAN_LEN = 11

APPROACH_SAMPLES = 64  # points along the line where the wrist speed factor is evaluated
WRIST_MARGIN = 1.02  # on the sampled maximum (the factor is smooth in s)
MIN_BLEND_S = 0.05  # s: the shortest blend (keeps the jerk of tiny moves finite)


class ApproachError(CpmError):
    """The approach cannot be planned (target out of reach or outside the joint limits)."""


def target_pose(y_star: np.ndarray, psi: float, P: np.ndarray, elbow_sign: float) -> np.ndarray:
    """q* = IK([y*, psi]); raises ApproachError when the point is out of reach."""
    q = np.zeros(4)
    status = inverse_kinematics_k(np.r_[np.asarray(y_star, float)[:3], psi], P, float(elbow_sign), q)
    if status != 0:
        why = "out of reach" if status == 1 else "on the waist axis"
        raise ApproachError(f"the nearest path point {np.round(y_star, 4).tolist()} m is {why}")
    return q


def wrist_speed_factor(q0: np.ndarray, dq: np.ndarray, P: np.ndarray, samples: int = APPROACH_SAMPLES) -> float:
    """max over s in [0, 1] of |J_h(q0 + s dq) dq|_{1:3} [m]: the wrist speed per unit s'."""
    J = np.zeros((4, 4))
    best = 0.0
    for s in np.linspace(0.0, 1.0, samples):
        output_jacobian_k(q0 + s * dq, P, J)
        best = max(best, float(np.linalg.norm(J[:3] @ dq)))
    return best


def plan_move(q0, q_target, P, max_joint_velocity, max_joint_acceleration, max_wrist_speed) -> np.ndarray:
    """The plan vector of a move q0 -> q_target within the bounds (see the module docstring)."""
    q0 = np.asarray(q0, dtype=float)
    dq = np.asarray(q_target, dtype=float) - q0
    vmax = np.asarray(max_joint_velocity, dtype=float)
    amax = np.asarray(max_joint_acceleration, dtype=float)
    mag = np.abs(dq)
    plan = np.zeros(PLAN_LEN)
    plan[PL_Q0 : PL_Q0 + 4] = q0
    plan[PL_DQ : PL_DQ + 4] = dq
    if not np.any(mag > 0.0):
        plan[PL_V] = 1.0 / MIN_BLEND_S
        plan[PL_TA] = MIN_BLEND_S
        plan[PL_T] = 2.0 * MIN_BLEND_S
        return plan
    V = float(np.min(vmax / np.maximum(mag, 1e-300)))
    wf = wrist_speed_factor(q0, dq, P) * WRIST_MARGIN
    if wf > 0.0:
        V = min(V, max_wrist_speed / wf)
    k = float(np.max(mag / amax))  # max s'' <= 1/k keeps every joint within its acceleration
    ta = max(MIN_BLEND_S, math.pi * V * k / 2.0)
    if V * ta > 1.0:  # too short to cruise: the largest V whose two blends fit in s = 1
        v_short = 1.0 / MIN_BLEND_S
        V = v_short if math.pi * v_short * k / 2.0 <= MIN_BLEND_S else math.sqrt(2.0 / (math.pi * k))
        ta = max(MIN_BLEND_S, math.pi * V * k / 2.0)
    plan[PL_V] = V
    plan[PL_TA] = ta
    plan[PL_T] = 1.0 / V + ta
    return plan


@njit(cache=True)
def profile_k(plan, tau):
    """(s, s', s'') of the blended trapezoid at time tau [s] into the move."""
    V = plan[PL_V]
    ta = plan[PL_TA]
    T = plan[PL_T]
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= T:
        return 1.0, 0.0, 0.0
    w = math.pi / ta
    if tau < ta:
        sn = math.sin(w * tau)
        return 0.5 * V * (tau - sn / w), 0.5 * V * (1.0 - math.cos(w * tau)), 0.5 * V * w * sn
    if tau <= T - ta:
        return 0.5 * V * ta + V * (tau - ta), V, 0.0
    r = T - tau
    return 1.0 - 0.5 * V * (r - math.sin(w * r) / w), 0.5 * V * (1.0 - math.cos(w * r)), -0.5 * V * w * math.sin(w * r)


@njit(cache=True)
def reference_k(plan, tau, rate, rate_dot, q_ref, qd_ref, qdd_ref):
    """The reference at tau, where tau advances at ``rate`` in [0, 1] (1: as planned; a stop ramps
    it to 0 at ``rate_dot`` [1/s]):
        q_ref = q0 + s(tau) dq,  q'_ref = dq s' rate,  q''_ref = dq (s'' rate^2 + s' rate_dot)."""
    s, sd, sdd = profile_k(plan, tau)
    for i in range(4):
        q_ref[i] = plan[PL_Q0 + i] + s * plan[PL_DQ + i]
        qd_ref[i] = plan[PL_DQ + i] * sd * rate
        qdd_ref[i] = plan[PL_DQ + i] * (sdd * rate * rate + sd * rate_dot)
    return s


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
