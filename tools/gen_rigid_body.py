"""Generate ``cpmctl/model/_generated_rigid_body.py``: the CPM rigid-body dynamics as numba kernels.

Run from the repository root::

    python tools/gen_rigid_body.py            # (re)writes the module
    python tools/gen_rigid_body.py --check    # exits 1 if the checked-in module is stale

Model: the Lagrangian of paper eqs. (11)-(12), D(q) q'' + C(q, q') q' + G(q) = tau, for the 4-DOF
arm with standard DH frames T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i),
(d, a, alpha) = (d1, 0, +pi/2), (0, a2, 0), (0, a3, 0), (0, a4, 0); base z0 up, gravity along -z0.

Link i is rigid in DH frame i. Its 10 inertial parameters, in frame-i axes about the frame-i
origin, are pi_i = [m, m cx, m cy, m cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]. With the body-frame
velocities v_i = R_i^T do_i/dt and w_i = R_i^T omega_i,

    T_i = 1/2 m v.v + v . (w x m c) + 1/2 w^T I_o w,     P_i = g e_z . (m o_i + R_i m c),

both linear in pi. v_i and w_i come from the outward recursion in local frames,
w_i = R^T (w_{i-1} + e_z q_i'), v_i = R^T (v_{i-1} + (w_{i-1} + e_z q_i') x p_i), so the waist
angle q1 drops out of D structurally. With v = Jv q', w = Jw q' and S(x) y = x cross y,

    D = sum_i  m Jv^T Jv + Jv^T S(mc)^T Jw + Jw^T S(mc) Jv + Jw^T I_o Jw.

Every trigonometric polynomial is brought to a canonical form (sin^2 -> 1 - cos^2 per angle,
then products to sums), so identities cancel exactly and each coefficient of pi is a short
Fourier sum in the joint angles. dD/dq_k and G = dP/dq are exact sympy derivatives of those.
All outputs of one kernel share a single common-subexpression elimination. No simplify() is
called: generation takes seconds and its output is byte-for-byte reproducible.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter
from sympy.simplify.fu import TR8

OUT_PATH = pathlib.Path(__file__).resolve().parent.parent / "cpmctl" / "model" / "_generated_rigid_body.py"
COMMAND = "python tools/gen_rigid_body.py"
N = 4
PI_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")

# --- symbols (paper numbering: q1 waist .. q4 wrist; q[0] .. q[3] in code) ---------------------
Q = sp.symbols("q1:5", real=True)
QD = sp.symbols("qd1:5", real=True)
GEO = sp.symbols("d1 a2 a3 a4", real=True)  # geo = [d1, a2, a3, a4]
GRAV = sp.Symbol("g", real=True)
# pi[10*(i-1) + k] of link i = 1..4 is named e.g. Izz_4, mcx_2.
PI = tuple(sp.Symbol(f"{name}_{i}", real=True) for i in range(1, N + 1) for name in PI_NAMES)


def dh_table() -> list[tuple[sp.Expr, sp.Expr, sp.Expr]]:
    """(d_i, a_i, alpha_i) of the four DH joints."""
    d1, a2, a3, a4 = GEO
    zero = sp.S.Zero
    return [(d1, zero, sp.pi / 2), (zero, a2, zero), (zero, a3, zero), (zero, a4, zero)]


def rot_z(t: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(t), -sp.sin(t), 0], [sp.sin(t), sp.cos(t), 0], [0, 0, 1]])


def rot_x(t: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[1, 0, 0], [0, sp.cos(t), -sp.sin(t)], [0, sp.sin(t), sp.cos(t)]])


def skew(x: sp.Matrix) -> sp.Matrix:
    """S(x), with S(x) y = x cross y."""
    return sp.Matrix([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])


def reduce_trig(expr: sp.Expr) -> sp.Expr:
    """Canonical polynomial form: expanded, each sin(q_i) to degree <= 1 via sin^2 = 1 - cos^2."""
    expr = sp.expand(expr)
    for qi in Q:
        s, c = sp.sin(qi), sp.cos(qi)
        if not expr.has(s):
            continue
        terms = sp.Poly(expr, s).terms()
        expr = sp.expand(sp.Add(*(coef * s ** (k % 2) * (1 - c**2) ** (k // 2) for (k,), coef in terms)))
    return expr


def fourier(expr: sp.Expr) -> sp.Expr:
    """Collect in pi and g; each coefficient becomes a sum of cos/sin of integer angle sums."""
    expr = reduce_trig(expr)
    parts = sp.collect(expr, PI + (GRAV,), evaluate=False)
    keys = sorted(parts, key=sp.default_sort_key)
    return sp.Add(*(k * sp.expand(TR8(parts[k])) for k in keys))


def joint_step(i: int) -> tuple[sp.Matrix, sp.Matrix]:
    """(R_{i-1,i}, p_i) for joint index i = 0..3: rotation and origin of frame i+1 in frame i axes."""
    d, a, alpha = dh_table()[i]
    rot = rot_z(Q[i]) * rot_x(alpha)
    pos = sp.Matrix([a * sp.cos(Q[i]), a * sp.sin(Q[i]), d])
    return rot, pos


def forward_kinematics() -> list[tuple[sp.Matrix, sp.Matrix]]:
    """[(R_0i, o_i)] for i = 1..4: orientation and origin of DH frame i in base axes."""
    rot, org = sp.eye(3), sp.zeros(3, 1)
    frames = []
    for i in range(N):
        r, p = joint_step(i)
        org = (org + rot * p).applyfunc(reduce_trig)
        rot = (rot * r).applyfunc(reduce_trig)
        frames.append((rot, org))
    return frames


def body_jacobians() -> list[tuple[sp.Matrix, sp.Matrix]]:
    """[(Jv_i, Jw_i)]: v_i = Jv_i q', w_i = Jw_i q' in frame-i axes (3x4 each)."""
    ez = sp.Matrix([0, 0, 1])
    w, v = sp.zeros(3, 1), sp.zeros(3, 1)
    out = []
    for i in range(N):
        r, p = joint_step(i)
        w_rel = w + ez * QD[i]  # omega of frame i+1, in frame i axes
        v_rel = v + w_rel.cross(p)  # velocity of its origin, in frame i axes
        w = (r.T * w_rel).applyfunc(reduce_trig)
        v = (r.T * v_rel).applyfunc(reduce_trig)
        out.append((v.jacobian(QD), w.jacobian(QD)))
    return out


def link_params(i: int) -> tuple[sp.Expr, sp.Matrix, sp.Matrix]:
    """(m, m c, I_o) of link index i = 0..3 in terms of the pi symbols."""
    p = PI[10 * i: 10 * i + 10]
    ixx, ixy, ixz, iyy, iyz, izz = p[4:10]
    inertia = sp.Matrix([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return p[0], sp.Matrix(p[1:4]), inertia


def mass_matrix() -> sp.Matrix:
    """D(q) of (12), from T = 1/2 q'^T D q' with T = sum_i T_i; entries in Fourier form."""
    d = sp.zeros(N, N)
    for i, (jv, jw) in enumerate(body_jacobians()):
        m, mc, inertia = link_params(i)
        cross = jv.T * skew(mc).T * jw  # v . (w x mc) = v^T S(mc)^T w
        d += m * (jv.T * jv) + cross + cross.T + jw.T * inertia * jw
    return d.applyfunc(fourier)


def potential() -> sp.Expr:
    """P(q) = sum_i g e_z . (m o_i + R_i m c), in Fourier form."""
    total = sp.S.Zero
    for i, (rot, org) in enumerate(forward_kinematics()):
        m, mc, _ = link_params(i)
        total += GRAV * (m * org[2] + (rot[2, :] * mc)[0])
    return fourier(total)


# --- code emission -----------------------------------------------------------------------------
PRINTER = PythonCodePrinter({"standard": "python3"})
INDENT = "    "
ARGS_DOC = """q (4,) joint angles [rad]; geo (4,) = [d1, a2, a3, a4] [m]; pi (40,) inertial
    parameters, pi[10*(i-1) + k] for link i = 1..4 and k over (m, m cx, m cy, m cz, Ixx, Ixy, Ixz,
    Iyy, Iyz, Izz) [kg, kg m, kg m^2], about the frame-i origin in frame-i axes. Any pi is allowed
    (the result is linear in pi), e.g. a derivative dpi/dq_k."""


def _trig_name(atom: sp.Expr) -> str:
    """cos(2*q2 + q3) -> 'c_0210'; sin(q2 - q4) -> 's_010m1'."""
    arg = atom.args[0]
    coefs = [arg.coeff(qi) for qi in Q]
    if sp.expand(arg - sum(c * qi for c, qi in zip(coefs, Q, strict=True))) != 0:
        raise ValueError(f"trig argument is not an integer sum of joint angles: {arg}")
    digits = "".join(str(c) if c >= 0 else f"m{-c}" for c in coefs)
    return ("c_" if isinstance(atom, sp.cos) else "s_") + digits


def _code(expr: sp.Expr) -> str:
    return "0.0" if expr == 0 else PRINTER.doprint(expr)


def _body(targets: list[str], exprs: list[sp.Expr]) -> list[str]:
    """Straight-line code assigning ``exprs`` to ``targets`` after one joint cse."""
    atoms = sorted(set().union(*(e.atoms(sp.sin, sp.cos) for e in exprs)), key=sp.default_sort_key)
    names = {a: sp.Symbol(_trig_name(a), real=True) for a in atoms}
    exprs = [e.xreplace(names) for e in exprs]
    used = set().union(*(e.free_symbols for e in exprs)) | set().union(*(a.free_symbols for a in atoms))
    lines = [f"{qi} = q[{k}]" for k, qi in enumerate(Q) if qi in used]
    lines += [f"{names[a]} = math.{type(a).__name__}({_code(a.args[0])})" for a in atoms]
    lines += [f"{s} = geo[{k}]" for k, s in enumerate(GEO) if s in used]
    lines += [f"{s} = pi[{k}]" for k, s in enumerate(PI) if s in used]
    nonzero = [k for k, e in enumerate(exprs) if e != 0]
    reps, reduced = sp.cse([exprs[k] for k in nonzero], symbols=sp.numbered_symbols("x"), order="canonical")
    lines += [f"{s} = {_code(e)}" for s, e in reps]
    value = dict(zip(nonzero, reduced, strict=True))
    lines += [f"{tgt} = {_code(value.get(k, sp.S.Zero))}" for k, tgt in enumerate(targets)]
    return lines


def _function(name: str, args: str, doc: str, lines: list[str], ret: str | None = None) -> str:
    out = ["", "", "@njit(cache=True)", f"def {name}({args}):",
           f'{INDENT}"""{doc}', "", f"{INDENT}{ARGS_DOC}", f'{INDENT}"""']
    out += [INDENT + ln for ln in lines]
    if ret is not None:
        out.append(f"{INDENT}return {ret}")
    return "\n".join(out)


def generate() -> str:
    """The full text of the generated module (deterministic)."""
    dmat = mass_matrix()
    pot = potential()
    pairs = [(i, j) for i in range(N) for j in range(i, N)]
    d_up = [dmat[i, j] for i, j in pairs]
    dd_up = [sp.expand(sp.diff(e, Q[k])) for k in range(N) for e in d_up]  # dD_ij/dq_k
    grav = [sp.expand(sp.diff(pot, Q[k])) for k in range(N)]  # G = dP/dq, (12)

    d_t = [f"D[{i}, {j}]" for i, j in pairs]
    dd_t = [f"dD[{k}, {i}, {j}]" for k in range(N) for i, j in pairs]
    d_mirror = [f"D[{j}, {i}] = D[{i}, {j}]" for i, j in pairs if i != j]
    dd_mirror = [f"dD[{k}, {j}, {i}] = dD[{k}, {i}, {j}]" for k in range(N) for i, j in pairs if i != j]
    funcs = [
        _function("rb_mass_matrix_pi", "q, geo, pi, D",
                  "Inertia matrix D(q) of (12) [kg m^2] into D (4, 4), symmetric.",
                  _body(d_t, d_up) + d_mirror),
        _function("rb_mass_matrix_partials_pi", "q, geo, pi, dD",
                  "dD[k, i, j] = dD_ij/dq_k [kg m^2/rad] into dD (4, 4, 4) (dD[0] = 0: D is free of q1).",
                  _body(dd_t, dd_up) + dd_mirror),
        _function("rb_mass_matrix_and_partials_pi", "q, geo, pi, D, dD",
                  "D(q) into D (4, 4) and dD_ij/dq_k into dD[k, i, j] (4, 4, 4), sharing one evaluation.",
                  _body(d_t + dd_t, d_up + dd_up) + d_mirror + dd_mirror),
        _function("rb_potential_pi", "q, geo, pi, g",
                  "Potential energy P(q) of (11) [J], zero for all mass in the base plane z0 = 0.\n\n"
                  f"{INDENT}g [m/s^2] is gravity along -z0.",
                  _body(["value"], [pot]), ret="value"),
        _function("rb_gravity_pi", "q, geo, pi, g, G",
                  "Gravity vector G(q) = dP/dq of (12) [N m] into G (4,). g [m/s^2] along -z0.",
                  _body([f"G[{k}]" for k in range(N)], grav)),
    ]
    header = [
        '"""CPM rigid-body dynamics, paper eqs. (11)-(12): D(q), dD/dq, P(q), G(q).',
        "",
        f"GENERATED by `{COMMAND}` (the sympy model in tools/gen_rigid_body.py).",
        "DO NOT EDIT BY HAND: change the generator and run it again; `--check` tells if this is stale.",
        "",
        "Kernels take (q, geo, pi, ...) with explicit geometry geo = [d1, a2, a3, a4] and inertial",
        "parameters pi (40,), so the emulator can evaluate them at q-dependent pi and at dpi/dq_k",
        "(everything is linear in pi). Wrappers taking the packed vector P, and C(q, q') q', are in",
        "cpmctl.model.rigid_body. Outputs go into preallocated float64 arrays; nothing allocates.",
        "Names: q1..q4 = q[0]..q[3] (paper numbering); c_abcd / s_abcd = cos / sin(a q1 + b q2 + c q3",
        "+ d q4) (m = minus); Izz_4 etc. = pi entries of link 4; x<n> = common subexpressions.",
        '"""',
        "",
        "import math",
        "",
        "from numba import njit",
    ]
    return "\n".join(header) + "\n" + "\n".join(funcs) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if the checked-in module differs from a fresh one")
    parser.add_argument("--out", type=pathlib.Path, default=OUT_PATH, help="output path")
    args = parser.parse_args(argv)
    text = generate()
    if args.check:
        current = args.out.read_text() if args.out.exists() else ""
        if current != text:
            print(f"{args.out}: stale; run `{COMMAND}`", file=sys.stderr)
            return 1
        print(f"{args.out}: up to date")
        return 0
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
