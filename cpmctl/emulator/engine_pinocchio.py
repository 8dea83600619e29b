"""The second plant engine (``plant.engine: pinocchio``): an independent truth for the emulator.

Rigid body: pinocchio's CRBA and RNEA on the 10-coordinate tree of :mod:`cpmctl.emulator.pin_chain`
(arm + actuator housings and rods as bodies). The actuator coordinates follow q through the loop
closure Q = g(q) (:mod:`cpmctl.emulator.pin_constraint`), Q' = G q', Q'' = G q'' + gamma, so the
reduced equations are the projection of the tree's (d'Alembert / Kane):

    G^T M_tree(Q) G q'' = G^T (f - rnea(Q, Q', gamma)),      rnea(Q, Q', gamma) = M_tree gamma + C Q' + g

with f the generalised forces on the tree: joint friction at q, motor (or transmission) force and
end stops on each actuator's prismatic rod coordinate s, motor torque at the waist. Motors,
transmissions and amplifier: :mod:`cpmctl.emulator.structural`. Nothing here imports
:mod:`cpmctl.model`; :func:`cpmctl.emulator.true_params.true_params` only applies the scenario's
scaling to the cpm.yaml parameters (the same true parameters both engines use).

State x (20,): [q (4) rad, q' (4), m (4) motor side in load units, m' (4), i (4) armature A].
For a rigid axis m, m' are not states (kept equal to the load for the encoders); i is a state only
where the inductance is > 0. Fixed-step RK4, ``plant.substeps`` per control period.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cpmctl.config.emulator import EmulatorConfig
from cpmctl.config.robot import ACTUATORS
from cpmctl.control.linalg import lu_factor_k, lu_solve_k
from cpmctl.emulator import plant_layout as X
from cpmctl.emulator import structural as T
from cpmctl.emulator.friction import joint_friction_k
from cpmctl.emulator.pin_chain import ARM_Q, HOUSING_Q, N_Q, ROD_Q, build_chain, import_pinocchio, wrist_point
from cpmctl.emulator.pin_constraint import PER_ACT, loop_closure_k
from cpmctl.emulator.true_params import true_params
from cpmctl.errors import ModelError

STATE = 20
_LOAD = (ARM_Q[0], ROD_Q[0], ROD_Q[1], ROD_Q[2])  # load coordinate of axis i in Q: q1, s_shoulder, s_elbow, s_wrist
# G[a, col] of the velocity map Q' = G q': kind of row a (0 arm, 1 housing, 2 rod) and its column
_ROW_KIND = np.zeros(N_Q, dtype=np.int64)
_ROW_COL = np.zeros(N_Q, dtype=np.int64)
for _i, _a in enumerate(ARM_Q):
    _ROW_KIND[_a], _ROW_COL[_a] = 0, _i
for _j in range(3):
    _ROW_KIND[HOUSING_Q[_j]], _ROW_COL[HOUSING_Q[_j]] = 1, _j + 1
    _ROW_KIND[ROD_Q[_j]], _ROW_COL[ROD_Q[_j]] = 2, _j + 1


@njit(cache=True)
def plant_friction_k(qd, Xf, tau):
    """The plant-side joint friction tau (4,) at q' (the native engine's law, one call: a new law such
    as self-locking replaces this body only)."""
    joint_friction_k(qd, Xf, tau)


@njit(cache=True)
def prepare_k(x, k_prev, c, x_stage, C, Q, QD, gphi, gs, gamma):
    """x_stage = x + c k_prev, then the tree's Q, Q', gamma at that stage (loop closure)."""
    for i in range(STATE):
        x_stage[i] = x[i] + c * k_prev[i]
    loop_closure_k(x_stage[0:4], x_stage[4:8], C, Q, QD, gphi, gs, gamma)


@njit(cache=True)
def _g_entry(a, col, gphi, gs):
    """G[a, col] of the 10 x 4 velocity map Q' = G q'."""
    if _ROW_COL[a] != col:
        return 0.0
    kind = _ROW_KIND[a]
    if kind == 0:
        return 1.0
    return gphi[col - 1] if kind == 1 else gs[col - 1]


@njit(cache=True)
def derivative_k(xs, usat, Mt, b, QD, Q, gphi, gs, gamma, S, Xf, f, Mr, rhs, piv, tau, xdot):
    """xdot (20,) at the stage state xs; Mt: crba's upper triangle, b = rnea(Q, Q', gamma)."""
    for a in range(N_Q):
        f[a] = 0.0
    plant_friction_k(xs[4:8], Xf, tau)
    for i in range(4):
        f[ARM_Q[i]] = tau[i]
    # Symmetrise M_tree from its upper triangle; motors, transmissions, end stops
    for a in range(N_Q):
        for c in range(a + 1, N_Q):
            Mt[c, a] = Mt[a, c]
    for i in range(4):
        base = T.NS * i
        k = _LOAD[i]
        if i > 0:
            f[k] += T.end_stop_force_k(i, Q[k], QD[k], S)
        if S[base + T.ELASTIC] == 0.0:
            force, di = T.motor_force_k(i, usat[i], xs[16 + i], QD[k], S)
            f[k] += force
            Mt[k, k] += S[base + T.M_ROT]
            b[k] += S[base + T.M_ROT] * gamma[k]
            xdot[8 + i] = QD[k]  # m follows the load (not a state)
            xdot[12 + i] = 0.0
        else:
            w = xs[12 + i]
            force, di = T.motor_force_k(i, usat[i], xs[16 + i], w, S)
            ftr = T.transmission_force_k(i, xs[8 + i] - Q[k], w - QD[k], S)
            f[k] += ftr
            xdot[8 + i] = w
            xdot[12 + i] = (force - ftr) / S[base + T.M_ROT]
        xdot[16 + i] = di
    # reduced equations G^T M G q'' = G^T (f - b)
    for r in range(4):
        acc = 0.0
        for a in range(N_Q):
            acc += _g_entry(a, r, gphi, gs) * (f[a] - b[a])
        rhs[r] = acc
        for c in range(4):
            s = 0.0
            for a in range(N_Q):
                ga = _g_entry(a, r, gphi, gs)
                if ga == 0.0:
                    continue
                for e in range(N_Q):
                    s += ga * Mt[a, e] * _g_entry(e, c, gphi, gs)
            Mr[r, c] = s
    lu_factor_k(Mr, piv, 4)
    lu_solve_k(Mr, piv, rhs, xdot[4:8], 4)
    for i in range(4):
        xdot[i] = xs[4 + i]


@njit(cache=True)
def combine_k(x, k1, k2, k3, k4, h):
    for i in range(STATE):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def motor_side_view_k(x, Q, S, meas):
    """What the encoders see: waist motor-shaft angle r_1 m_1 [rad], motor-side extensions m_2..m_4 [m]."""
    for i in range(4):
        if S[T.NS * i + T.ELASTIC] == 0.0:
            x[8 + i] = Q[_LOAD[i]]
    meas[0] = S[T.RATIO] * x[8]
    for i in range(1, 4):
        meas[i] = x[8 + i]


def friction_vector(cfg: EmulatorConfig) -> np.ndarray:
    """The friction block of the plant's X vector (:mod:`cpmctl.emulator.plant_layout`)."""
    Xf = np.zeros(X.X_LEN)
    fr = cfg.friction
    Xf[X.F_COULOMB : X.F_COULOMB + 4] = fr.coulomb
    Xf[X.F_STATIC : X.F_STATIC + 4] = fr.static
    Xf[X.V_STRIBECK : X.V_STRIBECK + 4] = fr.stribeck_velocity
    Xf[X.B_VISCOUS : X.B_VISCOUS + 4] = fr.viscous
    Xf[X.V_STICK : X.V_STICK + 4] = fr.stick_velocity
    return Xf


class PinocchioPlant:
    """The same interface as :class:`cpmctl.emulator.plant.TruePlant`, on the independent engine."""

    def __init__(self, cfg: EmulatorConfig):
        self.pin = import_pinocchio(cfg.source)
        self.cfg = cfg
        self.params = true_params(cfg)
        if cfg.plant.actuator_inertia != "varying":
            raise ModelError("the pinocchio engine models the actuators as moving bodies: plant.actuator_inertia "
                             "must be 'varying'")
        self.model, self.data = build_chain(self.params, cfg.source)
        self.C = np.array([v for n in ACTUATORS for v in self._act_row(n)])
        self.S = T.pack_structure(cfg, self.params, cfg.plant.end_stop_stiffness, cfg.plant.end_stop_damping)
        self.Xf = friction_vector(cfg)
        self.period = cfg.firmware.control_period
        self.substeps = cfg.plant.substeps
        self.h = self.period / self.substeps
        self.voltage_limit = float(self.S[T.V_LIM])
        self.waist_ratio = float(self.S[T.RATIO])
        z = np.zeros
        self._Q, self._QD, self._gamma = z(N_Q), z(N_Q), z(N_Q)
        self._gphi, self._gs = z(3), z(3)
        self._k = z((5, STATE))  # k1..k4 and a zero row
        self._xs = z(STATE)
        self._f, self._Mr, self._rhs, self._piv, self._tau = z(N_Q), z((4, 4)), z(4), z(4), z(4)
        self._usat = z(4)
        self.x = z(STATE)
        self.u_applied = z(4)
        self.limited_mask = 0
        self.cycles = 0
        self.encoder_view = z(4)
        self.reset(cfg.plant.initial_q)

    def _act_row(self, name: str) -> tuple[float, ...]:
        a = getattr(self.params.actuators, name)
        row = (a.a, a.h, a.beta, a.L, a.housing_angle)
        assert len(row) == PER_ACT
        return row

    # --- state --------------------------------------------------------------------------------
    def reset(self, q, qd=(0.0, 0.0, 0.0, 0.0)) -> None:
        self.x[:] = 0.0
        self.x[:4] = _vec4(q, "q")
        self.x[4:8] = _vec4(qd, "qd")
        self._close()
        for i in range(4):  # motor side at the load, centred in its play, moving with it
            self.x[8 + i] = self._Q[_LOAD[i]]
            self.x[12 + i] = self._QD[_LOAD[i]]
        motor_side_view_k(self.x, self._Q, self.S, self.encoder_view)
        self.u_applied[:] = 0.0
        self.limited_mask = 0
        self.cycles = 0

    def _close(self, x=None):
        x = self.x if x is None else x
        loop_closure_k(x[0:4], x[4:8], self.C, self._Q, self._QD, self._gphi, self._gs, self._gamma)

    def _derivative(self, k_prev, c, out) -> None:
        xs = self._xs
        prepare_k(self.x, k_prev, c, xs, self.C, self._Q, self._QD, self._gphi, self._gs, self._gamma)
        pin, model, data = self.pin, self.model, self.data
        Mt = pin.crba(model, data, self._Q)
        b = pin.rnea(model, data, self._Q, self._QD, self._gamma)
        derivative_k(xs, self._usat, Mt, b, self._QD, self._Q, self._gphi, self._gs, self._gamma, self.S,
                     self.Xf, self._f, self._Mr, self._rhs, self._piv, self._tau, out)

    def step(self, u) -> int:
        """Advance one control period with voltages u (4,) [V]; returns the clip mask."""
        u_arr = u if isinstance(u, np.ndarray) and u.dtype == np.float64 else np.asarray(u, dtype=np.float64)
        self.limited_mask = T.amplifier_k(u_arr, self.S, self._usat)
        k1, k2, k3, k4, zero = self._k
        h = self.h
        for _ in range(self.substeps):
            self._derivative(zero, 0.0, k1)
            self._derivative(k1, 0.5 * h, k2)
            self._derivative(k2, 0.5 * h, k3)
            self._derivative(k3, h, k4)
            combine_k(self.x, k1, k2, k3, k4, h)
        self._close()
        motor_side_view_k(self.x, self._Q, self.S, self.encoder_view)
        self.u_applied[:] = self._usat
        self.cycles += 1
        return self.limited_mask

    # --- readable truth -------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self.x[:4].copy()

    @property
    def qd(self) -> np.ndarray:
        return self.x[4:8].copy()

    @property
    def time(self) -> float:
        return self.cycles * self.period

    def extensions(self) -> np.ndarray:
        """True extensions d (3,) [m] (the arm side of any nut play)."""
        self._close()
        return self._Q[list(ROD_Q)].copy()

    def waist_motor_angle(self) -> float:
        return float(self.encoder_view[0])

    def wrist_output(self) -> np.ndarray:
        """Wrist position [m] (pinocchio forward kinematics) and pitch q2 + q3 + q4 [rad] at the TRUE q."""
        self._close()
        p = wrist_point(self.pin, self.model, self.data, self._Q)
        return np.array([p[0], p[1], p[2], self.x[1] + self.x[2] + self.x[3]])

    def energy(self) -> float:
        """Kinetic (tree + rotors) + gravity + end-stop and transmission springs [J]."""
        pin = self.pin
        self._close()
        Q, QD, S = self._Q, self._QD, self.S
        M = pin.crba(self.model, self.data, Q)
        M = np.triu(M) + np.triu(M, 1).T
        e = 0.5 * QD @ M @ QD + pin.computePotentialEnergy(self.model, self.data, Q)
        for i in range(4):
            k = _LOAD[i]
            w = QD[k] if S[T.NS * i + T.ELASTIC] == 0.0 else self.x[12 + i]
            e += 0.5 * S[T.NS * i + T.M_ROT] * w * w
            if i > 0:
                e += T.end_stop_energy_axis_k(i, Q[k], S)
            if S[T.NS * i + T.ELASTIC] != 0.0:
                e += T.transmission_energy_k(i, self.x[8 + i] - Q[k], S)
            if S[T.NS * i + T.IND] > 0.0:
                e += 0.5 * S[T.NS * i + T.IND] * self.x[16 + i] ** 2
        return float(e)

    def reduced_terms(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """(G^T M_tree G + rotors, G^T rnea(Q, Q', gamma) + rotor terms) at (q, q'): the reduced mass
        matrix and bias C q' + G of the rigid tree with rigid transmissions (tests, tools)."""
        x = np.zeros(STATE)
        x[:4], x[4:8] = _vec4(q, "q"), _vec4(qd, "qd")
        self._close(x)
        pin = self.pin
        Mt = pin.crba(self.model, self.data, self._Q).copy()
        Mt = np.triu(Mt) + np.triu(Mt, 1).T
        b = pin.rnea(self.model, self.data, self._Q, self._QD, self._gamma).copy()
        G = np.zeros((N_Q, 4))
        for i in range(4):
            G[ARM_Q[i], i] = 1.0
        for j in range(3):
            G[HOUSING_Q[j], j + 1], G[ROD_Q[j], j + 1] = self._gphi[j], self._gs[j]
        for i in range(4):
            k = _LOAD[i]
            Mt[k, k] += self.S[T.NS * i + T.M_ROT]
            b[k] += self.S[T.NS * i + T.M_ROT] * self._gamma[k] + self.S[T.NS * i + T.BL] * self._QD[k]
        return G.T @ Mt @ G, G.T @ b

    @property
    def true_params(self):
        return self.params


def _vec4(x, what: str) -> np.ndarray:
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ModelError(f"PinocchioPlant: {what} must be 4 finite numbers, got {np.asarray(x).tolist()}")
    return a
