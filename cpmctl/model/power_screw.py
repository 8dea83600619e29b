"""The drives' thread friction as a known model term: the power-screw efficiency law.

Physics (Shigley's Mechanical Engineering Design, ch. 8 "Screws"; a worm gear obeys the same
inclined-plane law with the worm's lead angle). A screw of lead angle lambda and friction angle
phi (tan phi = mu / cos(thread half-angle)) needs, to move an axial load F,

    against F ("raise"):  T = F (d_m/2) tan(lambda + phi) = (F / rho) / eta_fwd,
    with F ("lower"):     T = F (d_m/2) tan(lambda - phi) = (F / rho) eta_back,

with the ideal torque F / rho = F (d_m/2) tan(lambda) and the efficiencies below. The friction
torque is what separates T from the ideal torque. Referred to the joint through the ideal
transmission that (15) already carries (A(q), l'(q)), a drive moving with velocity q_i' under
the load torque L_i adds

    tau_f,i = sgn(q_i') |L_i| (1/eta_fwd - 1)   when the motion raises the load (q_i' L_i > 0)
    tau_f,i = sgn(q_i') |L_i| (1 - eta_back)    when it lowers it,

to the torque the motor must supply: M q'' + C~ q' + G + tau_f = A u. The controller's term
(:func:`add_screw_friction_k`) takes L = G(q), the gravity load (the Coriolis part of the load
is ~0.2 % of it at the paper's 0.1 m/s), and sgn regularised as tanh(q'/v_s).

Which direction (:func:`add_screw_friction_blended_k`). Kinetic friction opposes the sliding that
takes place, so tau_f takes the sign of q_i'. At a reversal, though, q_i' passes through 0 and a
self-locking joint sticks there: the lock holds any torque within +-|L_i| f (the stick band), and
the joint only breaks away once the motor supplies the full friction of the *new* direction. A
term keyed on the measured q_i' is ~0 through that band (tanh(0) = 0), so the law supplies nothing
until the tracking error has grown enough to push the joint through. The motion that is about to
happen is known to the law: on the path (xi = 0) at the reference arc speed the joints move with
q'_c = J_phi^-1 [eta_2^2ref, 0, 0, 0]^T (J_phi q' = [L_f pi, L_f phi_1..3] of (20)). The blended
direction takes the measured sign while the joint slides and the commanded one while it sticks:

    s_i = t_m + (1 - |t_m|) t_c,    t_m = tanh(q_i'/v_s),  t_c = tanh(q'_c,i/v_s),

so |s_i| <= 1, s_i = sgn(q_i') once |q_i'| >> v_s (the friction of the actual sliding), and
s_i = sgn(q'_c,i) at q_i' = 0 (the friction the commanded motion has to overcome to start).
"""

from __future__ import annotations

import math

from numba import njit


def efficiencies(lead_angle: float, friction_angle: float) -> tuple[float, float]:
    """(eta_fwd, eta_back) of a screw or worm with these angles [rad]:
    eta_fwd = tan(lambda) / tan(lambda + phi), eta_back = tan(lambda - phi) / tan(lambda)."""
    t = math.tan(lead_angle)
    return t / math.tan(lead_angle + friction_angle), math.tan(lead_angle - friction_angle) / t


def capacity_factors(lead_angle: float, friction_angle: float) -> tuple[float, float]:
    """(raise, lower) = (1/eta_fwd - 1, 1 - eta_back): the friction torque per unit load torque
    when the motion raises / lowers the load (also the self-lock's holding capacity)."""
    eta_fwd, eta_back = efficiencies(lead_angle, friction_angle)
    return 1.0 / eta_fwd - 1.0, 1.0 - eta_back


@njit(cache=True)
def add_screw_friction_k(qd, load, raise_f, lower_f, v_scale, bias):
    """bias[i] += tau_f,i of the formula above, sgn(q_i') ~ tanh(q_i' / v_scale) [rad/s]."""
    for i in range(4):
        s = math.tanh(qd[i] / v_scale)
        f = raise_f[i] if s * load[i] > 0.0 else lower_f[i]
        bias[i] += s * abs(load[i]) * f


@njit(cache=True)
def add_screw_friction_blended_k(qd, qc, load, raise_f, lower_f, v_scale, bias):
    """bias[i] += tau_f,i with the blended direction s_i = t_m + (1 - |t_m|) t_c of the module doc,
    t_m = tanh(q_i'/v_s) of the measured, t_c = tanh(qc_i/v_s) of the commanded joint velocity."""
    for i in range(4):
        tm = math.tanh(qd[i] / v_scale)
        s = tm + (1.0 - abs(tm)) * math.tanh(qc[i] / v_scale)
        f = raise_f[i] if s * load[i] > 0.0 else lower_f[i]
        bias[i] += s * abs(load[i]) * f
