"""Self-locking drives of the true plant: the lead screws' nuts and the waist worm gear.

Physics (a power screw, e.g. Shigley's Mechanical Engineering Design, ch. 8 "Screws"; a worm
gear obeys the same inclined-plane law with the worm's lead angle). A screw of lead angle lambda
(tan lambda = lead / (pi d_m)) and friction angle phi (tan phi = mu / cos(alpha), alpha the
thread half-angle: the ACME 14.5 deg thread raises mu = 0.19 to an effective ~11 deg) needs, to
move an axial load F,

    against F ("raise"):  T = F (d_m/2) tan(lambda + phi) = (F / rho) / eta_fwd,
    with F ("lower"):     T = F (d_m/2) tan(lambda - phi) = (F / rho) eta_back,

where F / rho = F (d_m/2) tan(lambda) is the ideal (frictionless) torque and

    eta_fwd  = tan(lambda) / tan(lambda + phi)      the efficiency with the motor driving,
    eta_back = tan(lambda - phi) / tan(lambda)      the efficiency with the load driving.

eta_back < 0 (phi > lambda) means the load cannot turn the screw at all: the torque needed to
lower it has the sign of a push. The nut's friction torque is what separates T from F / rho,
referred to the joint through the ideal transmission (the model's A(q) and l'(q) carry the ideal
part, (13)-(15)); with L = the load torque the joint carries,

    |tau_lock| <= cap = |L| (1/eta_fwd - 1)   when the slip would raise the load (s L > 0)
    |tau_lock| <= cap = |L| (1 - eta_back)    when it would lower it,

and cap > |L| exactly when eta_back < 0: an unpowered drive holds any load (self-locking), a
driven one moves it with efficiency eta_fwd. L is the rigid-body load C q' + G of the joint
(quasi-static: the link-side inertial force D q'' is left out to keep the law explicit; on the
CPM the reflected rotor inertia, which the screw does not carry, dominates M_ii).

Stick without drift, slip without chatter: an elasto-plastic (bristle) friction element (Dupont,
Hayward, Armstrong-Helouvry, Altpeter, "Single state elastoplastic friction models", IEEE TAC
47(5), 2002). The contact is a spring k (the nut's axial stiffness k_ax l'(q)^2 in joint space,
the worm mesh's torsional stiffness at the waist) with a parallel damper c, anchored at a_i:

    s = k (q_i - a_i) + c q_i',   tau_lock = -clip(s, -cap, cap);

after each integrator step the anchor slides so that |k (q - a)| <= cap (the plastic part).
While |s| < cap the joint stands still on the spring (no creep: the elastic deflection L / k is
a constant micro-radian offset); while sliding the force is exactly cap against the motion, so
the element only removes energy beyond the spring's stored 1/2 k (q - a)^2. The spring and
damper are linear, so :mod:`cpmctl.emulator.stability` checks h omega and h lambda at load time.
The anchors are plant state, outside the RK4 state vector; within one RK4 step they are fixed.

With phi = 0 every cap is zero and the plant is the frictionless transmission of the model.
"""

from __future__ import annotations

from numba import njit

from cpmctl.emulator import plant_layout as X
from cpmctl.model.power_screw import capacity_factors, efficiencies  # noqa: F401  (re-exported)


@njit(cache=True)
def lock_capacity_k(s, load, Xp, i):
    """The holding capacity [N m] of joint i for a pre-slip force s and load torque L."""
    if s * load > 0.0:
        return abs(load) * Xp[X.LOCK_RAISE + i]
    return abs(load) * Xp[X.LOCK_LOWER + i]


@njit(cache=True)
def lock_gains_k(dl, Xp, gains):
    """gains (2,4): joint-space stiffness k_i [N m/rad] and damping c_i [N m s/rad] at l'(q) = dl (3,)."""
    gains[0, 0] = Xp[X.LOCK_K]
    gains[1, 0] = Xp[X.LOCK_C]
    for j in range(3):
        gains[0, j + 1] = Xp[X.LOCK_K + j + 1] * dl[j] * dl[j]
        gains[1, j + 1] = Xp[X.LOCK_C + j + 1] * dl[j] * dl[j]


@njit(cache=True)
def add_lock_torque_k(q, qd, load, dl, anchor, Xp, gains, tau):
    """tau (4,) += the drives' holding/sliding friction at (q, q'); gains (2,4) is scratch (left
    holding the joint-space k, c). ``load`` (4,): the rigid-body load C q' + G of each joint;
    ``dl`` (3,): l'(q) of the three actuators. This is the function another plant engine calls."""
    if Xp[X.LOCK_ON] == 0.0:
        return
    lock_gains_k(dl, Xp, gains)
    for i in range(4):
        s = gains[0, i] * (q[i] - anchor[i]) + gains[1, i] * qd[i]
        cap = lock_capacity_k(s, load[i], Xp, i)
        if s > cap:
            s = cap
        elif s < -cap:
            s = -cap
        tau[i] -= s


@njit(cache=True)
def slide_anchors_k(q, load, anchor, Xp, gains):
    """After an integrator step: move each anchor so the spring force k (q - a) is within the
    capacity (the plastic slip). ``gains`` and ``load``: the values of the step's last stage."""
    if Xp[X.LOCK_ON] == 0.0:
        for i in range(4):
            anchor[i] = q[i]
        return
    for i in range(4):
        k = gains[0, i]
        if k <= 0.0:
            anchor[i] = q[i]
            continue
        s = k * (q[i] - anchor[i])
        cap = lock_capacity_k(s, load[i], Xp, i)
        if s > cap:
            anchor[i] = q[i] - cap / k
        elif s < -cap:
            anchor[i] = q[i] + cap / k


@njit(cache=True)
def preload_anchors_k(q, load, dl, anchor, Xp, gains):
    """Place the anchors so that the contact springs already carry the static load at q (up to the
    capacity): a drive that has stood still carries it, so a reset starts without a transient."""
    if Xp[X.LOCK_ON] == 0.0:
        for i in range(4):
            anchor[i] = q[i]
        return
    lock_gains_k(dl, Xp, gains)
    for i in range(4):
        s = -load[i]  # equilibrium at rest: -load - s = 0
        cap = lock_capacity_k(s, load[i], Xp, i)
        if s > cap:
            s = cap
        elif s < -cap:
            s = -cap
        anchor[i] = q[i] - s / gains[0, i] if gains[0, i] > 0.0 else q[i]


@njit(cache=True)
def lock_spring_energy_k(q, anchor, dl, Xp, gains):
    """Energy stored in the drives' contact springs, sum 1/2 k (q - a)^2 [J]."""
    if Xp[X.LOCK_ON] == 0.0:
        return 0.0
    lock_gains_k(dl, Xp, gains)
    e = 0.0
    for i in range(4):
        e += 0.5 * gains[0, i] * (q[i] - anchor[i]) ** 2
    return e


_LAYOUT = X.LAYOUT


@njit(cache=True)
def layout_seen_k():
    """The parameter layout this module's cached kernels were compiled with."""
    return _LAYOUT
