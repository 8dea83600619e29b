"""Checked kernels behind the public model API (:class:`cpmctl.model.RobotModel`): each checks
its inputs (finite; inside the actuators' domain or stroke where the map needs it) and evaluates
the model, in ONE jitted call, so a call from Python pays one dispatch and no NumPy validation.

Each returns 0, or an error code ``kind * CODE_STRIDE + index`` naming the bad input element
(:func:`decode`); the wrapper turns it into a ModelError. The maths are the model's own kernels
(:func:`cpmctl.model.dynamics.combined_model_k` for (15), the kinematics and actuator maps (14)).
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.actuators import actuator_maps_k, joint_angles_from_extension_k
from cpmctl.model.dynamics import combined_model_k
from cpmctl.model.kinematics import output_jacobian_k, wrist_output_k
from cpmctl.model.layout import ACT_BETA, ACT_DMAX, ACT_DMIN, N_ACTUATORS, act_index

# --- error codes -------------------------------------------------------------------------------
CODE_STRIDE = 8
BAD_Q = 1  # q[index] is not finite
BAD_QD = 2  # qd[index] is not finite
BAD_DOMAIN = 3  # q[index] + beta outside (0, pi), where the actuator map l of joint index is invertible
BAD_D = 4  # d[index] is not finite
BAD_STROKE = 5  # d[index] outside the actuator stroke
RETYPE = 7 * 8  # an argument of the wrong shape: the wrapper validates and converts, then calls again

# The signatures are explicit, so the dispatcher never compiles another specialisation: an
# argument of another dtype, layout or kind (a list, int64, a strided or read-only view) raises
# TypeError at once, and the wrapper's slow path converts it (or names what is wrong).
_V = "float64[::1]"
_M = "float64[:, ::1]"


def _sig(*args: str) -> str:
    return f"int64({', '.join(args)})"


def decode(code: int) -> tuple[int, int]:
    """(kind, index) of an error code."""
    return divmod(int(code), CODE_STRIDE)


# --- scratch of the dynamics kernels (MODEL_WORK_LEN,) -------------------------------------------
MW_DD = 0  # (4,4,4) dD/dq
MW_G = MW_DD + 64  # (4) G
MW_ACT = MW_G + 4  # (3,3) l, l', l''
MW_M = MW_ACT + 9  # (4,4) M when not asked for
MW_BIAS = MW_M + 16  # (4) C~ q' + G when not asked for
MW_A = MW_BIAS + 4  # (4,4) A when not asked for
MW_QD0 = MW_A + 16  # (4) q' = 0
MODEL_WORK_LEN = MW_QD0 + 4


@njit(cache=True)
def finite_code_k(x, n, kind):
    for i in range(n):
        if not math.isfinite(x[i]):
            return kind * CODE_STRIDE + i
    return 0


@njit(cache=True)
def joint_code_k(q, P):
    """Finite q, and q_i + beta_i in (0, pi) for the three actuated joints (the domain of l^-1)."""
    code = finite_code_k(q, 4, BAD_Q)
    if code:
        return code
    for k in range(N_ACTUATORS):
        th = q[k + 1] + P[act_index(k, ACT_BETA)]
        if not (0.0 < th < math.pi):
            return BAD_DOMAIN * CODE_STRIDE + k + 1
    return 0


@njit(cache=True)
def _q_code_k(shapes_ok, q, P, in_domain):
    """The check every q-taking kernel opens with: RETYPE unless shapes_ok (the caller's shape
    test, so q is not read when it fails); else q finite (and, where in_domain, in l^-1's domain)."""
    if not shapes_ok:
        return RETYPE
    if in_domain:
        return joint_code_k(q, P)
    return finite_code_k(q, 4, BAD_Q)


@njit(cache=True)
def _dynamics_k(q, qd, P, M, bias, A, work):
    combined_model_k(q, qd, P, M, bias, A, work[MW_DD : MW_DD + 64].reshape((4, 4, 4)), work[MW_G : MW_G + 4],
                     work[MW_ACT : MW_ACT + 9].reshape((3, 3)))


@njit(cache=True)
def _static_dynamics_k(q, P, M, bias, A, work):
    """(15) at q' = 0 (M and A do not depend on q')."""
    qd0 = work[MW_QD0 : MW_QD0 + 4]
    qd0[:] = 0.0
    _dynamics_k(q, qd0, P, M, bias, A, work)


@njit(_sig(_V, _V, _M, _V), cache=True)
def mass_matrix_checked_k(q, P, M, work):
    """M(q) (4,4) of (15); returns an error code."""
    code = _q_code_k(q.size == 4 and M.shape == (4, 4), q, P, True)
    if code == 0:
        _static_dynamics_k(q, P, M, work[MW_BIAS : MW_BIAS + 4], work[MW_A : MW_A + 16].reshape((4, 4)), work)
    return code


@njit(_sig(_V, _V, _V, _V, _V), cache=True)
def bias_forces_checked_k(q, qd, P, bias, work):
    """C~(q, q') q' + G(q) (4,) of (15); returns an error code."""
    code = _q_code_k(q.size == 4 and qd.size == 4 and bias.size == 4, q, P, True)
    if code == 0:
        code = finite_code_k(qd, 4, BAD_QD)
    if code == 0:
        _dynamics_k(q, qd, P, work[MW_M : MW_M + 16].reshape((4, 4)), bias, work[MW_A : MW_A + 16].reshape((4, 4)),
                    work)
    return code


@njit(_sig(_V, _V, _M, _V), cache=True)
def input_matrix_checked_k(q, P, A, work):
    """A(q) (4,4) of (15); returns an error code."""
    code = _q_code_k(q.size == 4 and A.shape == (4, 4), q, P, True)
    if code == 0:
        _static_dynamics_k(q, P, work[MW_M : MW_M + 16].reshape((4, 4)), work[MW_BIAS : MW_BIAS + 4], A, work)
    return code


@njit(_sig(_V, _V, _V), cache=True)
def wrist_output_checked_k(q, P, y):
    """h(q) (4,); returns an error code."""
    code = _q_code_k(q.size == 4 and y.size == 4, q, P, False)
    if code == 0:
        wrist_output_k(q, P, y)
    return code


@njit(_sig(_V, _V, _M), cache=True)
def output_jacobian_checked_k(q, P, J):
    """dh/dq (4,4); returns an error code."""
    code = _q_code_k(q.size == 4 and J.shape == (4, 4), q, P, False)
    if code == 0:
        output_jacobian_k(q, P, J)
    return code


@njit(_sig(_V, _V, _M), cache=True)
def actuator_maps_checked_k(q, P, maps):
    """Rows l(q), l'(q), l''(q) (3,3) of (14); returns an error code."""
    code = _q_code_k(q.size == 4 and maps.shape == (3, 3), q, P, True)
    if code == 0:
        actuator_maps_k(q, P, maps[0], maps[1], maps[2])
    return code


@njit(_sig(_V, _V, _V), cache=True)
def joint_angles_checked_k(d, P, q_out):
    """q[1:4] = l^-1(d) (3,); d finite and inside each stroke; returns an error code."""
    if d.size != 3 or q_out.size != 3:
        return RETYPE
    code = finite_code_k(d, 3, BAD_D)
    if code:
        return code
    for k in range(N_ACTUATORS):
        if not (P[act_index(k, ACT_DMIN)] <= d[k] <= P[act_index(k, ACT_DMAX)]):
            return BAD_STROKE * CODE_STRIDE + k
    joint_angles_from_extension_k(d, P, q_out)
    return 0


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
