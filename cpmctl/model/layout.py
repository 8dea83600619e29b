"""The one definition of the packed model-parameter vector ``P`` that every kernel reads.

Numba kernels take plain float64 arrays, never Python objects (the index helpers below are
jitted so that kernels can call them). :func:`cpmctl.model.pack` turns
a validated :class:`~cpmctl.config.robot.RobotParams` into ``P`` once, at start-up; kernels index
it with these constants. All values are SI (m, rad, kg, kg m^2, N, V, s).

Joint order everywhere: 0 waist (q1), 1 shoulder (q2), 2 elbow (q3), 3 wrist (q4).
Actuator order: 0 shoulder, 1 elbow, 2 wrist (they drive joints 2, 3, 4 of the paper).
"""

from __future__ import annotations

from numba import njit

N_JOINTS = 4
N_ACTUATORS = 3

# --- geometry (DH): T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i); alpha = (+pi/2, 0, 0, 0) ----------
D1 = 0  # base height d1 [m]
A2 = 1  # upper arm length a2 [m] (shoulder to elbow)
A3 = 2  # forearm length a3 [m] (elbow to wrist; the wrist is the output point of h)
A4 = 3  # end-effector link length a4 [m] (wrist to tool; enters the dynamics only)
GRAVITY = 4  # g [m/s^2], acting along -z0

# --- rigid-body inertial parameters, 10 per link, in the link's own DH frame ------------------
# pi_i = [m, m*cx, m*cy, m*cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]; inertia about the frame ORIGIN.
# The dynamics are linear in these, which the emulator uses for d-dependent actuator inertia.
PI0 = 5
PI_PER_LINK = 10
PI_LEN = PI_PER_LINK * N_JOINTS  # 40


@njit(cache=True, inline="always")
def pi_index(link: int, k: int) -> int:
    """Index in ``P`` of inertial parameter ``k`` (0..9) of ``link`` (0..3)."""
    return PI0 + PI_PER_LINK * link + k


# --- linear actuators (14): d = l(q) = sqrt(a^2 + h^2 - 2 a h cos(q + beta)) - L --------------
ACT0 = PI0 + PI_LEN  # 45
ACT_A, ACT_H, ACT_BETA, ACT_L, ACT_DMIN, ACT_DMAX = range(6)
ACT_PER = 6


@njit(cache=True, inline="always")
def act_index(actuator: int, k: int) -> int:
    """Index in ``P`` of field ``k`` (ACT_A..ACT_DMAX) of ``actuator`` (0 shoulder..2 wrist)."""
    return ACT0 + ACT_PER * actuator + k


# --- motors (13), per joint: gear ratio r, lead-screw rho [rad/m] (1 for the waist), ----------
# J_m, B, K as the paper prints (13): for the waist in motor-shaft units (kg m^2, N m s/rad,
# N m/V); for the linear actuators referred to the extension d (kg m, N s, N m/V), so that
# F = r rho (K u - J_m d'' - B d').
MOT0 = ACT0 + ACT_PER * N_ACTUATORS  # 63
MOT_R, MOT_RHO, MOT_JM, MOT_B, MOT_K = range(5)
MOT_PER = 5


@njit(cache=True, inline="always")
def mot_index(joint: int, k: int) -> int:
    """Index in ``P`` of motor field ``k`` (MOT_R..MOT_K) of ``joint`` (0 waist..3 wrist)."""
    return MOT0 + MOT_PER * joint + k


P_LEN = MOT0 + MOT_PER * N_JOINTS  # 83
