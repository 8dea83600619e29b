"""Joint friction and stroke end stops of the true plant: the forces the nominal model (15) omits.

Friction, per joint i (regularised Coulomb with a Stribeck peak, plus viscous):

    tau_f,i = -(F_c + (F_s - F_c) exp(-(v/v_st)^2)) tanh(v / v_stick) - b v,   v = q_i'.

Its power tau_f,i v is never positive (every factor keeps the sign of -v), so friction only
removes energy. The tanh replaces sign(v) so that an explicit fixed-step integrator stays
stable through stick-slip: its largest slope F_s / v_stick, divided by the joint's smallest
effective inertia, must stay well inside RK4's stability interval at the step h
(:mod:`cpmctl.emulator.stability` checks it when a scenario is loaded).

End stops: a stiff spring-damper on the actuator extension d outside the stroke [d_min, d_max],
acting on the joint through tau = F l'(q) (virtual work, docs/model.md#torque-map). The damper never
pulls (the force is clipped at zero), so contact also only removes energy besides the spring's
stored 1/2 k delta^2.
"""

from __future__ import annotations

import math

from numba import njit

from cpmctl.emulator import plant_layout as X
from cpmctl.model.layout import ACT_DMAX, ACT_DMIN, N_ACTUATORS, act_index


@njit(cache=True)
def joint_friction_k(qd, Xp, tau):
    """tau (4,) = friction torques [N m] at joint velocities qd [rad/s]."""
    for i in range(4):
        v = qd[i]
        fc = Xp[X.F_COULOMB + i]
        fs = Xp[X.F_STATIC + i]
        r = v / Xp[X.V_STRIBECK + i]
        level = fc + (fs - fc) * math.exp(-r * r)
        tau[i] = -level * math.tanh(v / Xp[X.V_STICK + i]) - Xp[X.B_VISCOUS + i] * v


@njit(cache=True)
def end_stop_torque_k(qd, P, Xp, act, tau):
    """Add the stroke end-stop torques to tau (4,). ``act`` rows: l(q), l'(q), l''(q) (3,3)."""
    k = Xp[X.STOP_K]
    c = Xp[X.STOP_C]
    for i in range(N_ACTUATORS):
        d = act[0, i]
        dl = act[1, i]
        d_rate = dl * qd[i + 1]
        hi = P[act_index(i, ACT_DMAX)]
        lo = P[act_index(i, ACT_DMIN)]
        force = 0.0
        if d > hi:
            force = -k * (d - hi) - c * d_rate
            if force > 0.0:
                force = 0.0
        elif d < lo:
            force = k * (lo - d) - c * d_rate
            if force < 0.0:
                force = 0.0
        tau[i + 1] += force * dl


@njit(cache=True)
def end_stop_energy_k(P, Xp, act):
    """Energy stored in the end-stop springs, sum 1/2 k delta^2 [J]."""
    k = Xp[X.STOP_K]
    e = 0.0
    for i in range(N_ACTUATORS):
        d = act[0, i]
        hi = P[act_index(i, ACT_DMAX)]
        lo = P[act_index(i, ACT_DMIN)]
        if d > hi:
            e += 0.5 * k * (d - hi) ** 2
        elif d < lo:
            e += 0.5 * k * (lo - d) ** 2
    return e


_LAYOUT = X.LAYOUT


@njit(cache=True)
def layout_seen_k():
    """The parameter layout this module's cached kernels were compiled with."""
    return _LAYOUT
