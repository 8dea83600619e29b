"""The public model API (RobotModel): the numbers are the law's own kernels', every bad input is
a ModelError naming the argument, ``out=`` writes in place, and other array kinds are converted."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.errors import ModelError
from cpmctl.model import checked as C
from cpmctl.model.actuators import actuator_maps_k, joint_angles_from_extension_k
from cpmctl.model.dynamics import combined_model_k
from cpmctl.model.kinematics import output_jacobian_k, wrist_output_k

Q = np.array([0.3, 0.5, -1.3, 0.9])
QD = np.array([0.2, -0.1, 0.3, 0.05])


def law_dynamics(model, q, qd):
    """M, C~q'+G, A exactly as the control kernels evaluate them."""
    M, b, A = np.empty((4, 4)), np.empty(4), np.empty((4, 4))
    combined_model_k(q, qd, model.P, M, b, A, np.empty((4, 4, 4)), np.empty(4), np.empty((3, 3)))
    return M, b, A


def test_the_api_returns_exactly_what_the_law_kernels_compute(model):
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = Q + rng.uniform(-0.2, 0.2, 4)
        qd = rng.normal(size=4)
        M, b, A = law_dynamics(model, q, qd)
        assert np.array_equal(model.mass_matrix(q), law_dynamics(model, q, np.zeros(4))[0])
        assert np.array_equal(model.bias_forces(q, qd), b)
        assert np.array_equal(model.input_matrix(q), A)
        assert np.array_equal(model.mass_matrix(q), M)  # M does not depend on q'
        y, J, maps, qa = np.empty(4), np.empty((4, 4)), np.empty((3, 3)), np.empty(3)
        wrist_output_k(q, model.P, y)
        output_jacobian_k(q, model.P, J)
        actuator_maps_k(q, model.P, maps[0], maps[1], maps[2])
        joint_angles_from_extension_k(maps[0].copy(), model.P, qa)
        assert np.array_equal(model.wrist_output(q), y)
        assert np.array_equal(model.output_jacobian(q), J)
        assert np.array_equal(model.actuator_maps(q), maps)
        assert np.array_equal(model.joint_angles_from_extension(maps[0]), qa)
        np.testing.assert_allclose(qa, q[1:], atol=1e-12)  # l^-1(l(q)) = q (14)


def test_out_is_written_in_place_and_returned(model):
    M, b, y = np.full((4, 4), np.nan), np.full(4, np.nan), np.full(4, np.nan)
    assert model.mass_matrix(Q, out=M) is M and np.array_equal(M, model.mass_matrix(Q))
    assert model.bias_forces(Q, QD, out=b) is b and np.array_equal(b, model.bias_forces(Q, QD))
    assert model.wrist_output(Q, out=y) is y and np.array_equal(y, model.wrist_output(Q))


def test_lists_ints_strided_and_read_only_inputs_are_converted_without_new_compilations(model):
    ref = model.bias_forces(Q, QD)
    strided = np.zeros(8)
    strided[::2] = Q
    frozen = Q.copy()
    frozen.flags.writeable = False
    for q in (Q.tolist(), strided[::2], frozen, np.float32(1) * Q.astype(np.float32)):
        np.testing.assert_allclose(model.bias_forces(q, QD.tolist()), ref, rtol=1e-6)
    assert np.array_equal(model.wrist_output([0, 0, 0, 0]), model.wrist_output(np.zeros(4)))
    for kernel in (C.bias_forces_checked_k, C.mass_matrix_checked_k, C.wrist_output_checked_k):
        assert len(kernel.signatures) == 1  # explicit signatures: the dispatcher never compiled another


@pytest.mark.parametrize("call, match", [
    (lambda m: m.mass_matrix([0.1, 0.2, 0.3]), r"mass_matrix: q: expected shape \(4,\), got \(3,\)"),
    (lambda m: m.mass_matrix(np.zeros((4, 4))), r"mass_matrix: q: expected shape \(4,\), got \(4, 4\)"),
    (lambda m: m.bias_forces(Q, [0, 0, 0]), r"bias_forces: qd: expected shape \(4,\)"),
    (lambda m: m.bias_forces(Q, "abcd"), r"bias_forces: qd: expected real numbers, got dtype <U4"),
    (lambda m: m.mass_matrix(Q + 1j), r"mass_matrix: q: expected real numbers, got dtype complex128"),
    (lambda m: m.mass_matrix([[0, 1], [2]]), r"mass_matrix: q: expected 4 real numbers"),
    (lambda m: m.mass_matrix([0.3, np.nan, -1.3, 0.9]), r"mass_matrix: q\[1\] is not finite"),
    (lambda m: m.bias_forces(Q, [0, 0, np.inf, 0]), r"bias_forces: qd\[2\] is not finite"),
    (lambda m: m.wrist_output([0, 0, 0, -np.inf]), r"wrist_output: q\[3\] is not finite"),
    (lambda m: m.bias_forces([0, 3.5, -1.5, 1.0], QD), r"bias_forces: q\[1\] = 3.5 rad: q \+ beta = .* is outside"),
    (lambda m: m.input_matrix([0, 0.5, 0.0, 1.0]), r"input_matrix: q\[2\] = 0 rad: .*elbow actuator map"),
    (lambda m: m.joint_angles_from_extension([0.05, 0.5, 0.05]), r"d\[1\] = 0.5 m is outside the elbow actuator"),
    (lambda m: m.joint_angles_from_extension([0.05, np.nan, 0.05]), r"d\[1\] is not finite"),
    (lambda m: m.mass_matrix(Q, out=np.empty((4, 4), np.float32)), r"mass_matrix: out must be .* float32"),
    (lambda m: m.mass_matrix(Q, out=np.empty((3, 3))), r"mass_matrix: out must be .*shape \(4, 4\), got .*\(3, 3\)"),
    (lambda m: m.mass_matrix(Q, out=np.empty((4, 4)).T[:, :]), r"mass_matrix: out must be a writeable C-contiguous"),
    (lambda m: m.mass_matrix(Q, out=[[0.0] * 4] * 4), r"mass_matrix: out must be .* got list"),
    (lambda m: m.bias_forces(Q.copy(), QD, out=QD), r"bias_forces: out must not share memory with an input"),
])
def test_bad_input_is_a_model_error_naming_the_argument(model, call, match):
    with pytest.raises(ModelError, match=match):
        call(model)


def test_a_read_only_out_is_refused(model):
    out = np.empty(4)
    out.flags.writeable = False
    with pytest.raises(ModelError, match="bias_forces: out must be a writeable"):
        model.bias_forces(Q, QD, out=out)
