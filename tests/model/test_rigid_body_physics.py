"""Physical facts the generated rigid-body dynamics must obey (paper eqs. (11)-(12)).

Each test checks the kernels against something derived independently of them: positive
definiteness, finite differences, closed-form pendulum and point-mass models written by hand
from the DH table, the skew symmetry of dD/dt - 2C, linearity in the inertial parameters, and
energy conservation of a simulated free arm.
"""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.errors import ModelError
from cpmctl.model import layout as L
from cpmctl.model import rigid_body as rb

G0 = 9.81


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    qmat, rmat = np.linalg.qr(rng.normal(size=(3, 3)))
    qmat = qmat * np.sign(np.diag(rmat))
    return qmat if np.linalg.det(qmat) > 0 else -qmat


def origin_params(m: float, c: np.ndarray, i_com: np.ndarray) -> np.ndarray:
    """[m, m c, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] about the frame origin (parallel-axis theorem)."""
    i_o = i_com + m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]])


def random_link(rng: np.random.Generator, reach: float) -> tuple[float, np.ndarray, np.ndarray]:
    """A physically valid body: m > 0, and I_com = R diag(Iy+Iz, ...) R^T from positive second
    moments, so it is positive definite and obeys the triangle inequality."""
    m = rng.uniform(0.2, 3.0)
    c = rng.uniform(-reach, reach, size=3)
    second = rng.uniform(1e-4, 2e-2, size=3) * m
    principal = np.array([second[1] + second[2], second[0] + second[2], second[0] + second[1]])
    rot = random_rotation(rng)
    return m, c, rot @ np.diag(principal) @ rot.T


def make_P(geo, links, g: float = G0) -> np.ndarray:
    """Packed P with geometry, gravity and four links [(m, c, I_com)]; other fields zero."""
    P = np.zeros(L.P_LEN)
    P[L.D1], P[L.A2], P[L.A3], P[L.A4] = geo
    P[L.GRAVITY] = g
    for i, (m, c, i_com) in enumerate(links):
        P[L.pi_index(i, 0): L.pi_index(i, 0) + L.PI_PER_LINK] = origin_params(m, np.asarray(c), i_com)
    return P


def random_P(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    geo = [rng.uniform(0.1, 0.4), rng.uniform(0.2, 0.5), rng.uniform(0.2, 0.5), rng.uniform(0.05, 0.2)]
    links = [random_link(rng, 0.3) for _ in range(4)]
    return make_P(geo, links)


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-np.pi, np.pi, 4), rng.uniform(-2.0, 2.0, 4)


def point_mass_P(geo, link: int, m: float) -> np.ndarray:
    zero = (0.0, np.zeros(3), np.zeros((3, 3)))
    links = [zero] * 4
    links[link] = (m, np.zeros(3), np.zeros((3, 3)))
    return make_P(geo, links)


SEEDS = [1, 2, 3]


@pytest.mark.parametrize("seed", SEEDS)
def test_mass_matrix_symmetric_positive_definite(seed):
    P = random_P(seed)
    rng = np.random.default_rng(100 + seed)
    for _ in range(20):
        q, _qd = random_state(rng)
        D = rb.mass_matrix(q, P)
        assert np.array_equal(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 0.0


def test_mass_matrix_independent_of_waist_angle():
    # Rotating the whole arm about the vertical z0 changes no kinetic energy.
    P = random_P(4)
    q = np.array([0.0, 0.3, -0.7, 0.4])
    D0 = rb.mass_matrix(q, P)
    for q1 in (0.5, 2.0, -3.0):
        np.testing.assert_allclose(rb.mass_matrix(np.array([q1, *q[1:]]), P), D0, rtol=1e-13, atol=1e-15)
    # ... and the potential does not depend on q1 either.
    assert rb.gravity_vector(q, P)[0] == 0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_mass_matrix_partials_match_central_differences(seed):
    P = random_P(seed)
    rng = np.random.default_rng(200 + seed)
    h = 1e-6
    D = np.empty((4, 4))
    dD_comb = np.empty((4, 4, 4))
    for _ in range(5):
        q, _qd = random_state(rng)
        dD = rb.mass_matrix_partials(q, P)
        rb.rb_mass_matrix_and_partials(q, P, D, dD_comb)
        scale = np.abs(rb.mass_matrix(q, P)).max()
        for k in range(4):
            e = np.zeros(4)
            e[k] = h
            fd = (rb.mass_matrix(q + e, P) - rb.mass_matrix(q - e, P)) / (2 * h)
            np.testing.assert_allclose(dD[k], fd, rtol=0, atol=1e-8 * scale)
            np.testing.assert_allclose(dD_comb[k], fd, rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(D, rb.mass_matrix(q, P), rtol=0, atol=1e-14 * scale)


@pytest.mark.parametrize("seed", SEEDS)
def test_gravity_is_gradient_of_potential(seed):
    P = random_P(seed)
    rng = np.random.default_rng(300 + seed)
    h = 1e-6
    for _ in range(5):
        q, _qd = random_state(rng)
        G = rb.gravity_vector(q, P)
        fd = np.empty(4)
        for k in range(4):
            e = np.zeros(4)
            e[k] = h
            fd[k] = (rb.potential_energy(q + e, P) - rb.potential_energy(q - e, P)) / (2 * h)
        np.testing.assert_allclose(G, fd, rtol=0, atol=1e-7 * max(1.0, np.abs(G).max()))


@pytest.mark.parametrize("seed", SEEDS)
def test_ddot_minus_two_c_is_skew(seed):
    P = random_P(seed)
    rng = np.random.default_rng(400 + seed)
    for _ in range(10):
        q, qd = random_state(rng)
        dD = rb.mass_matrix_partials(q, P)
        d_dot = np.einsum("kij,k->ij", dD, qd)  # dD/dt = sum_k dD/dq_k q'_k
        C = rb.coriolis_matrix(q, qd, P)
        N = d_dot - 2 * C
        assert np.abs(N + N.T).max() <= 1e-12 * np.abs(N).max()
        # The contraction the control law uses is the same C applied to q'.
        np.testing.assert_allclose(rb.coriolis_vector(q, qd, P), C @ qd, rtol=1e-12, atol=1e-14)


def test_coriolis_is_quadratic_in_velocity():
    P = random_P(5)
    q, qd = random_state(np.random.default_rng(5))
    c1 = rb.coriolis_vector(q, qd, P)
    np.testing.assert_allclose(rb.coriolis_vector(q, 3.0 * qd, P), 9.0 * c1, rtol=1e-12)
    assert np.all(rb.coriolis_vector(q, np.zeros(4), P) == 0.0)


def test_linear_in_inertial_parameters():
    # The emulator relies on this: D(q, a pi1 + b pi2) = a D(q, pi1) + b D(q, pi2), same for G, P.
    P1, P2 = random_P(6), random_P(7)
    P2[: L.PI0] = P1[: L.PI0]  # same geometry and gravity
    a, b = 0.7, -1.9
    P3 = P1.copy()
    P3[L.PI0: L.PI0 + L.PI_LEN] = a * P1[L.PI0: L.PI0 + L.PI_LEN] + b * P2[L.PI0: L.PI0 + L.PI_LEN]
    q, qd = random_state(np.random.default_rng(7))
    for f in (rb.mass_matrix, rb.gravity_vector, rb.potential_energy, rb.mass_matrix_partials):
        np.testing.assert_allclose(f(q, P3), a * f(q, P1) + b * f(q, P2), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rb.coriolis_vector(q, qd, P3),
                               a * rb.coriolis_vector(q, qd, P1) + b * rb.coriolis_vector(q, qd, P2),
                               rtol=1e-12, atol=1e-12)


def test_pi_kernels_accept_an_explicit_parameter_vector():
    P = random_P(8)
    q = np.array([0.2, 0.4, -0.9, 0.3])
    geo = np.array([P[L.D1], P[L.A2], P[L.A3], P[L.A4]])
    pi = P[L.PI0: L.PI0 + L.PI_LEN].copy()
    D = np.empty((4, 4))
    G = np.empty(4)
    rb.rb_mass_matrix_pi(q, geo, pi, D)
    rb.rb_gravity_pi(q, geo, pi, 2.0 * G0, G)  # gravity enters linearly
    np.testing.assert_array_equal(D, rb.mass_matrix(q, P))
    np.testing.assert_allclose(G, 2.0 * rb.gravity_vector(q, P), rtol=1e-14)
    assert rb.rb_potential_pi(q, geo, pi, G0) == pytest.approx(rb.potential_energy(q, P), rel=1e-14)


def test_single_pendulum_link2_closed_form():
    # Only link 2 (the upper arm, frame 2 at the elbow) has mass; it swings about the horizontal
    # shoulder axis z1 through o1 = (0, 0, d1). In frame-2 axes its COM is (a2 + cx, cy, cz) from
    # the pivot, and frame 1 maps y1 to world up, so height = d1 + (a2+cx) sin q2 + cy cos q2.
    d1, a2 = 0.25, 0.4
    m, c = 1.7, np.array([-0.15, 0.03, 0.02])
    rng = np.random.default_rng(9)
    i_com = random_link(rng, 0.1)[2]
    zero = (0.0, np.zeros(3), np.zeros((3, 3)))
    P = make_P([d1, a2, 0.3, 0.1], [zero, (m, c, i_com), zero, zero])
    izz_pivot = i_com[2, 2] + m * ((a2 + c[0]) ** 2 + c[1] ** 2)  # parallel axis to the shoulder
    for q2 in np.linspace(-2.5, 2.5, 7):
        q = np.array([0.3, q2, 0.8, -0.4])
        D = rb.mass_matrix(q, P)
        G = rb.gravity_vector(q, P)
        assert D[1, 1] == pytest.approx(izz_pivot, rel=1e-12)
        np.testing.assert_allclose(D[2:, :], 0.0, atol=1e-15)
        np.testing.assert_allclose(G, [0.0, m * G0 * ((a2 + c[0]) * np.cos(q2) - c[1] * np.sin(q2)), 0, 0],
                                   rtol=1e-12, atol=1e-14)
        height = d1 + (a2 + c[0]) * np.sin(q2) + c[1] * np.cos(q2)
        assert rb.potential_energy(q, P) == pytest.approx(m * G0 * height, rel=1e-12)
        # q1 fixed (qd1 = 0): the pendulum alone has no velocity-product forces on joint 2.
        assert rb.coriolis_vector(q, np.array([0.0, 1.3, 0, 0]), P)[1] == pytest.approx(0.0, abs=1e-14)


def wrist_position(q, geo):
    """The paper's h(q): origin of DH frame 3."""
    d1, a2, a3, _a4 = geo
    r = a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2])
    return np.array([np.cos(q[0]) * r, np.sin(q[0]) * r, a2 * np.sin(q[1]) + a3 * np.sin(q[1] + q[2]) + d1])


def wrist_jacobian(q, geo):
    """dh/dq of the paper's h(q), differentiated by hand."""
    _d1, a2, a3, _a4 = geo
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    r = a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2])
    dr2 = -a2 * np.sin(q[1]) - a3 * np.sin(q[1] + q[2])
    dr3 = -a3 * np.sin(q[1] + q[2])
    return np.array([
        [-s1 * r, c1 * dr2, c1 * dr3, 0.0],
        [c1 * r, s1 * dr2, s1 * dr3, 0.0],
        [0.0, a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2]), a3 * np.cos(q[1] + q[2]), 0.0],
    ])


def tool_jacobian(q, geo):
    """d/dq of the frame-4 origin (tool tip): r adds a4 cos(q2+q3+q4), z adds a4 sin(q2+q3+q4)."""
    _d1, a2, a3, a4 = geo
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    s234, c234 = np.sin(q[1] + q[2] + q[3]), np.cos(q[1] + q[2] + q[3])
    r = a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2]) + a4 * c234
    dr = [-a2 * np.sin(q[1]) - a3 * np.sin(q[1] + q[2]) - a4 * s234, -a3 * np.sin(q[1] + q[2]) - a4 * s234,
          -a4 * s234]
    dz = [a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2]) + a4 * c234, a3 * np.cos(q[1] + q[2]) + a4 * c234,
          a4 * c234]
    return np.array([[-s1 * r, *(c1 * x for x in dr)], [c1 * r, *(s1 * x for x in dr)], [0.0, *dz]])


def test_point_mass_at_wrist_is_the_papers_h():
    # A point mass at the frame-3 origin: D = m J_h^T J_h and P = m g h_z, with h(q) from the paper.
    geo = [0.2, 0.35, 0.3, 0.12]
    m = 0.8
    P = point_mass_P(geo, 2, m)
    rng = np.random.default_rng(10)
    for _ in range(10):
        q, _qd = random_state(rng)
        J = wrist_jacobian(q, geo)
        np.testing.assert_allclose(rb.mass_matrix(q, P), m * J.T @ J, rtol=1e-12, atol=1e-14)
        assert rb.potential_energy(q, P) == pytest.approx(m * G0 * wrist_position(q, geo)[2], rel=1e-12)
        np.testing.assert_allclose(rb.gravity_vector(q, P), m * G0 * J[2], rtol=1e-12, atol=1e-13)


def test_point_mass_at_tool_tip():
    geo = [0.2, 0.35, 0.3, 0.12]
    m = 0.5
    P = point_mass_P(geo, 3, m)
    rng = np.random.default_rng(11)
    for _ in range(10):
        q, _qd = random_state(rng)
        J = tool_jacobian(q, geo)
        np.testing.assert_allclose(rb.mass_matrix(q, P), m * J.T @ J, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(rb.gravity_vector(q, P), m * G0 * J[2], rtol=1e-12, atol=1e-13)


def _accel(q, qd, P):
    D = rb.mass_matrix(q, P)
    return np.linalg.solve(D, -rb.coriolis_vector(q, qd, P) - rb.gravity_vector(q, P))


def _energy(q, qd, P):
    return rb.kinetic_energy(q, qd, P) + rb.potential_energy(q, P)


def _simulate_drift(P, q, qd, dt, t_end):
    """Max |E(t) - E(0)| / max(T) over an RK4 run of the free arm (tau = 0)."""
    x = np.concatenate([q, qd])
    f = lambda s: np.concatenate([s[4:], _accel(s[:4], s[4:], P)])
    e0 = _energy(q, qd, P)
    drift, t_max = 0.0, 0.0
    for _ in range(int(round(t_end / dt))):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        drift = max(drift, abs(_energy(x[:4], x[4:], P) - e0))
        t_max = max(t_max, rb.kinetic_energy(x[:4], x[4:], P))
    return drift / t_max


def test_energy_is_conserved_in_free_motion():
    # With tau = 0 the Lagrangian system conserves T + P exactly, so any drift is integrator error.
    # RK4's global error is O(dt^4): for this arm (swing periods ~1 s, speeds up to a few rad/s)
    # dt = 2 ms gives a relative drift (against the peak kinetic energy) of ~2e-7 over 2 s, and
    # 4 ms ~3e-6 (measured). Model errors are far larger: dropping the -1/2 dD_ij/dq_k term of
    # the Christoffel contraction gives ~0.5, scaling G by 1.01 gives ~1e-2. The drift must also
    # shrink by ~16x when dt halves (> 8x asserted), which only a conservative vector field does.
    P = random_P(12)
    q0 = np.array([0.1, 0.6, -1.2, 0.5])
    qd0 = np.array([1.0, -0.8, 1.5, -2.0])
    drift_coarse = _simulate_drift(P, q0, qd0, 4e-3, 2.0)
    drift_fine = _simulate_drift(P, q0, qd0, 2e-3, 2.0)
    assert drift_fine < 1e-6
    assert drift_fine < drift_coarse / 8.0


def test_numpy_api_rejects_bad_shapes_with_model_error():
    P = random_P(13)
    with pytest.raises(ModelError, match=r"mass_matrix: q must have shape \(4,\), got \(3,\)"):
        rb.mass_matrix(np.zeros(3), P)
    with pytest.raises(ModelError, match="P must have shape"):
        rb.gravity_vector(np.zeros(4), P[:-1])
    with pytest.raises(ModelError, match="qd must be finite"):
        rb.coriolis_vector(np.zeros(4), [0.0, np.nan, 0.0, 0.0], P)
