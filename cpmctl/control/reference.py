"""A plain NumPy reference of the path-following law (no numba), for tests and the benchmark.

The same law as :func:`cpmctl.control.tfl.path_follow_step_k`, written the textbook way:
full Hessian matrices of phi instead of the kernel's closed-form contractions, alpha and beta
formed with ``np.linalg.solve(M, .)`` and u with ``np.linalg.solve(beta, .)`` (22), the robust law
(27) as a matrix expression. The rigid-body terms D, dD/dq, G run as plain Python through the
generated code's ``.py_func``; the Christoffel contraction and the motor terms of (15)
(docs/model.md#combined-model) are re-derived here in NumPy. Tests assert that both implementations agree.
"""

from __future__ import annotations

import math

import numpy as np

from cpmctl.control import layout as L
from cpmctl.control.gains import transversal_pair
from cpmctl.model import layout as ML
from cpmctl.model._generated_rigid_body import rb_gravity_pi, rb_mass_matrix_and_partials_pi
from cpmctl.model.kinematics import output_jacobian_dot_qd_k, output_jacobian_k, wrist_output_k
from cpmctl.paths import layout as PL


def circle_terms(pp: np.ndarray, y: np.ndarray):
    """(phi (4,), grad (4,4), hessians (4,4,4), rho_c, distance) of the circle (18)-(19) at y."""
    o = pp[PL.C_CENTRE : PL.C_CENTRE + 3]
    Y = pp[PL.C_FRAME : PL.C_FRAME + 9].reshape(3, 3).T  # columns Y_c1, Y_c2, Y_c3
    r, psi = pp[PL.C_RADIUS], pp[PL.C_PSI]
    a, b, c = Y.T @ (y[:3] - o)
    rho2 = a * a + b * b
    rho = math.sqrt(rho2)
    phi = np.array([r * math.atan2(b, a), (rho2 - r * r) / (2 * r), c, y[3] - psi])
    # gradients and Hessians in circle coordinates (a, b, c), then rotated: d/dp = Y d/dyc
    gc = np.array([[-r * b / rho2, r * a / rho2, 0.0], [a / r, b / r, 0.0], [0.0, 0.0, 1.0]])
    hc = np.zeros((3, 3, 3))
    hc[0] = r / rho2**2 * np.array([[2 * a * b, b * b - a * a, 0.0], [b * b - a * a, -2 * a * b, 0.0], [0, 0, 0]])
    hc[1] = np.diag([1.0, 1.0, 0.0]) / r
    grad = np.zeros((4, 4))
    hess = np.zeros((4, 4, 4))
    grad[:3, :3] = gc @ Y.T
    grad[3, 3] = 1.0
    for k in range(3):
        hess[k, :3, :3] = Y @ hc[k] @ Y.T
    dist = math.hypot(rho - r, c)
    return phi, grad, hess, rho, dist


def model_terms(q: np.ndarray, qd: np.ndarray, P: np.ndarray):
    """(M, C~ q' + G, A, dl/dq) of (15), in NumPy (rigid body via the generated code's py_func)."""
    geo = P[ML.D1 : ML.D1 + 4]
    pi = P[ML.PI0 : ML.PI0 + ML.PI_LEN]
    D = np.zeros((4, 4))
    dD = np.zeros((4, 4, 4))
    G = np.zeros(4)
    rb_mass_matrix_and_partials_pi.py_func(q, geo, pi, D, dD)
    rb_gravity_pi.py_func(q, geo, pi, P[ML.GRAVITY], G)
    # Christoffel: (C q')_k = sum_ij (dD_kj/dq_i - 1/2 dD_ij/dq_k) q'_i q'_j, dD[k] = dD/dq_k
    Cqd = np.einsum("ikj,i,j->k", dD, qd, qd) - 0.5 * np.einsum("kij,i,j->k", dD, qd, qd)
    M = D.copy()
    bias = Cqd + G
    A = np.zeros((4, 4))
    mot = lambda j, k: P[ML.mot_index(j, k)]
    r1 = mot(0, ML.MOT_R)
    M[0, 0] += r1**2 * mot(0, ML.MOT_JM)
    bias[0] += r1**2 * mot(0, ML.MOT_B) * qd[0]
    A[0, 0] = r1 * mot(0, ML.MOT_K)
    dls = np.zeros(3)
    for k in range(3):
        j = k + 1
        a_k, h_k = P[ML.act_index(k, ML.ACT_A)], P[ML.act_index(k, ML.ACT_H)]
        th = q[j] + P[ML.act_index(k, ML.ACT_BETA)]
        ah = a_k * h_k
        length = math.sqrt(a_k**2 + h_k**2 - 2 * ah * math.cos(th))
        dl = ah * math.sin(th) / length  # l' (docs/model.md#actuator-maps)
        ddl = (ah * math.cos(th) - dl * dl) / length
        rr = mot(j, ML.MOT_R) * mot(j, ML.MOT_RHO)
        M[j, j] += rr * mot(j, ML.MOT_JM) * dl * dl
        bias[j] += rr * dl * (mot(j, ML.MOT_JM) * ddl * qd[j] + mot(j, ML.MOT_B) * dl) * qd[j]
        A[j, j] = rr * mot(j, ML.MOT_K) * dl
        dls[k] = dl
    return M, bias, A, dls


class ReferenceFollower:
    """NumPy twin of :class:`cpmctl.control.runner.PathFollower` (circle paths only)."""

    def __init__(self, P: np.ndarray, path, gains: np.ndarray):
        self.P = np.asarray(P, dtype=float)
        self.pp = np.asarray(path.params(), dtype=float)
        self.gains = np.asarray(gains, dtype=float)
        self.state = np.zeros(L.TFL_STATE_LEN)
        self.u = np.zeros(4)
        self.diag = np.zeros(L.DIAG_LEN)
        g = self.gains
        self.K = g[L.G_K : L.G_K + 18].reshape(3, 6)
        self.K0 = g[L.G_K0 : L.G_K0 + 18].reshape(3, 6)
        self.K1 = g[L.G_K1 : L.G_K1 + 18].reshape(3, 6)
        self.B_perp = transversal_pair()[1]

    def step(self, q, qd, dt: float) -> int:
        """One cycle; fills self.u and self.diag like the kernel; returns the flags."""
        g, st, diag = self.gains, self.state, self.diag
        diag[:] = 0.0
        self.u[:] = 0.0
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and math.isfinite(dt)):
            return self._finish(L.F_NONFINITE)
        flags = 0
        y = np.zeros(4)
        Jh = np.zeros((4, 4))
        jdq = np.zeros(4)
        wrist_output_k.py_func(q, self.P, y)
        output_jacobian_k.py_func(q, self.P, Jh)
        output_jacobian_dot_qd_k.py_func(q, qd, self.P, jdq)
        yd = Jh @ qd
        r = self.pp[PL.C_RADIUS]
        with np.errstate(all="ignore"):
            phi, grad, hess, rho, dist = circle_terms(self.pp, y)
        on_axis = rho < 1e-12 * r
        if on_axis:
            phi[0] = 0.0
            grad[0] = 0.0
            hess[0] = 0.0
        Jphi = grad @ Jh  # J_phi
        dJphi_qd = grad @ jdq + np.einsum("kij,i,j->k", hess, yd, yd)  # dJ_phi/dt q'
        rates = Jphi @ qd  # L_f phi
        xi = np.array([phi[1], rates[1], phi[2], rates[2], phi[3], rates[3]])
        speed = rates[0]
        if not on_axis:
            if st[L.S_STARTED] == 0.0:
                st[L.S_ARC] = phi[0]
                st[L.S_STARTED] = 1.0
            else:
                period = 2 * math.pi * r
                d = phi[0] - st[L.S_PI_PREV]
                st[L.S_ARC] += d - period * math.floor(d / period + 0.5)
            st[L.S_PI_PREV] = phi[0]
        diag[L.D_XI : L.D_XI + 6] = xi
        diag[L.D_ETA : L.D_ETA + 2] = st[L.S_ARC], speed
        diag[L.D_DISTANCE] = dist
        diag[L.D_RHO_C] = rho
        if on_axis or rho < g[L.G_CENTRE_TOL]:
            flags |= L.F_CENTRE

        M, bias, A, dls = model_terms(q, qd, self.P)
        if g[L.G_SCREW_ON] != 0.0:  # the drives' thread friction (power_screw), load L = G(q)
            Gq = model_terms(q, np.zeros(4), self.P)[1]  # at q' = 0, C~ q' + G = G
            s = np.tanh(qd / g[L.G_SCREW_VSCALE])
            if g[L.G_SCREW_DIR] == L.SCREW_DIR_BLENDED:  # commanded q'_c = J_phi^-1 e_1 eta_2^2ref
                try:
                    qc = np.linalg.solve(Jphi, np.array([g[L.G_SPEED_REF], 0.0, 0.0, 0.0]))
                except np.linalg.LinAlgError:
                    qc = np.zeros(4)
                if not np.all(np.isfinite(qc)):
                    qc = np.zeros(4)
                s = s + (1.0 - np.abs(s)) * np.tanh(qc / g[L.G_SCREW_VSCALE])
            rf, lf = g[L.G_SCREW_RAISE : L.G_SCREW_RAISE + 4], g[L.G_SCREW_LOWER : L.G_SCREW_LOWER + 4]
            f = np.where(s * Gq > 0.0, rf, lf)
            bias = bias + s * np.abs(Gq) * f
        alpha = Jphi @ np.linalg.solve(M, -bias) + dJphi_qd  # (22)
        beta = Jphi @ np.linalg.solve(M, A)
        try:
            binv = np.linalg.inv(beta)
            margin = 1.0 / (np.linalg.norm(beta, 1) * np.linalg.norm(binv, 1))
        except np.linalg.LinAlgError:
            binv = np.zeros((4, 4))
            margin = 0.0
        if not math.isfinite(margin):
            margin = 0.0
        diag[L.D_MARGIN] = margin
        auth = float(np.min(np.abs(dls)))
        diag[L.D_AUTHORITY] = auth
        if auth < g[L.G_AUTH_FLOOR]:
            flags |= L.F_AUTHORITY
        if not margin >= g[L.G_MARGIN_FLOOR]:
            flags |= L.F_SINGULAR

        err = g[L.G_SPEED_REF] - speed
        v_par = g[L.G_KP_T] * err + g[L.G_KI_T] * st[L.S_INTEGRAL]  # (24)
        n = float(np.linalg.norm(xi))
        if g[L.G_MODE] == L.MODE_ROBUST:  # (27), K2 = K1 / mu^2
            mu = g[L.G_MU]
            extra = self.K1 @ xi / n if n >= mu else (self.K1 / mu**2) * n @ xi
            v_perp = (self.K + self.K0) @ xi + extra
        else:
            v_perp = self.K @ xi
        v = np.concatenate(([v_par], v_perp))
        diag[L.D_XI_NORM] = n
        diag[L.D_V : L.D_V + 4] = v
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(alpha))):
            flags |= L.F_NONFINITE
        if flags & L.F_ZERO_OUTPUT:
            return self._finish(flags)
        u = np.linalg.solve(beta, v - alpha)  # (22)
        if not np.all(np.isfinite(u)):
            return self._finish(flags | L.F_NONFINITE)
        diag[L.D_U_RAW : L.D_U_RAW + 4] = u
        vlim = g[L.G_VLIM]
        sat = np.abs(u) > vlim
        if np.any(sat):
            flags |= L.F_SATURATED
        deepens = bool(np.any(sat & (u * binv[:, 0] * err > 0)))
        self.u[:] = np.clip(u, -vlim, vlim)
        if not deepens:
            s = st[L.S_INTEGRAL] + err * dt
            if g[L.G_KI_T] > 0:
                lim = g[L.G_ILIM_T] / g[L.G_KI_T]
                s = min(max(s, -lim), lim)
            st[L.S_INTEGRAL] = s
        return self._finish(flags)

    def _finish(self, flags: int) -> int:
        if flags & L.F_ZERO_OUTPUT:
            self.u[:] = 0.0
            self.diag[L.D_SINGULAR] = 1.0
        self.diag[~np.isfinite(self.diag)] = 0.0
        self.diag[L.D_SATURATED] = 1.0 if flags & L.F_SATURATED else 0.0
        self.diag[L.D_FLAGS] = flags
        return flags
