"""The one definition of the controllers' packed arrays: gains, state, diagnostics, work, flags.

The per-cycle kernels (:func:`cpmctl.control.tfl.path_follow_step_k`,
:func:`cpmctl.control.pid.pid_track_step_k`) read and write only flat float64 arrays laid out
here. :mod:`cpmctl.control.gains` packs the gains from the validated config; the daemon and
telemetry read the diagnostics by these indices. Units SI.
"""

from __future__ import annotations

# --- TFL path-following gains (path_follow_step_k) ----------------------------------------------
G_K = 0  # K (3x6, row-major): v_perp = K xi, A_perp + B_perp K Hurwitz
G_K0 = 18  # K0 (3x6) of (27)
G_K1 = 36  # K1 (3x6) of (27); K2 = K1 / mu^2 by construction (never stored)
G_MU = 54  # mu of (27), boundary-layer radius in ||xi||
G_MODE = 55  # MODE_STATE_FEEDBACK or MODE_ROBUST
G_KP_T = 56  # tangential PI (24): Kp [1/s]
G_KI_T = 57  # Ki [1/s^2]
G_ILIM_T = 58  # |Ki * integral| <= this [m/s^2] (integrator clamp)
G_SPEED_REF = 59  # eta_2^2ref [m/s]
G_VLIM = 60  # voltage limit |u_i| <= this [V]
G_MARGIN_FLOOR = 61  # singular when rcond_1(beta) < this
G_CENTRE_TOL = 62  # singular when rho_c (distance from the circle's axis) < this [m]
G_AUTH_FLOOR = 63  # singular when min_i |dl_i/dq_i| < this [m/rad] (actuator authority)
G_SCREW_ON = 64  # 1: add the drives' thread friction tau_f (cpmctl.model.power_screw) to C~ q' + G
G_SCREW_RAISE = 65  # (4) 1/eta_fwd - 1 per joint (waist worm, shoulder, elbow, wrist screws)
G_SCREW_LOWER = 69  # (4) 1 - eta_back per joint
G_SCREW_VSCALE = 73  # v_s of sgn(q') ~ tanh(q'/v_s) [rad/s]
G_SCREW_DIR = 74  # SCREW_DIR_MEASURED or SCREW_DIR_BLENDED: what keys the direction of tau_f
TFL_GAINS_LEN = 75

SCREW_DIR_MEASURED = 0.0  # sgn(q') ~ tanh(q'/v_s), the measured joint velocity
SCREW_DIR_BLENDED = 1.0  # the measured one, and while it is ~0 the commanded q'_c = J_phi^-1 e_1 eta_2^2ref
SCREW_DIRECTIONS = {"measured": SCREW_DIR_MEASURED, "blended": SCREW_DIR_BLENDED}  # config name -> code

MODE_STATE_FEEDBACK = 0.0  # v_perp = K xi
MODE_ROBUST = 1.0  # v_perp = (27)

# --- TFL state --------------------------------------------------------------------------------
S_INTEGRAL = 0  # integral of (eta_2^2ref - eta_2^2) dt [m]
S_ARC = 1  # unwrapped arc position eta_2^1 [m]
S_PI_PREV = 2  # raw pi (19) at the previous call [m]
S_STARTED = 3  # 0 before the first call; the first call sets S_ARC = pi
TFL_STATE_LEN = 4

# --- PID trajectory-tracking gains (pid_track_step_k) -------------------------------------------
PG_KP = 0  # (4) [V/rad]
PG_KI = 4  # (4) [V/(rad s)]
PG_KD = 8  # (4) [V s/rad]
PG_ILIM = 12  # |Ki_i * integral_i| <= this [V]
PG_SPEED_REF = 13  # eta_2^2ref [m/s]: the reference advances at d arc/dt = this (theta' = this / r)
PG_VLIM = 14  # [V]
PG_ELBOW = 15  # elbow branch of the inverse kinematics, sign(q3): +1 or -1
PG_MARGIN_FLOOR = 16  # singular when rcond_1(J(q_ref)) < this
PG_CENTRE_TOL = 17  # [m]: s_ref may start at pi(h(q)) only this far from the circle's axis
PG_AUTH_FLOOR = 18  # [m/rad]: u = 0 when some |dl_i/dq_i| at the measured q is below this
PID_GAINS_LEN = 19

# --- PID state --------------------------------------------------------------------------------
PS_ARC_REF = 0  # reference arc position s_ref [m] (theta = s_ref / r for a circle)
PS_REF_STARTED = 1  # 0 before the first call, which sets s_ref = pi(h(q)); preset 1 to choose s_ref
PS_INTEGRAL = 2  # (4) integral of (q_ref - q) dt [rad s]
PS_ARC = 6  # unwrapped measured arc position (diagnostics) [m]
PS_PI_PREV = 7  # raw measured pi at the previous call [m]
PS_ARC_STARTED = 8  # 0 before the first call that could evaluate pi
PID_STATE_LEN = 9

# --- diagnostics, shared by both controllers ---------------------------------------------------
D_XI = 0  # (6) xi = [lam1, lam1', lam2, lam2', lam3, lam3'] (20), interleaved; m, m/s, rad, rad/s
D_ETA = 6  # (2) eta = [eta_2^1 (unwrapped arc) [m], eta_2^2 = L_f pi [m/s]]
D_MARGIN = 8  # singularity margin: rcond_1 = 1 / (||B||_1 ||B^-1||_1) of beta (TFL) or J(q_ref) (PID)
D_SATURATED = 9  # 1.0 when any u_i was clipped, else 0.0
D_SINGULAR = 10  # 1.0 when the output was forced to zero (any F_ZERO_OUTPUT flag), else 0.0
D_DISTANCE = 11  # Euclidean distance of the wrist to the path [m]
D_RHO_C = 12  # distance from the circle's axis [m] (where pi is undefined)
D_AUTHORITY = 13  # min_i |dl_i/dq_i| [m/rad]
D_XI_NORM = 14  # ||xi||
D_V = 15  # (4) TFL: v = [v_par, v_perp] of (22); PID: zeros
D_U_RAW = 19  # (4) u before saturation [V] (0 when singular)
D_FLAGS = 23  # the returned flags, as a float
D_QREF = 24  # (4) PID: q_ref [rad]; TFL: zeros
DIAG_LEN = 28

# --- flags returned by the kernels (bit set) ----------------------------------------------------
F_SATURATED = 1  # some |u_i| hit the voltage limit
F_SINGULAR = 2  # margin below the floor (elbow / J singular, beta ill-conditioned)
F_CENTRE = 4  # too close to the circle's axis: pi undefined
F_AUTHORITY = 8  # an actuator has |dl/dq| below the floor
F_NONFINITE = 16  # a non-finite input or intermediate value
F_IK = 32  # inverse kinematics failed (PID reference out of reach)
F_PATH = 64  # unknown path kind
F_ZERO_OUTPUT = F_SINGULAR | F_CENTRE | F_AUTHORITY | F_NONFINITE | F_IK | F_PATH  # u forced to 0

FLAG_NAMES = {
    F_SATURATED: "saturated",
    F_SINGULAR: "singular",
    F_CENTRE: "centre",
    F_AUTHORITY: "authority",
    F_NONFINITE: "nonfinite",
    F_IK: "ik",
    F_PATH: "path",
}


def flag_names(flags: int) -> list[str]:
    """The names of the bits set in ``flags``."""
    return [name for bit, name in FLAG_NAMES.items() if flags & bit]


# --- work array (scratch, preallocated once; views are taken inside the kernels) ----------------
W_Y = 0  # (4) y = h(q)
W_YD = W_Y + 4  # (4) y' = J_h q'
W_JH = W_YD + 4  # (4,4) J_h = dh/dq
W_JHDQ = W_JH + 16  # (4) J_h'(q, q') q'
W_PHI = W_JHDQ + 4  # (4) phi = [pi, s1, s2, s3]
W_GRAD = W_PHI + 4  # (4,4) d phi / d y
W_HPHI = W_GRAD + 16  # (4) (y'^T Hess phi_k y')_k
W_INFO = W_HPHI + 4  # (4) path info
W_JPHI = W_INFO + 4  # (4,4) J_phi = grad J_h
W_DJPHI = W_JPHI + 16  # (4) dJ_phi/dt q'
W_M = W_DJPHI + 4  # (4,4) M of (15)
W_BIAS = W_M + 16  # (4) C~ q' + G
W_A = W_BIAS + 4  # (4,4) A of (15)
W_DD = W_A + 16  # (4,4,4) dD/dq scratch
W_G = W_DD + 64  # (4) gravity scratch
W_ACT = W_G + 4  # (3,3) actuator maps l, l', l''
W_LU = W_ACT + 9  # (4,4) LU factors
W_PIV = W_LU + 16  # (4) pivot indices (as floats)
W_X = W_PIV + 4  # (4,4) M^-1 A
W_W = W_X + 16  # (4) M^-1 (-bias)
W_BETA = W_W + 4  # (4,4) beta (22)
W_ALPHA = W_BETA + 16  # (4) alpha (22)
W_BINV = W_ALPHA + 4  # (4,4) beta^-1
W_V = W_BINV + 16  # (4) v
W_RHS = W_V + 4  # (4) scratch vector
W_TMP = W_RHS + 4  # (4) scratch vector
W_SIG = W_TMP + 4  # (4) PID: sigma(s_ref)
W_DSIG = W_SIG + 4  # (4) PID: d sigma / d arc
W_QREF = W_DSIG + 4  # (4) PID: q_ref
W_QDREF = W_QREF + 4  # (4) PID: q'_ref
WORK_LEN = W_QDREF + 4
