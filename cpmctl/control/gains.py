"""Gain checks and packing for the kernels (pure NumPy; no I/O).

The transversal subsystem of (23) is xi' = A_perp xi + B_perp v_perp with
A_perp = diag(A_1, A_2, A_3), A_i = [[0, 1], [0, 0]] and B_perp = diag(B_1, B_2, B_3),
B_i = [0; 1] (as printed; B_parallel is [0; 1] too: docs/paper-corrections.md#b-parallel).
K, K0, K1 are 3x6 (docs/paper-corrections.md#dimensions-of-27). :func:`check_hurwitz` refuses
any K whose closed loop A_perp + B_perp K has an eigenvalue with real part >= 0, naming it.
"""

from __future__ import annotations

import numpy as np

from cpmctl.control import layout as L
from cpmctl.errors import GainError


def transversal_pair() -> tuple[np.ndarray, np.ndarray]:
    """(A_perp (6,6), B_perp (6,3)) of (23), xi ordered [lam1, lam1', lam2, lam2', lam3, lam3']."""
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))
    for i in range(3):
        A[2 * i, 2 * i + 1] = 1.0
        B[2 * i + 1, i] = 1.0
    return A, B


def closed_loop_matrix(K) -> np.ndarray:
    """A_perp + B_perp K (6,6)."""
    A, B = transversal_pair()
    return A + B @ _matrix(K, (3, 6), "K")


def closed_loop_poles(K) -> np.ndarray:
    """Eigenvalues of A_perp + B_perp K, sorted by real part (slowest last)."""
    ev = np.linalg.eigvals(closed_loop_matrix(K))
    return ev[np.argsort(ev.real)]


def check_hurwitz(K, what: str = "K") -> np.ndarray:
    """The closed-loop poles of K; raises GainError unless every one has a negative real part."""
    poles = closed_loop_poles(K)
    bad = poles[poles.real >= 0.0]
    if bad.size:
        p = bad[np.argmax(bad.real)]
        term = what if what.isidentifier() else f"({what})"
        raise GainError(
            f"{what}: A_perp + B_perp {term} is not Hurwitz: eigenvalue {_fmt_pole(p)} has real part "
            f">= 0 (all poles: {', '.join(_fmt_pole(x) for x in poles)})"
        )
    return poles


def _fmt_pole(p: complex) -> str:
    if abs(p.imag) < 1e-12:
        return f"{p.real:.6g}"
    return f"{p.real:.6g}{p.imag:+.6g}j"


def _matrix(x, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        dims = "x".join(map(str, shape))
        raise GainError(f"{what}: must have shape {dims}, got {'x'.join(map(str, a.shape)) or 'a scalar'}")
    if not np.all(np.isfinite(a)):
        raise GainError(f"{what}: must be finite, got {a.tolist()}")
    return a


def _scalar(x, what: str, lo: float | None = None, strict: bool = False) -> float:
    v = float(x)
    if not np.isfinite(v):
        raise GainError(f"{what}: must be finite, got {x!r}")
    if lo is not None and (v <= lo if strict else v < lo):
        raise GainError(f"{what}: must be {'>' if strict else '>='} {lo:g}, got {v:g}")
    return v


def pack_tfl_gains(
    *,
    K,
    K0,
    K1,
    mu: float,
    robust: bool,
    kp: float,
    ki: float,
    integral_limit: float,
    speed_ref: float,
    voltage_limit: float,
    margin_floor: float,
    centre_tolerance: float,
    authority_floor: float,
    screw_friction=None,
) -> np.ndarray:
    """The gains vector (TFL_GAINS_LEN,) of path_follow_step_k. Raises GainError on bad gains.

    K, K0, K1: 3x6; mu > 0 [||xi||]; kp [1/s], ki [1/s^2], integral_limit [m/s^2] of (24);
    speed_ref eta_2^2ref [m/s]; voltage_limit [V]; margin_floor on rcond_1(beta);
    centre_tolerance [m]; authority_floor on |dl/dq| [m/rad]. K and K + K0 must be Hurwitz.
    screw_friction: None (the ideal transmission of (15)) or (raise (4,), lower (4,), v_s [rad/s]
    [, direction "measured" | "blended"]), the thread-friction term (:mod:`cpmctl.model.power_screw`).
    """
    K = _matrix(K, (3, 6), "K")
    K0 = _matrix(K0, (3, 6), "K0")
    K1 = _matrix(K1, (3, 6), "K1")
    check_hurwitz(K, "K")
    check_hurwitz(K + K0, "K + K0")
    g = np.zeros(L.TFL_GAINS_LEN)
    g[L.G_K : L.G_K + 18] = K.reshape(18)
    g[L.G_K0 : L.G_K0 + 18] = K0.reshape(18)
    g[L.G_K1 : L.G_K1 + 18] = K1.reshape(18)
    g[L.G_MU] = _scalar(mu, "mu", 0.0, strict=True)
    g[L.G_MODE] = L.MODE_ROBUST if robust else L.MODE_STATE_FEEDBACK
    g[L.G_KP_T] = _scalar(kp, "tangential Kp", 0.0, strict=True)
    g[L.G_KI_T] = _scalar(ki, "tangential Ki", 0.0)
    g[L.G_ILIM_T] = _scalar(integral_limit, "tangential integral_limit", 0.0)
    g[L.G_SPEED_REF] = _scalar(speed_ref, "speed_ref")
    g[L.G_VLIM] = _scalar(voltage_limit, "voltage_limit", 0.0, strict=True)
    g[L.G_MARGIN_FLOOR] = _scalar(margin_floor, "margin_floor", 0.0, strict=True)
    g[L.G_CENTRE_TOL] = _scalar(centre_tolerance, "centre_tolerance", 0.0, strict=True)
    g[L.G_AUTH_FLOOR] = _scalar(authority_floor, "authority_floor", 0.0, strict=True)
    if screw_friction is not None:
        raise_f, lower_f, v_s, *direction = screw_friction
        direction = direction[0] if direction else "measured"
        if direction not in L.SCREW_DIRECTIONS:
            raise GainError(f"screw friction direction: one of {', '.join(L.SCREW_DIRECTIONS)}, got {direction!r}")
        for off, x, name in ((L.G_SCREW_RAISE, raise_f, "raise"), (L.G_SCREW_LOWER, lower_f, "lower")):
            a = _matrix(x, (4,), f"screw friction {name} factors")
            if np.any(a < 0):
                raise GainError(f"screw friction {name} factors: must be >= 0, got {a.tolist()}")
            g[off : off + 4] = a
        g[L.G_SCREW_VSCALE] = _scalar(v_s, "screw friction velocity_scale", 0.0, strict=True)
        g[L.G_SCREW_ON] = 1.0
        g[L.G_SCREW_DIR] = L.SCREW_DIRECTIONS[direction]
    return g


def pack_pid_gains(
    *,
    Kp,
    Ki,
    Kd,
    integral_limit: float,
    speed_ref: float,
    voltage_limit: float,
    elbow_sign: int,
    margin_floor: float,
    centre_tolerance: float,
    authority_floor: float,
) -> np.ndarray:
    """The gains vector (PID_GAINS_LEN,) of pid_track_step_k. Raises GainError on bad gains.

    Kp [V/rad], Ki [V/(rad s)], Kd [V s/rad]: (4,) each, >= 0; integral_limit [V];
    elbow_sign: +1 or -1, the inverse-kinematics branch sign(q3); the rest as pack_tfl_gains.
    """
    g = np.zeros(L.PID_GAINS_LEN)
    for off, x, name in ((L.PG_KP, Kp, "Kp"), (L.PG_KI, Ki, "Ki"), (L.PG_KD, Kd, "Kd")):
        a = _matrix(x, (4,), f"pid {name}")
        if np.any(a < 0):
            raise GainError(f"pid {name}: must be >= 0 for every joint, got {a.tolist()}")
        g[off : off + 4] = a
    if elbow_sign not in (1, -1):
        raise GainError(f"elbow_sign: must be +1 or -1, got {elbow_sign!r}")
    g[L.PG_ILIM] = _scalar(integral_limit, "pid integral_limit", 0.0)
    g[L.PG_SPEED_REF] = _scalar(speed_ref, "speed_ref")
    g[L.PG_VLIM] = _scalar(voltage_limit, "voltage_limit", 0.0, strict=True)
    g[L.PG_ELBOW] = float(elbow_sign)
    g[L.PG_MARGIN_FLOOR] = _scalar(margin_floor, "margin_floor", 0.0, strict=True)
    g[L.PG_CENTRE_TOL] = _scalar(centre_tolerance, "centre_tolerance", 0.0, strict=True)
    g[L.PG_AUTH_FLOOR] = _scalar(authority_floor, "authority_floor", 0.0, strict=True)
    return g
