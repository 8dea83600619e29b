"""Motor, transmission and amplifier of the pinocchio engine, written afresh from the physics.

Every axis i (0 waist, 1..3 shoulder, elbow, wrist actuators) has a LOAD coordinate x (the waist
angle q_1 [rad]; the actuator extension s = d [m] of the tree) and a rotor turning at
theta_m = n x, n = r_1 (worm ratio) or r rho (gearbox x lead screw, rad per metre). Power balance
of an ideal gear / screw: a rotor torque tau_m puts F = n tau_m on the load coordinate, and the
rotor's kinetic energy 1/2 J_rot theta_m'^2 is 1/2 (n^2 J_rot) x'^2. cpm.yaml gives the actuators'
J_m and B already referred to the extension as (13) prints them, J_m = J_rot r rho and
B = b r rho, so n^2 J_rot = r rho J_m and n^2 b = r rho B; the waist's J_m, B are at the motor.

DC motor, armature R, L, torque / back-EMF constant K_t (= K_e in SI), bearing drag b_mech:

    L i' = u - R i - K_t theta_m',     tau_m = K_t i - b_mech theta_m'
    L = 0:  tau_m = (K_t / R) u - (K_t^2 / R + b_mech) theta_m'  =  K u - b theta_m'   (model (13))

so K = K_t / R and b = K_t^2 / R + b_mech: the scenario's K and B with its R fix K_t = K R and
b_mech = b - K^2 R (which must not be negative).

Transmission (waist worm mesh; lead-screw nut + screw + rod in series): RIGID (the rotor inertia
sits on the load coordinate) or ELASTIC with a play: the motor side is a coordinate m of its own
(load units) and the force between motor side and load is a spring k with a dead zone of total
width g, plus a damper c in contact; a contact only pushes:

    delta = m - x,  F_tr = k (delta - g/2) + c delta'  (delta > g/2, F_tr >= 0), mirrored below -g/2

The encoders sit on the MOTOR side, as on the CPM (waist: motor-shaft encoder before the worm;
actuators: the motor's encoder before the screw), so the controller sees m, not the arm.
Amplifier: |u| clipped at the voltage limit, 0 V inside the dead band, rounded to the PWM step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cpmctl.config.emulator import EmulatorConfig
from cpmctl.config.robot import ACTUATORS, JOINTS, RobotParams
from cpmctl.emulator.amplifier import clip_voltages_k
from cpmctl.errors import ConfigError

# per-axis block of S
RATIO = 0  # n: rotor rad per load unit
M_ROT = 1  # n^2 J_rot, rotor inertia on the load coordinate [kg m^2 or kg]
KU = 2  # n K: load force per volt, L = 0 [N m/V or N/V]
BL = 3  # n^2 b: load damping, L = 0 [N m s/rad or N s/m]
KT = 4  # K_t [N m/A]
RES = 5  # R [ohm]
IND = 6  # L [H]; > 0: the current is a state
BMECH = 7  # b_mech at the rotor [N m s/rad]
ELASTIC = 8  # 1.0: the motor side is its own coordinate
K_TR = 9  # transmission stiffness [N m/rad or N/m]
C_TR = 10  # transmission damping
GAP = 11  # total play [rad or m]
DMIN = 12  # stroke [m] (actuators)
DMAX = 13
NS = 14
# globals
STOP_K = 4 * NS
STOP_C = 4 * NS + 1
V_LIM = 4 * NS + 2
PWM_STEP = 4 * NS + 3
PWM_DB = 4 * NS + 4
WAIST_ENC_ARM = 4 * NS + 5  # 1.0: the waist encoder reads the arm side of the worm
S_LEN = 4 * NS + 6

# Every index the kernels of this engine compile in (numba caches a kernel keyed on its OWN source
# file: a kernel compiled against older indices would read the wrong entries, see check_layout).
from cpmctl.emulator.pin_chain import ARM_Q, HOUSING_Q, ROD_Q  # noqa: E402

LAYOUT = (RATIO, M_ROT, KU, BL, KT, RES, IND, BMECH, ELASTIC, K_TR, C_TR, GAP, DMIN, DMAX, NS, STOP_K, STOP_C,
          V_LIM, PWM_STEP, PWM_DB, WAIST_ENC_ARM, S_LEN, *ARM_Q, *HOUSING_Q, *ROD_Q)


def check_layout(*layout_seen_functions) -> None:
    """Raise ImportError if a kernel module was compiled (and cached) against other indices."""
    for fn in layout_seen_functions:
        seen = tuple(fn())
        if seen != LAYOUT:
            raise ImportError(f"{fn.__module__}: numba cache compiled against another layout {seen} (now {LAYOUT}); "
                              "delete that module's __pycache__/*.nbi and *.nbc files (or NUMBA_CACHE_DIR)")


def _motor_data(params: RobotParams, i: int) -> tuple[float, float, float, float]:
    """(n, J_rot, K, b) of axis i at the rotor."""
    name = JOINTS[i]
    mot = getattr(params.motors, name)
    if i == 0:
        return mot.gear_ratio, mot.J_m, mot.K, mot.B
    n = mot.gear_ratio * mot.lead_rho
    return n, mot.J_m / n, mot.K, mot.B / n


def pack_structure(cfg: EmulatorConfig, params: RobotParams, stop_k: float, stop_c: float) -> np.ndarray:
    """S (S_LEN,) from the true parameters and the scenario's structure section."""
    st = cfg.structure
    S = np.zeros(S_LEN)
    for i in range(4):
        n, j_rot, k, b = _motor_data(params, i)
        base = NS * i
        R = st.motor_resistance[i]
        b_mech = b - k * k * R
        if st.motor_inductance[i] > 0 and b_mech < -1e-3 * b:  # cpm.yaml rounds B  # the split matters only with L > 0
            raise ConfigError(
                cfg.source,
                f"structure.motor_resistance[{i}]",
                f"{JOINTS[i]}: the back-EMF share K^2 R = {k * k * R:.4g} N m s/rad exceeds the motor's "
                f"damping b = {b:.4g} N m s/rad (K = {k:.4g} N m/V); R must be <= {b / (k * k):.4g} ohm",
            )
        S[base + RATIO] = n
        S[base + M_ROT] = n * n * j_rot
        S[base + KU] = n * k
        S[base + BL] = n * n * b
        S[base + KT] = k * R
        S[base + RES] = R
        S[base + IND] = st.motor_inductance[i]
        S[base + BMECH] = max(b_mech, 0.0)
        if i == 0:
            stiff, damp, gap = st.worm_stiffness, st.worm_damping, st.waist_backlash
        else:
            stiff, damp, gap = st.screw_stiffness[i - 1], st.screw_damping[i - 1], st.nut_play[i - 1]
            act = getattr(params.actuators, ACTUATORS[i - 1])
            S[base + DMIN], S[base + DMAX] = act.stroke
        S[base + ELASTIC] = 1.0 if stiff > 0 else 0.0
        S[base + K_TR] = stiff
        S[base + C_TR] = damp
        S[base + GAP] = gap
    S[STOP_K] = stop_k
    S[STOP_C] = stop_c
    S[V_LIM] = params.voltage_limit
    S[PWM_STEP] = st.pwm_step
    S[PWM_DB] = st.pwm_dead_band
    S[WAIST_ENC_ARM] = 1.0 if st.waist_encoder == "arm" else 0.0
    return S


_LAYOUT = LAYOUT


@njit(cache=True)
def layout_seen_k():
    return _LAYOUT


@njit(cache=True)
def amplifier_k(u, S, out):
    """out = what the H-bridge applies for commands u; returns the clip mask (bit i: limited or NaN)."""
    mask = clip_voltages_k(u, S[V_LIM], out)
    step = S[PWM_STEP]
    db = S[PWM_DB]
    for i in range(4):
        v = out[i]
        if abs(v) < db:
            v = 0.0
        if step > 0.0:
            v = step * math.floor(v / step + 0.5)
        out[i] = v
    return mask


@njit(cache=True)
def motor_force_k(i, u, current, w, S):
    """(F on the load coordinate, di/dt) of axis i: voltage u, current, motor-side velocity w (load units)."""
    base = NS * i
    ind = S[base + IND]
    if ind > 0.0:
        n = S[base + RATIO]
        kt = S[base + KT]
        wm = n * w  # rotor speed [rad/s]
        force = n * (kt * current - S[base + BMECH] * wm)
        return force, (u - S[base + RES] * current - kt * wm) / ind
    return S[base + KU] * u - S[base + BL] * w, 0.0


@njit(cache=True)
def transmission_force_k(i, delta, delta_rate, S):
    """Force the motor side puts on the load through the (elastic, playful) transmission of axis i."""
    base = NS * i
    half = 0.5 * S[base + GAP]
    k = S[base + K_TR]
    c = S[base + C_TR]
    if delta > half:
        f = k * (delta - half) + c * delta_rate
        return f if f > 0.0 else 0.0
    if delta < -half:
        f = k * (delta + half) + c * delta_rate
        return f if f < 0.0 else 0.0
    return 0.0


@njit(cache=True)
def transmission_energy_k(i, delta, S):
    base = NS * i
    half = 0.5 * S[base + GAP]
    e = abs(delta) - half
    return 0.5 * S[base + K_TR] * e * e if e > 0.0 else 0.0


@njit(cache=True)
def end_stop_force_k(i, d, d_rate, S):
    """Stroke end stop of actuator axis i (1..3) on the extension d: a spring-damper that only pushes."""
    k = S[STOP_K]
    c = S[STOP_C]
    hi = S[NS * i + DMAX]
    lo = S[NS * i + DMIN]
    if d > hi:
        f = -k * (d - hi) - c * d_rate
        return f if f < 0.0 else 0.0
    if d < lo:
        f = k * (lo - d) - c * d_rate
        return f if f > 0.0 else 0.0
    return 0.0


@njit(cache=True)
def end_stop_energy_axis_k(i, d, S):
    hi = S[NS * i + DMAX]
    lo = S[NS * i + DMIN]
    if d > hi:
        return 0.5 * S[STOP_K] * (d - hi) ** 2
    if d < lo:
        return 0.5 * S[STOP_K] * (lo - d) ** 2
    return 0.0
