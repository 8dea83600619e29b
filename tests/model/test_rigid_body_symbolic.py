"""An independent symbolic derivation of the CPM rigid-body dynamics, compared with the kernels.

The generator (tools/gen_rigid_body.py) works with body-frame velocities from an outward
recursion and inertia about each frame ORIGIN. Here, instead, each link's centre of mass is
placed in the base frame from the DH table, its angular velocity comes from dR/dt R^T, the
kinetic energy is 1/2 m |v_com|^2 + 1/2 w^T (R I_com R^T) w with the inertia about the COM, and
the Euler-Lagrange equations d/dt dL/dq' - dL/dq = tau of paper eq. (11) are formed by exact
differentiation, d/dt taken along the motion (q = q0 + dq(t), dq' = qd, qd' = qdd). M, C q' and
G of (12) are read off the result.

To keep this to about a second, the derivation is done at each test state q0 with L as a
polynomial in (dq, qd, qdd) with float coefficients (sympy's sparse polynomial ring): (11) at q0
needs L only to first order in dq, so cos/sin of q0 + dq are second-order Taylor series and
products are truncated. (Fully symbolic in q, the same derivation takes minutes.)
"""

from __future__ import annotations

import importlib.util
import math
import pathlib

import numpy as np
import pytest
import sympy as sp
from sympy.polys.domains import RR
from sympy.polys.rings import ring

from cpmctl.model import layout as L
from cpmctl.model import rigid_body as rb

ROOT = pathlib.Path(__file__).resolve().parents[2]
G0 = 9.81


def load_generator():
    spec = importlib.util.spec_from_file_location("gen_rigid_body", ROOT / "tools" / "gen_rigid_body.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def dh(theta, d, a, alpha) -> sp.Matrix:
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha), as a 4x4 homogeneous transform."""
    ct, st, ca, sa = sp.cos(theta), sp.sin(theta), sp.cos(alpha), sp.sin(alpha)
    return sp.Matrix([[ct, -st * ca, st * sa, a * ct],
                      [st, ct * ca, -ct * sa, a * st],
                      [0, sa, ca, d],
                      [0, 0, 0, 1]])


def frames(q, geo) -> list[sp.Matrix]:
    d1, a2, a3, a4 = geo
    table = [(d1, 0, sp.pi / 2), (0, a2, 0), (0, a3, 0), (0, a4, 0)]
    T, out = sp.eye(4), []
    for qi, (d, a, alpha) in zip(q, table, strict=True):
        T = T * dh(qi, d, a, alpha)
        out.append(T)
    return out


def random_links(seed: int):
    """Four physically valid bodies (m, c, I_com) in their DH frames: m > 0, I_com positive
    definite with the triangle inequality (principal moments Iy+Iz, Ix+Iz, Ix+Iy, in a random
    orientation)."""
    rng = np.random.default_rng(seed)
    links = []
    for _ in range(4):
        m = rng.uniform(0.3, 2.5)
        c = rng.uniform(-0.25, 0.25, size=3)
        s = rng.uniform(1e-3, 2e-2, size=3) * m
        qm, rm = np.linalg.qr(rng.normal(size=(3, 3)))
        rot = qm * np.sign(np.diag(rm))
        links.append((m, c, rot @ np.diag([s[1] + s[2], s[0] + s[2], s[0] + s[1]]) @ rot.T))
    return links


def pack(geo, links) -> np.ndarray:
    """P with the inertia moved to each frame origin: I_o = I_com + m (|c|^2 1 - c c^T)."""
    P = np.zeros(L.P_LEN)
    P[L.D1], P[L.A2], P[L.A3], P[L.A4] = geo
    P[L.GRAVITY] = G0
    for i, (m, c, i_com) in enumerate(links):
        i_o = i_com + m * (c @ c * np.eye(3) - np.outer(c, c))
        P[L.pi_index(i, 0): L.pi_index(i, 0) + 10] = [m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[0, 2],
                                                      i_o[1, 1], i_o[1, 2], i_o[2, 2]]
    return P


# Polynomials in the joint-angle offsets dq = q - q0, the rates qd and the accelerations qdd, with
# float coefficients (sympy's sparse polynomial ring: fast, and exact up to float rounding).
RING, *_GENS = ring(",".join([f"dq{i}" for i in range(1, 5)] + [f"qd{i}" for i in range(1, 5)]
                             + [f"qdd{i}" for i in range(1, 5)]), RR)
DQ, QD, QDD = _GENS[0:4], _GENS[4:8], _GENS[8:12]


def truncate(p, order: int):
    """Drop the terms of total degree > order in dq (a truncated Taylor series in dq)."""
    return RING.from_dict({mon: c for mon, c in p.items() if sum(mon[:4]) <= order})


def time_derivative(p):
    """d/dt along the motion q(t) = q0 + dq(t): dq' = qd, qd' = qdd."""
    return sum((p.diff(x) * xd for x, xd in zip(DQ + QD, QD + QDD, strict=True)), RING.zero)


def matmul(a, b, order: int):
    return [[truncate(sum((a[i][k] * b[k][j] for k in range(len(b))), RING.zero), order)
             for j in range(len(b[0]))] for i in range(len(a))]


def transpose(a):
    return [list(row) for row in zip(*a, strict=True)]


def dh_cs(c, s, d, a, alpha):
    """dh() with the joint angle given by its cosine and sine (here: truncated Taylor series)."""
    ca, sa = round(np.cos(alpha), 15), round(np.sin(alpha), 15)  # exact 0 / 1 for alpha = pi/2
    return [[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s], [RING.zero, RING(sa), RING(ca), RING(d)],
            [RING.zero, RING.zero, RING.zero, RING.one]]


def euler_lagrange_at(q0, geo, links):
    """Per joint, d/dt dL/dq' - dL/dq at q = q0 (paper (11)), as polynomials in qd and qdd.

    L = K - P only needs to be known to first order in dq = q - q0 for (11) at q0, so positions
    and rotations are carried as second-order Taylor series in dq (velocities then come out to
    first order), which keeps every expression a small polynomial.
    """
    trig = [(truncate(math.cos(x) - math.sin(x) * d - math.cos(x) * d**2 / 2, 2),
             truncate(math.sin(x) + math.cos(x) * d - math.sin(x) * d**2 / 2, 2)) for x, d in zip(q0, DQ, strict=True)]
    d1, a2, a3, a4 = geo
    table = [(d1, 0.0, np.pi / 2), (0.0, a2, 0.0), (0.0, a3, 0.0), (0.0, a4, 0.0)]
    T = [[RING.one if i == j else RING.zero for j in range(4)] for i in range(4)]
    kinetic, potential = RING.zero, RING.zero
    for (c, s), (d, a, alpha), (m, com, i_com) in zip(trig, table, links, strict=True):
        T = matmul(T, dh_cs(c, s, d, a, alpha), 2)
        R = [row[:3] for row in T[:3]]
        p_com = [T[i][3] + sum(R[i][k] * com[k] for k in range(3)) for i in range(3)]
        v = [time_derivative(x) for x in p_com]  # velocity of the COM, base axes
        w_hat = matmul([[time_derivative(x) for x in row] for row in R], transpose(R), 1)  # S(omega)
        w = [w_hat[2][1], w_hat[0][2], w_hat[1][0]]
        i_base = matmul(matmul(R, [[RING(x) for x in row] for row in i_com], 1), transpose(R), 1)
        kinetic += truncate(m / 2 * sum(x * x for x in v)
                            + sum(w[i] * i_base[i][j] * w[j] for i in range(3) for j in range(3)) / 2, 1)
        potential += truncate(m * G0 * p_com[2], 1)
    lagr = kinetic - potential
    return [truncate(time_derivative(lagr.diff(qdk)) - lagr.diff(dqk), 0) for qdk, dqk in zip(QD, DQ, strict=True)]


def evaluate(poly, qd, qdd) -> float:
    """A polynomial of euler_lagrange_at at dq = 0 and the given rates and accelerations."""
    return float(poly(*([0.0] * 4), *qd, *qdd))


@pytest.fixture(scope="module")
def random_arm():
    geo = [0.22, 0.38, 0.31, 0.11]
    links = random_links(2024)
    return geo, links, pack(geo, links)


def test_euler_lagrange_matches_generated_kernels(random_arm):
    geo, links, P = random_arm
    rng = np.random.default_rng(7)
    zero = np.zeros(4)
    for _ in range(6):
        q, qd = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-2.0, 2.0, 4)
        tau = euler_lagrange_at(q, geo, links)  # M(q) qdd + C(q, qd) qd + G(q), at q
        g_ref = np.array([evaluate(e, zero, zero) for e in tau])
        m_ref = np.array([[evaluate(e, zero, unit) for unit in np.eye(4)] for e in tau]) - g_ref[:, None]
        c_ref = np.array([evaluate(e, qd, zero) for e in tau]) - g_ref
        np.testing.assert_allclose(rb.mass_matrix(q, P), m_ref, rtol=0, atol=1e-9 * np.abs(m_ref).max())
        np.testing.assert_allclose(rb.gravity_vector(q, P), g_ref, rtol=0, atol=1e-9 * np.abs(g_ref).max())
        np.testing.assert_allclose(rb.coriolis_vector(q, qd, P), c_ref, rtol=0, atol=1e-9 * np.abs(c_ref).max())


def test_potential_matches_com_heights(random_arm):
    geo, links, P = random_arm
    q = np.array([0.4, -0.3, 1.1, -0.6])
    height = 0.0
    for T, (m, c, _i) in zip(frames([sp.Float(x) for x in q], [sp.Float(x) for x in geo]), links, strict=True):
        height += m * float((T[:3, 3] + T[:3, :3] * sp.Matrix(c))[2])
    assert rb.potential_energy(q, P) == pytest.approx(G0 * height, rel=1e-12)


def paper_h(q, d1, a2, a3):
    """The paper's wrist position h(q)."""
    q1, q2, q3 = q[0], q[1], q[2]
    r = a2 * sp.cos(q2) + a3 * sp.cos(q2 + q3)
    return sp.Matrix([sp.cos(q1) * r, sp.sin(q1) * r, a2 * sp.sin(q2) + a3 * sp.sin(q2 + q3) + d1])


def test_dh_convention_gives_papers_wrist_position():
    q = sp.symbols("q1:5", real=True)
    d1, a2, a3, a4 = sp.symbols("d1 a2 a3 a4", real=True)
    h = paper_h(q, d1, a2, a3)
    # The convention as this test writes it ...
    o3 = frames(q, [d1, a2, a3, a4])[2][:3, 3]
    assert sp.simplify(sp.expand_trig(o3 - h)) == sp.zeros(3, 1)
    # ... and as the generator builds it.
    gen = load_generator()
    o3_gen = gen.forward_kinematics()[2][1]
    h_gen = paper_h(gen.Q, *gen.GEO[:3])
    assert sp.simplify(sp.expand_trig(o3_gen - h_gen)) == sp.zeros(3, 1)


def test_generated_module_is_up_to_date():
    gen = load_generator()
    path = ROOT / "cpmctl" / "model" / "_generated_rigid_body.py"
    assert path.read_text() == gen.generate(), "stale: run `python tools/gen_rigid_body.py`"
