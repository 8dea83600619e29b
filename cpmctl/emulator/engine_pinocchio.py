"""The second plant engine (``plant.engine: pinocchio``): an independent truth for the emulator.

Rigid body: pinocchio's CRBA and RNEA on the 10-coordinate tree of :mod:`cpmctl.emulator.pin_chain`
(arm + actuator housings and rods as bodies). The actuator coordinates follow q through the loop
closure Q = g(q) (:mod:`cpmctl.emulator.pin_constraint`), Q' = G q', Q'' = G q'' + gamma, so the
reduced equations are the projection of the tree's (d'Alembert / Kane):

    G^T M_tree(Q) G q'' = G^T (f - rnea(Q, Q', gamma)),      rnea(Q, Q', gamma) = M_tree gamma + C Q' + g

with f the generalised forces on the tree: joint friction at q, motor (or transmission) force and
end stops on each actuator's prismatic rod coordinate s, motor torque at the waist. Motors,
transmissions and amplifier: :mod:`cpmctl.emulator.structural`. Nothing here imports the model's
dynamics (:mod:`cpmctl.model`); :func:`cpmctl.emulator.true_params.true_params` only applies the
scenario's scaling to the cpm.yaml parameters (the same true parameters both engines use), and the
self-locking drives are the native engine's plant-side law (:mod:`cpmctl.emulator.self_lock`) fed
with this engine's own load: on the motor side of an elastic transmission (normal load: the
contact force), at the joint of a rigid one (normal load: G^T rnea = C q' + G); the anchors
(``lock_anchor``) are plant state, slid after each RK4 step (docs/plant-engines.md).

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
from cpmctl.emulator.self_lock import add_lock_torque_k, lock_spring_energy_k, preload_anchors_k, slide_anchors_k
from cpmctl.emulator.true_params import pack_friction, pack_self_locking, true_params
from cpmctl.errors import ModelError

STATE = 20
_LAYOUT = T.LAYOUT
_LOAD = (ARM_Q[0], ROD_Q[0], ROD_Q[1], ROD_Q[2])  # load coordinate of axis i in Q: q1, s_shoulder, s_elbow, s_wrist


@njit(cache=True)
def plant_friction_k(qd, Xf, tau):
    """The plant-side joint friction tau (4,) at q' (the native engine's law, one call; the
    self-locking drives are added separately, in :func:`derivative_k`)."""
    joint_friction_k(qd, Xf, tau)


@njit(cache=True)
def _column(c, gphi, gs, rows, vals):
    """The nonzeros of column c of the 10 x 4 velocity map Q' = G q' (1 for the waist, 3 else)."""
    rows[0] = ARM_Q[c]
    vals[0] = 1.0
    if c == 0:
        return 1
    rows[1] = HOUSING_Q[c - 1]
    vals[1] = gphi[c - 1]
    rows[2] = ROD_Q[c - 1]
    vals[2] = gs[c - 1]
    return 3


@njit(cache=True)
def lock_coordinates_k(x, Q, QD, gs, S, lq, lqd, ldl):
    """Where each drive's self-locking contact sits (the series choice, docs/plant-engines.md):
    on the MOTOR side m (load units; l' = 1, the contact spring is the nut's k_ax itself) where the
    transmission is elastic, at the joint q (l' = l'(q)) where it is rigid."""
    for i in range(4):
        if S[T.NS * i + T.ELASTIC] != 0.0:
            lq[i] = x[8 + i]
            lqd[i] = x[12 + i]
            if i > 0:
                ldl[i - 1] = 1.0
        else:
            lq[i] = x[i]
            lqd[i] = x[4 + i]
            if i > 0:
                ldl[i - 1] = gs[i - 1]


@njit(cache=True)
def derivative_k(xs, usat, Mt, b, QD, Q, gphi, gs, gamma, S, Xf, f, Mr, rhs, piv, tau, anchor, L, lq, lqd, ldl,
                 ltau, gains, ftr, xdot):
    """xdot (20,) at the stage state xs. In: Mt, crba's upper triangle; b, the tree's nonlinear
    effects C Q' + g at (Q, Q'). Both are overwritten (b becomes rnea(Q, Q', gamma) + motor terms).
    Out besides xdot: L (4,), the self-locking drives' normal load; gains (2,4), their k and c;
    ftr (4,), the elastic transmissions' contact forces."""
    for a in range(N_Q):
        f[a] = 0.0
    plant_friction_k(xs[4:8], Xf, tau)
    for i in range(4):
        f[ARM_Q[i]] = tau[i]
    # Symmetrise M_tree from its upper triangle; b += M_tree gamma
    for a in range(N_Q):
        for c in range(a + 1, N_Q):
            Mt[c, a] = Mt[a, c]
    for a in range(N_Q):
        acc = 0.0
        for c in range(N_Q):
            acc += Mt[a, c] * gamma[c]
        b[a] += acc
    rows = np.empty((4, 3), dtype=np.int64)
    vals = np.empty((4, 3))
    nnz = np.empty(4, dtype=np.int64)
    for c in range(4):
        nnz[c] = _column(c, gphi, gs, rows[c], vals[c])
    # the self-locking drives (cpmctl.emulator.self_lock): normal load L = the rigid-body load
    # G^T rnea(Q, Q', gamma) = C q' + G of the joint (rigid axis) or the nut's / worm's contact force
    # F_tr (elastic axis: the lock sits on the motor side, in series behind the play and compliance)
    lock_coordinates_k(xs, Q, QD, gs, S, lq, lqd, ldl)
    for i in range(4):
        k = _LOAD[i]
        ftr[i] = 0.0
        if S[T.NS * i + T.ELASTIC] != 0.0:
            ftr[i] = T.transmission_force_k(i, xs[8 + i] - Q[k], xs[12 + i] - QD[k], S)
            L[i] = ftr[i]
        else:
            acc = 0.0
            for u in range(nnz[i]):
                acc += vals[i, u] * b[rows[i, u]]
            L[i] = acc
        ltau[i] = 0.0
    add_lock_torque_k(lq, lqd, L, ldl, anchor, Xf, gains, ltau)
    # motors, transmissions, end stops
    for i in range(4):
        base = T.NS * i
        k = _LOAD[i]
        if i > 0:
            f[k] += T.end_stop_force_k(i, Q[k], QD[k], S)
        if S[base + T.ELASTIC] == 0.0:
            force, di = T.motor_force_k(i, usat[i], xs[16 + i], QD[k], S)
            f[k] += force
            f[ARM_Q[i]] += ltau[i]
            Mt[k, k] += S[base + T.M_ROT]
            b[k] += S[base + T.M_ROT] * gamma[k]
            xdot[8 + i] = QD[k]  # m follows the load (not a state)
            xdot[12 + i] = 0.0
        else:
            w = xs[12 + i]
            force, di = T.motor_force_k(i, usat[i], xs[16 + i], w, S)
            f[k] += ftr[i]
            xdot[8 + i] = w
            xdot[12 + i] = (force - ftr[i] + ltau[i]) / S[base + T.M_ROT]
        xdot[16 + i] = di
    # reduced equations G^T M G q'' = G^T (f - b), over the nonzeros of G
    for r in range(4):
        acc = 0.0
        for u in range(nnz[r]):
            a = rows[r, u]
            acc += vals[r, u] * (f[a] - b[a])
        rhs[r] = acc
        for c in range(r, 4):
            s = 0.0
            for u in range(nnz[r]):
                for v in range(nnz[c]):
                    s += vals[r, u] * Mt[rows[r, u], rows[c, v]] * vals[c, v]
            Mr[r, c] = s
            Mr[c, r] = s
    lu_factor_k(Mr, piv, 4)
    lu_solve_k(Mr, piv, rhs, xdot[4:8], 4)
    for i in range(4):
        xdot[i] = xs[4 + i]


# the scratch vector W of one plant: offsets of its pieces
W_XS, W_Q, W_QD, W_GAMMA, W_GPHI, W_GS, W_F, W_RHS, W_PIV, W_TAU, W_USAT, W_MR = (
    0, 20, 30, 40, 50, 53, 56, 66, 70, 74, 78, 82)
W_LOAD, W_LQ, W_LQD, W_LDL, W_LTAU, W_GAINS = 98, 102, 106, 110, 113, 117  # the self-locking drives
W_FTR = 125
W_LEN = 129


@njit(cache=True)
def start_k(x, W, C):
    """The first RK4 stage's state is x: its tree coordinates (loop closure)."""
    xs = W[W_XS : W_XS + STATE]
    for i in range(STATE):
        xs[i] = x[i]
    loop_closure_k(xs[0:4], xs[4:8], C, W[W_Q : W_Q + N_Q], W[W_QD : W_QD + N_Q], W[W_GPHI : W_GPHI + 3],
                   W[W_GS : W_GS + 3], W[W_GAMMA : W_GAMMA + N_Q])


@njit(cache=True)
def stage_k(stage, x, anchor, K, W, Mt, nle, S, Xf, C, h):
    """RK4 stage ``stage`` (0..3): its derivative into K[stage] from pinocchio's Mt, nle at the
    stage state, then the next stage's state and tree coordinates (after stage 3: x advanced and
    the self-locking anchors (4,) slid, with the load and gains of the last stage)."""
    xs = W[W_XS : W_XS + STATE]
    Q = W[W_Q : W_Q + N_Q]
    QD = W[W_QD : W_QD + N_Q]
    gamma = W[W_GAMMA : W_GAMMA + N_Q]
    gphi = W[W_GPHI : W_GPHI + 3]
    gs = W[W_GS : W_GS + 3]
    derivative_k(xs, W[W_USAT : W_USAT + 4], Mt, nle, QD, Q, gphi, gs, gamma, S, Xf, W[W_F : W_F + N_Q],
                 W[W_MR : W_MR + 16].reshape((4, 4)), W[W_RHS : W_RHS + 4], W[W_PIV : W_PIV + 4],
                 W[W_TAU : W_TAU + 4], anchor, W[W_LOAD : W_LOAD + 4], W[W_LQ : W_LQ + 4], W[W_LQD : W_LQD + 4],
                 W[W_LDL : W_LDL + 3], W[W_LTAU : W_LTAU + 4], W[W_GAINS : W_GAINS + 8].reshape((2, 4)),
                 W[W_FTR : W_FTR + 4], K[stage])
    if stage < 3:
        c = h if stage == 2 else 0.5 * h
        for i in range(STATE):
            xs[i] = x[i] + c * K[stage, i]
    else:
        for i in range(STATE):
            x[i] += h / 6.0 * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i] + K[3, i])
            xs[i] = x[i]
    loop_closure_k(xs[0:4], xs[4:8], C, Q, QD, gphi, gs, gamma)
    if stage == 3:
        lq = W[W_LQ : W_LQ + 4]
        lock_coordinates_k(x, Q, QD, gs, S, lq, W[W_LQD : W_LQD + 4], W[W_LDL : W_LDL + 3])
        slide_anchors_k(lq, W[W_LOAD : W_LOAD + 4], anchor, Xf, W[W_GAINS : W_GAINS + 8].reshape((2, 4)))


@njit(cache=True)
def motor_side_view_k(x, Q, S, meas):
    """What the encoders see: waist motor-shaft angle r_1 m_1 [rad] (or r_1 q_1 with the encoder on the
    arm side of the worm), motor-side extensions m_2..m_4 [m]."""
    for i in range(4):
        if S[T.NS * i + T.ELASTIC] == 0.0:
            x[8 + i] = Q[_LOAD[i]]
    meas[0] = S[T.RATIO] * (x[0] if S[T.WAIST_ENC_ARM] != 0.0 else x[8])
    for i in range(1, 4):
        meas[i] = x[8 + i]


def friction_vector(cfg: EmulatorConfig) -> np.ndarray:
    """The friction and self-locking blocks of the plant's X vector (:mod:`cpmctl.emulator.plant_layout`)."""
    Xf = np.zeros(X.X_LEN)
    pack_friction(cfg, Xf)
    pack_self_locking(cfg, Xf)
    return Xf


_layout_checked = False


def _check_layout() -> None:
    global _layout_checked
    if not _layout_checked:
        from cpmctl.emulator import pin_constraint

        T.check_layout(T.layout_seen_k, pin_constraint.layout_seen_k, layout_seen_k)
        _layout_checked = True


class PinocchioPlant:
    """The same interface as :class:`cpmctl.emulator.plant.TruePlant`, on the independent engine."""

    def __init__(self, cfg: EmulatorConfig):
        self.pin = import_pinocchio(cfg.source)
        _check_layout()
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
        self._W = W = z(W_LEN)
        self._Q, self._QD, self._gamma = W[W_Q : W_Q + N_Q], W[W_QD : W_QD + N_Q], W[W_GAMMA : W_GAMMA + N_Q]
        self._gphi, self._gs = W[W_GPHI : W_GPHI + 3], W[W_GS : W_GS + 3]
        self._usat = W[W_USAT : W_USAT + 4]
        self._k = z((4, STATE))  # RK4 stages k1..k4
        self.x = z(STATE)
        self.lock_anchor = z(4)  # the self-locking drives' friction anchors (plant state, docs/plant-engines.md)
        self._lq, self._ldl = W[W_LQ : W_LQ + 4], W[W_LDL : W_LDL + 3]
        self._gains = W[W_GAINS : W_GAINS + 8].reshape((2, 4))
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
        self._preload_lock()
        motor_side_view_k(self.x, self._Q, self.S, self.encoder_view)
        self.u_applied[:] = 0.0
        self.limited_mask = 0
        self.cycles = 0

    def _preload_lock(self) -> None:
        """As after standing still: each drive carries the static load at (q, q'), the rigid-body
        load C q' + G (pinocchio's rnea with Q'' = gamma). An elastic axis carries it through its
        transmission (the motor side placed at the flank, deflected by F / k) into the lock on the
        motor side; a rigid axis in the lock at the joint. Lock off: the anchors sit at the state."""
        load = np.zeros(4)
        if self.Xf[X.LOCK_ON] != 0.0:
            pin, S = self.pin, self.S
            joint_load = self._g_matrix().T @ pin.rnea(self.model, self.data, self._Q, self._QD, self._gamma)
            for i in range(4):
                base = T.NS * i
                if S[base + T.ELASTIC] == 0.0:
                    load[i] = joint_load[i]
                    continue
                F = joint_load[i] / (1.0 if i == 0 else self._gs[i - 1])  # on the load coordinate
                if abs(F) > 1e-9:  # a load (not rounding of zero, as at the vertical waist): take up the play
                    self.x[8 + i] = self._Q[_LOAD[i]] + np.sign(F) * (0.5 * S[base + T.GAP] + abs(F) / S[base + T.K_TR])
                load[i] = T.transmission_force_k(i, self.x[8 + i] - self._Q[_LOAD[i]], 0.0, S)
        lock_coordinates_k(self.x, self._Q, self._QD, self._gs, self.S, self._lq, self._W[W_LQD : W_LQD + 4], self._ldl)
        preload_anchors_k(self._lq, load, self._ldl, self.lock_anchor, self.Xf, self._gains)

    def _g_matrix(self) -> np.ndarray:
        """G (10 x 4), Q' = G q', at the last loop closure."""
        G = np.zeros((N_Q, 4))
        for i in range(4):
            G[ARM_Q[i], i] = 1.0
        for j in range(3):
            G[HOUSING_Q[j], j + 1], G[ROD_Q[j], j + 1] = self._gphi[j], self._gs[j]
        return G

    def _close(self, x=None):
        x = self.x if x is None else x
        loop_closure_k(x[0:4], x[4:8], self.C, self._Q, self._QD, self._gphi, self._gs, self._gamma)

    def step(self, u) -> int:
        """Advance one control period with voltages u (4,) [V]; returns the clip mask.

        Hot path: per RK4 stage two pinocchio calls (crba, nonLinearEffects) and one kernel."""
        u_arr = u if isinstance(u, np.ndarray) and u.dtype == np.float64 else np.asarray(u, dtype=np.float64)
        self.limited_mask = T.amplifier_k(u_arr, self.S, self._usat)
        x, K, W, S, Xf, C, h = self.x, self._k, self._W, self.S, self.Xf, self.C, self.h
        anchor = self.lock_anchor
        Q, QD, model, data = self._Q, self._QD, self.model, self.data
        crba, nle = self.pin.crba, self.pin.nonLinearEffects
        start_k(x, W, C)
        for _ in range(self.substeps):
            for stage in range(4):
                stage_k(stage, x, anchor, K, W, crba(model, data, Q), nle(model, data, Q, QD), S, Xf, C, h)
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
        """Kinetic (tree + rotors) + gravity + end-stop, transmission and drive-lock springs [J]."""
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
        lock_coordinates_k(self.x, Q, QD, self._gs, S, self._lq, self._W[W_LQD : W_LQD + 4], self._ldl)
        e += lock_spring_energy_k(self._lq, self.lock_anchor, self._ldl, self.Xf, self._gains)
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
        G = self._g_matrix()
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


@njit(cache=True)
def layout_seen_k():
    """The index layout this module's cached kernels were compiled with."""
    return _LAYOUT
