"""Output map h(q) of paper Sec. IV-A, its Jacobian, J'(q, q') q', and closed-form inverse kinematics.

h(q) = [cos q1 (a2 c2 + a3 c23),  sin q1 (a2 c2 + a3 c23),  a2 s2 + a3 s23 + d1,  q2 + q3 + q4]
(y1, y2, y3) is the wrist position in the base frame {Y1, Y2, Y3}; y4 the end-effector pitch.
Pure numba kernels over float64 arrays; outputs are written into preallocated arrays.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.layout import A2, A3, D1


@njit(cache=True, inline="always")
def _trig_k(q):
    """(c1, s1, c2, s2, c23, s23): cos and sin of q1, q2 and q2 + q3, the terms of h's derivatives."""
    q23 = q[1] + q[2]
    return math.cos(q[0]), math.sin(q[0]), math.cos(q[1]), math.sin(q[1]), math.cos(q23), math.sin(q23)


@njit(cache=True)
def wrist_output_k(q, P, y):
    """y = h(q), shape (4,)."""
    a2 = P[A2]
    a3 = P[A3]
    c2 = math.cos(q[1])
    c23 = math.cos(q[1] + q[2])
    rho = a2 * c2 + a3 * c23  # horizontal reach of the wrist
    y[0] = math.cos(q[0]) * rho
    y[1] = math.sin(q[0]) * rho
    y[2] = a2 * math.sin(q[1]) + a3 * math.sin(q[1] + q[2]) + P[D1]
    y[3] = q[1] + q[2] + q[3]


@njit(cache=True)
def output_jacobian_k(q, P, J):
    """J = dh/dq, shape (4, 4)."""
    a2 = P[A2]
    a3 = P[A3]
    c1, s1, c2, s2, c23, s23 = _trig_k(q)
    rho = a2 * c2 + a3 * c23
    rho_2 = -a2 * s2 - a3 * s23  # d rho / d q2
    rho_3 = -a3 * s23  # d rho / d q3
    J[0, 0] = -s1 * rho
    J[0, 1] = c1 * rho_2
    J[0, 2] = c1 * rho_3
    J[0, 3] = 0.0
    J[1, 0] = c1 * rho
    J[1, 1] = s1 * rho_2
    J[1, 2] = s1 * rho_3
    J[1, 3] = 0.0
    J[2, 0] = 0.0
    J[2, 1] = a2 * c2 + a3 * c23
    J[2, 2] = a3 * c23
    J[2, 3] = 0.0
    J[3, 0] = 0.0
    J[3, 1] = 1.0
    J[3, 2] = 1.0
    J[3, 3] = 1.0


@njit(cache=True)
def output_jacobian_dot_qd_k(q, qd, P, out):
    """out = (d/dt J(q)) q' = (q'^T Hess(h_k) q')_k, shape (4,): the velocity-product part of y''."""
    a2 = P[A2]
    a3 = P[A3]
    c1, s1, c2, s2, c23, s23 = _trig_k(q)
    w1 = qd[0]
    w2 = qd[1]
    w23 = qd[1] + qd[2]
    rho = a2 * c2 + a3 * c23
    rho_d = -a2 * s2 * w2 - a3 * s23 * w23  # rho'
    rho_dd = -a2 * c2 * w2 * w2 - a3 * c23 * w23 * w23  # rho'' without joint accelerations
    # y1 = c1 rho: y1'' = -c1 rho w1^2 - 2 s1 rho' w1 + c1 rho''   (accel-free part)
    out[0] = -c1 * rho * w1 * w1 - 2.0 * s1 * rho_d * w1 + c1 * rho_dd
    out[1] = -s1 * rho * w1 * w1 + 2.0 * c1 * rho_d * w1 + s1 * rho_dd
    out[2] = -a2 * s2 * w2 * w2 - a3 * s23 * w23 * w23
    out[3] = 0.0


@njit(cache=True)
def inverse_kinematics_k(y, P, elbow_sign, q):
    """Closed-form q with h(q) = y. ``elbow_sign`` +1 or -1 picks the branch sign(q3).

    Of the two waist solutions it returns the one with the wrist in front of the waist axis
    (a2 cos q2 + a3 cos(q2 + q3) > 0), the CPM's working side.

    Returns 0 on success, 1 if the wrist point is out of reach, 2 if it is on the waist axis
    (q1 undefined). On failure q is left unchanged.
    """
    a2 = P[A2]
    a3 = P[A3]
    rho = math.hypot(y[0], y[1])
    if rho < 1e-9:
        return 2
    z = y[2] - P[D1]
    c3 = (rho * rho + z * z - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    if c3 > 1.0 or c3 < -1.0:
        return 1
    q3 = elbow_sign * math.acos(c3)
    q2 = math.atan2(z, rho) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
    q[0] = math.atan2(y[1], y[0])
    q[1] = q2
    q[2] = q3
    q[3] = y[3] - q2 - q3
    return 0


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
