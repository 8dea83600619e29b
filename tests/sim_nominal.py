"""A small RK4 simulator of the combined model (15) for the controller tests (not the emulator).

    M(q) q'' + C~(q, q') q' + G(q) + tau_c tanh(q'/eps) = A(q) u

The plant evaluates (15) with its own parameter vector, so a test can make the plant exactly the
controller's model, or deliberately wrong (:func:`perturbed`), optionally with Coulomb friction.

Control is applied either as a zero-order hold over each period (``continuous=False``, as on the
robot) or re-evaluated at every RK4 stage (``continuous=True``): then the closed loop is the
continuous-time one and, with the exact model, xi obeys xi' = (A + BK) xi up to RK4 error.
The controller's integrators advance once per period (its call at the start of the period).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cpmctl.model import layout as ML
from cpmctl.model.dynamics import combined_model_k, make_scratch


def perturbed(P: np.ndarray, *, mass: float = 1.0, motor_K: float = 1.0, motor_B: float = 1.0,
              inertia: float | None = None, com_shift: float = 0.0) -> np.ndarray:
    """A copy of P with each link's mass scaled by ``mass``, its inertia about the COM by
    ``inertia`` (default: = mass), its COM moved by ``com_shift`` x the link length along the
    link's x axis, and every motor's K and B scaled."""
    Q = np.array(P, dtype=float)
    inertia = mass if inertia is None else inertia
    lengths = (Q[ML.D1], Q[ML.A2], Q[ML.A3], Q[ML.A4])
    for link in range(ML.N_JOINTS):
        o = ML.pi_index(link, 0)
        m = Q[o]
        c = Q[o + 1 : o + 4] / m
        Ixx, Ixy, Ixz, Iyy, Iyz, Izz = Q[o + 4 : o + 10]
        I_origin = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
        shift = lambda m_, c_: m_ * (c_ @ c_ * np.eye(3) - np.outer(c_, c_))  # noqa: E731 (parallel axes)
        I_com = I_origin - shift(m, c)
        m2 = mass * m
        c2 = c + np.array([com_shift * lengths[link], 0.0, 0.0])
        I2 = inertia * I_com + shift(m2, c2)
        Q[o] = m2
        Q[o + 1 : o + 4] = m2 * c2
        Q[o + 4 : o + 10] = I2[0, 0], I2[0, 1], I2[0, 2], I2[1, 1], I2[1, 2], I2[2, 2]
    for j in range(ML.N_JOINTS):
        Q[ML.mot_index(j, ML.MOT_K)] *= motor_K
        Q[ML.mot_index(j, ML.MOT_B)] *= motor_B
    return Q


class Plant:
    """q'' of (15) for parameter vector P, plus smooth Coulomb friction tau_c (4,) [N m]."""

    def __init__(self, P: np.ndarray, coulomb=None, coulomb_eps: float = 1e-3):
        self.P = np.ascontiguousarray(P, dtype=float)
        self.coulomb = np.zeros(4) if coulomb is None else np.asarray(coulomb, dtype=float)
        self.eps = coulomb_eps
        self.M = np.zeros((4, 4))
        self.bias = np.zeros(4)
        self.A = np.zeros((4, 4))
        self.scratch = make_scratch()

    def accel(self, q, qd, u) -> np.ndarray:
        combined_model_k(q, qd, self.P, self.M, self.bias, self.A, *self.scratch)
        tau = self.A @ u - self.bias - self.coulomb * np.tanh(qd / self.eps)
        return np.linalg.solve(self.M, tau)


@dataclass
class Run:
    t: np.ndarray  # (n,) [s]
    q: np.ndarray  # (n, 4)
    qd: np.ndarray  # (n, 4)
    u: np.ndarray  # (n, 4) [V], applied over [t_k, t_k + dt)
    diag: np.ndarray  # (n, DIAG_LEN) the controller's diagnostics at t_k
    flags: np.ndarray  # (n,) int


def simulate(plant: Plant, ctl, q0, qd0, t_end: float, dt: float = 1e-3, continuous: bool = False) -> Run:
    """Run controller ``ctl`` (a :class:`cpmctl.control.runner.PathFollower` or PidTracker) on
    ``plant`` from (q0, qd0) for t_end seconds with control period dt."""
    n = int(round(t_end / dt))
    q = np.array(q0, dtype=float)
    qd = np.array(qd0, dtype=float)
    out = Run(np.arange(n) * dt, np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 4)),
              np.zeros((n, ctl.diag.size)), np.zeros(n, dtype=np.int64))

    def f(qs, qds, u):
        return qds, plant.accel(qs, qds, u)

    for k in range(n):
        out.flags[k] = ctl.step(q, qd, dt)
        u1 = ctl.u.copy()
        out.q[k], out.qd[k], out.u[k], out.diag[k] = q, qd, u1, ctl.diag
        k1q, k1v = f(q, qd, u1)
        q2, v2 = q + 0.5 * dt * k1q, qd + 0.5 * dt * k1v
        u = _stage_u(ctl, q2, v2, u1, continuous)
        k2q, k2v = f(q2, v2, u)
        q3, v3 = q + 0.5 * dt * k2q, qd + 0.5 * dt * k2v
        u = _stage_u(ctl, q3, v3, u1, continuous)
        k3q, k3v = f(q3, v3, u)
        q4, v4 = q + dt * k3q, qd + dt * k3v
        u = _stage_u(ctl, q4, v4, u1, continuous)
        k4q, k4v = f(q4, v4, u)
        q = q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return out


def _stage_u(ctl, q, qd, u_held, continuous):
    if not continuous:
        return u_held
    ctl.step(q, qd, 0.0)  # dt = 0: evaluate the law without advancing its integrators
    return ctl.u.copy()


def simulate_measured(plant: Plant, ctl, q0, qd0, t_end: float, model_P: np.ndarray, *, dt: float = 1e-3,
                      extension_resolution: float = 2e-6, waist_counts: float = 4096 * 100,
                      filter_hz: float = 50.0, latency: int = 1, observer=None) -> Run:
    """Like :func:`simulate` (zero-order hold) but the controller sees what the robot would:
    actuator extensions quantised to ``extension_resolution`` [m] and mapped back through
    l^-1 (14) of the model, the waist quantised to ``waist_counts`` per turn, velocities by
    finite differences through a first-order ``filter_hz`` low-pass, and its output applied
    ``latency`` periods late. ``observer`` (another controller of the same path) is evaluated on
    the TRUE state with dt = 0 and its diagnostics recorded instead of ctl's, for honest metrics."""
    from cpmctl.model.actuators import actuator_maps_k, joint_angles_from_extension_k

    n = int(round(t_end / dt))
    q = np.array(q0, dtype=float)
    qd = np.array(qd0, dtype=float)
    d, dl, ddl, q_act = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    waist_step = 2.0 * np.pi / waist_counts

    def measure(qt):
        actuator_maps_k(qt, model_P, d, dl, ddl)
        joint_angles_from_extension_k(np.round(d / extension_resolution) * extension_resolution, model_P, q_act)
        return np.concatenate(([np.round(qt[0] / waist_step) * waist_step], q_act))

    q_prev = measure(q)
    vel = np.zeros(4)
    a = dt / (dt + 1.0 / (2.0 * np.pi * filter_hz))
    pending = [np.zeros(4)] * latency
    out = Run(np.arange(n) * dt, np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 4)),
              np.zeros((n, ctl.diag.size)), np.zeros(n, dtype=np.int64))
    for k in range(n):
        qm = measure(q)
        vel += a * ((qm - q_prev) / dt - vel)
        q_prev = qm
        out.flags[k] = ctl.step(qm, vel.copy(), dt)
        pending.append(ctl.u.copy())
        u = pending.pop(0)
        if observer is not None:
            observer.step(q, qd, 0.0)
            out.diag[k] = observer.diag
        else:
            out.diag[k] = ctl.diag
        out.q[k], out.qd[k], out.u[k] = q, qd, u
        k1q, k1v = qd, plant.accel(q, qd, u)
        k2q, k2v = qd + 0.5 * dt * k1v, plant.accel(q + 0.5 * dt * k1q, qd + 0.5 * dt * k1v, u)
        k3q, k3v = qd + 0.5 * dt * k2v, plant.accel(q + 0.5 * dt * k2q, qd + 0.5 * dt * k2v, u)
        k4q, k4v = qd + dt * k3v, plant.accel(q + dt * k3q, qd + dt * k3v, u)
        q = q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return out


def ideal_transmission(control):
    """``control`` with the law's screw-friction term off: this simulator's plant is the ideal (15),
    and a test that makes the plant exactly the controller's model needs the model ideal too."""
    import dataclasses

    c = control.controllers
    return dataclasses.replace(control, controllers=dataclasses.replace(
        c, screw_friction=dataclasses.replace(c.screw_friction, enabled=False)))
