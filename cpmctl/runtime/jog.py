"""Jog: a moving joint-space reference for the servo, bounded in velocity, under a lease.

* Joint jog: joint i moves at v [rad/s], |v| <= max_joint_velocity[i].
* Cartesian jog: the wrist point y_{1:3} of h(q) moves at v [m/s] along x, y or z of the base frame,
  |v| <= max_cartesian_velocity, with the pitch y4 held: q'_ref = J_h(q_ref)^-1 [v; 0] (J_h = dh/dq).
  If that asks a joint for more than its bound, the whole vector is scaled down (same direction).
* The reference q_ref integrates q'_ref, stops at the soft joint limits (a jog into a limit just
  stops there) and never runs more than ``max_lead`` ahead of the measured q.
* Lease (like a dead-man switch): a jog lapses to HOLD unless renewed within ``lease`` (<= 200 ms).
  The cycle that first sees ``now >= renewed + lease`` ends it, so the arm's reference stops within
  lease + one period of the last renewal; a dead client never leaves the arm moving.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cpmctl.config.runtime import JogConfig
from cpmctl.control.linalg import lu_factor_k, lu_inverse_k, lu_solve_k, norm1_k
from cpmctl.errors import CommandError
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.kinematics import output_jacobian_k

AXES = ("x", "y", "z")
JOG_OK = 0
JOG_AT_LIMIT = 1  # a joint reached its soft limit; that motion stopped
JOG_SINGULAR = 2  # J_h(q_ref) too ill-conditioned for a Cartesian jog
JOG_LAGGING = 4  # the reference waits for the arm (|q_ref - q| at max_lead)
JW_LEN = 16 + 16 + 4 + 4 + 4 + 4  # J, LU, pivots, rhs, col, tmp
CARTESIAN_RCOND_FLOOR = 1e-3


@njit(cache=True)
def cartesian_joint_rates_k(q_ref, v, P, vmax, work, qd_out):
    """q'_ref = J_h(q_ref)^-1 [v; 0], scaled so |q'_i| <= vmax[i]. Returns JOG_OK or JOG_SINGULAR."""
    J = work[0:16].reshape((4, 4))
    lu = work[16:32].reshape((4, 4))
    piv = work[32:36]
    rhs = work[36:40]
    col = work[40:44]
    tmp = work[44:48]
    output_jacobian_k(q_ref, P, J)
    for i in range(4):
        for j in range(4):
            lu[i, j] = J[i, j]
    nj = norm1_k(J, 4)
    if not lu_factor_k(lu, piv, 4):
        for i in range(4):
            qd_out[i] = 0.0
        return JOG_SINGULAR
    lu_inverse_k(lu, piv, J, col, tmp, 4)  # J now holds J^-1
    rc = 1.0 / (nj * norm1_k(J, 4))
    if not (rc >= CARTESIAN_RCOND_FLOOR):
        for i in range(4):
            qd_out[i] = 0.0
        return JOG_SINGULAR
    for i in range(3):
        rhs[i] = v[i]
    rhs[3] = 0.0  # hold the pitch y4
    lu_solve_k(lu, piv, rhs, qd_out, 4)
    scale = 1.0
    for i in range(4):
        a = abs(qd_out[i])
        if a > vmax[i] and a * scale > vmax[i]:
            scale = vmax[i] / a
    for i in range(4):
        qd_out[i] *= scale
    return JOG_OK


@njit(cache=True)
def outward_k(x, rate, lo, hi):
    """True when x is outside [lo, hi] and moving further out (moving back in is allowed)."""
    return (x < lo and rate < 0.0) or (x > hi and rate > 0.0)


@njit(cache=True)
def advance_reference_k(q, q_ref, qd_ref, dt, lo, hi, max_lead, joint_wise):
    """q_ref += q'_ref dt inside [lo, hi], at most max_lead ahead of q; returns JOG_* flags.

    ``joint_wise``: a joint at its limit stops alone (joint jog); otherwise every joint stops, so
    a Cartesian jog never bends off its line.
    """
    flags = 0
    for i in range(4):
        nxt = q_ref[i] + qd_ref[i] * dt
        if (nxt - q[i]) * qd_ref[i] > 0.0 and abs(nxt - q[i]) > max_lead:
            flags |= JOG_LAGGING
        if outward_k(nxt, qd_ref[i], lo[i], hi[i]):
            flags |= JOG_AT_LIMIT
    if flags & JOG_AT_LIMIT and not joint_wise:
        for i in range(4):
            qd_ref[i] = 0.0
        return flags
    for i in range(4):
        nxt = q_ref[i] + qd_ref[i] * dt
        if outward_k(nxt, qd_ref[i], lo[i], hi[i]):
            qd_ref[i] = 0.0
            continue
        if (nxt - q[i]) * qd_ref[i] > 0.0 and abs(nxt - q[i]) > max_lead:
            continue  # wait for the arm; keep the feed-forward rate
        q_ref[i] = nxt
    return flags


class Jog:
    """The active jog request (if any) and its reference generator."""

    def __init__(self, cfg: JogConfig, P: np.ndarray, soft_lo: np.ndarray, soft_hi: np.ndarray):
        self.cfg = cfg
        self.P = P
        self.lo = np.ascontiguousarray(soft_lo, dtype=float)
        self.hi = np.ascontiguousarray(soft_hi, dtype=float)
        self.vmax = np.asarray(cfg.max_joint_velocity, dtype=float)
        self.kind = ""  # "joint" | "cartesian" | "" (none)
        self.index = -1  # joint 0..3 or Cartesian axis 0..2
        self.velocity = 0.0  # rad/s or m/s
        self.renewed = -math.inf  # s
        self.started = -math.inf
        self.flags = 0
        self._v = np.zeros(3)
        self._w = np.zeros(JW_LEN)
        self._qd = np.zeros(4)

    @property
    def lease(self) -> float:
        return self.cfg.lease

    def validate(self, joint: int | None, axis: str | None, velocity: float) -> tuple[str, int, float]:
        """(kind, index, velocity) from a command, or CommandError naming what is wrong."""
        if (joint is None) == (axis is None):
            raise CommandError("jog: give exactly one of 'joint' (1..4) or 'axis' (x, y, z)")
        if not isinstance(velocity, (int, float)) or isinstance(velocity, bool) or not math.isfinite(velocity):
            raise CommandError(f"jog: 'velocity' must be a finite number, got {velocity!r}")
        if joint is not None:
            if not isinstance(joint, int) or isinstance(joint, bool) or not 1 <= joint <= 4:
                raise CommandError(f"jog: 'joint' must be 1..4 (1 waist, 2 shoulder, 3 elbow, 4 wrist), got {joint!r}")
            vmax = float(self.vmax[joint - 1])
            if abs(velocity) > vmax:
                raise CommandError(f"jog: joint {joint} velocity {velocity:g} rad/s exceeds the limit {vmax:g} rad/s")
            return "joint", joint - 1, float(velocity)
        if axis not in AXES:
            raise CommandError(f"jog: 'axis' must be one of x, y, z, got {axis!r}")
        vmax = self.cfg.max_cartesian_velocity
        if abs(velocity) > vmax:
            raise CommandError(f"jog: axis {axis} velocity {velocity:g} m/s exceeds the limit {vmax:g} m/s")
        return "cartesian", AXES.index(axis), float(velocity)

    def begin(self, kind: str, index: int, velocity: float, now: float) -> None:
        """Start or replace the jog request (also renews the lease)."""
        self.kind, self.index, self.velocity = kind, index, velocity
        self.renewed = now
        self.started = now
        self.flags = 0

    def renew(self, now: float) -> None:
        self.renewed = now

    def end(self) -> None:
        self.kind = ""
        self.velocity = 0.0

    def expired(self, now: float) -> bool:
        return now - self.renewed >= self.cfg.lease - 1e-9  # (float time: 10.35 - 10.15 < 0.2)

    def step(self, q: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray, dt: float) -> int:
        """Advance the reference one cycle; fills qd_ref, updates q_ref; returns JOG_* flags."""
        qd_ref[:] = 0.0
        if self.kind == "joint":
            qd_ref[self.index] = self.velocity
            flags = advance_reference_k(q, q_ref, qd_ref, dt, self.lo, self.hi, self.cfg.max_lead, True)
        elif self.kind == "cartesian":
            self._v[:] = 0.0
            self._v[self.index] = self.velocity
            flags = cartesian_joint_rates_k(q_ref, self._v, self.P, self.vmax, self._w, qd_ref)
            if flags == JOG_OK:
                flags = advance_reference_k(q, q_ref, qd_ref, dt, self.lo, self.hi, self.cfg.max_lead, False)
        else:
            flags = JOG_OK
        self.flags = flags
        return flags

    def describe(self) -> dict:
        if not self.kind:
            return {"active": False}
        unit = "rad/s" if self.kind == "joint" else "m/s"
        target = self.index + 1 if self.kind == "joint" else AXES[self.index]
        return {"active": True, "kind": self.kind, "target": target, "velocity": self.velocity, "unit": unit,
                "at_limit": bool(self.flags & JOG_AT_LIMIT), "singular": bool(self.flags & JOG_SINGULAR)}


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
