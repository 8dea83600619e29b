"""The checked public model API: :func:`load_model` -> :class:`RobotModel`.

The wrapper validates inputs (shapes, finiteness, stroke and joint ranges) and then calls the
numba kernels; it packs the parameters into the flat vector ``P`` once, at construction.
All inputs and outputs are float64 NumPy arrays in SI units.
"""

from __future__ import annotations

import math

import numpy as np

from cpmctl.config import load_robot
from cpmctl.config.robot import ACTUATORS, JOINTS, LINKS, RobotParams
from cpmctl.errors import ModelError
from cpmctl.model import layout as L
from cpmctl.model.actuators import actuator_maps_k, joint_angles_from_extension_k
from cpmctl.model.dynamics import combined_model_k, make_scratch
from cpmctl.model.inertia import body_pi, stroke_average_actuator_pi
from cpmctl.model.kinematics import output_jacobian_k, wrist_output_k

# Each actuator's mass is booked to the DH frame of the link carrying its housing.
ACTUATOR_PARENT_LINK = (0, 1, 2)  # shoulder -> turret, elbow -> upper arm, wrist -> forearm


def actuator_mass_data(params: RobotParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(housing_angle, housing_mass, rod_mass), each (3,), in actuator order."""
    acts = [getattr(params.actuators, n) for n in ACTUATORS]
    return (
        np.array([a.housing_angle for a in acts]),
        np.array([a.housing_mass for a in acts]),
        np.array([a.rod_mass for a in acts]),
    )


def pack(params: RobotParams, actuators_in_links: bool = True) -> np.ndarray:
    """The packed parameter vector P (see :mod:`cpmctl.model.layout`).

    With ``actuators_in_links`` the actuators' stroke-averaged inertia is added to their parent
    links (the paper's nominal model); without it the links carry only their own bodies (the
    emulator then adds the extension-dependent actuator inertia itself).
    """
    P = np.zeros(L.P_LEN)
    g = params.geometry
    P[L.D1], P[L.A2], P[L.A3], P[L.A4] = g.d1, g.a2, g.a3, g.a4
    P[L.GRAVITY] = params.gravity
    for i, name in enumerate(ACTUATORS):
        act = getattr(params.actuators, name)
        P[L.act_index(i, L.ACT_A)] = act.a
        P[L.act_index(i, L.ACT_H)] = act.h
        P[L.act_index(i, L.ACT_BETA)] = act.beta
        P[L.act_index(i, L.ACT_L)] = act.L
        P[L.act_index(i, L.ACT_DMIN)] = act.stroke[0]
        P[L.act_index(i, L.ACT_DMAX)] = act.stroke[1]
    for j, name in enumerate(JOINTS):
        mot = getattr(params.motors, name)
        P[L.mot_index(j, L.MOT_R)] = mot.gear_ratio
        P[L.mot_index(j, L.MOT_RHO)] = getattr(mot, "lead_rho", 1.0)
        P[L.mot_index(j, L.MOT_JM)] = mot.J_m
        P[L.mot_index(j, L.MOT_B)] = mot.B
        P[L.mot_index(j, L.MOT_K)] = mot.K
    for i, name in enumerate(LINKS):
        link = getattr(params.links, name)
        P[L.pi_index(i, 0) : L.pi_index(i, 0) + L.PI_PER_LINK] = body_pi(link.mass, link.com, link.inertia)
    if actuators_in_links:
        avg = stroke_average_actuator_pi(P, *actuator_mass_data(params))
        for k, link in enumerate(ACTUATOR_PARENT_LINK):
            P[L.pi_index(link, 0) : L.pi_index(link, 0) + L.PI_PER_LINK] += avg[k]
    return P


def _vec(x, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,):
        raise ModelError(f"{what}: expected shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{what}: not finite: {a.tolist()}")
    return np.ascontiguousarray(a)


class RobotModel:
    """The nominal CPM model of (15): kinematics, actuator maps and dynamics."""

    def __init__(self, params: RobotParams, source: str = "<params>"):
        self.params = params
        self.source = source
        self.P = pack(params)
        self.joint_limits = np.array([getattr(params.joint_limits, n) for n in JOINTS])
        self.stroke = np.array([getattr(params.actuators, n).stroke for n in ACTUATORS])
        self.voltage_limit = params.voltage_limit
        self._scratch = make_scratch()

    # --- kinematics ------------------------------------------------------------------------
    def wrist_output(self, q) -> np.ndarray:
        """h(q) (4,): wrist position [m] and end-effector pitch y4 [rad]."""
        y = np.empty(4)
        wrist_output_k(_vec(q, 4, "q"), self.P, y)
        return y

    def output_jacobian(self, q) -> np.ndarray:
        """dh/dq (4,4)."""
        J = np.empty((4, 4))
        output_jacobian_k(_vec(q, 4, "q"), self.P, J)
        return J

    # --- actuators (14) --------------------------------------------------------------------
    def _actuator_maps(self, q) -> np.ndarray:
        q = _vec(q, 4, "q")
        for i, name in enumerate(ACTUATORS):
            th = q[i + 1] + self.params.actuators.__getattribute__(name).beta
            if not 0.0 < th < math.pi:
                raise ModelError(
                    f"q[{i + 1}] = {q[i + 1]:g} rad: q + beta = {th:g} rad is outside (0, pi), "
                    f"where the {name} actuator map l is invertible"
                )
        out = np.empty((3, 3))
        actuator_maps_k(q, self.P, out[0], out[1], out[2])
        return out

    def actuator_extension(self, q) -> np.ndarray:
        """d = l(q) (3,) [m] for shoulder, elbow, wrist (uses q[1:4])."""
        return self._actuator_maps(q)[0]

    def actuator_extension_derivatives(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(dl/dq, d2l/dq2), each (3,)."""
        m = self._actuator_maps(q)
        return m[1], m[2]

    def joint_angles_from_extension(self, d) -> np.ndarray:
        """q[1:4] = l^-1(d) (3,) [rad]. Raises ModelError outside the stroke."""
        d = _vec(d, 3, "d")
        for i, name in enumerate(ACTUATORS):
            lo, hi = self.stroke[i]
            if not lo <= d[i] <= hi:
                raise ModelError(f"d[{i}] = {d[i]:.6g} m is outside the {name} actuator stroke [{lo:g}, {hi:g}] m")
        out = np.empty(3)
        joint_angles_from_extension_k(d, self.P, out)
        return out

    # --- dynamics (15) ---------------------------------------------------------------------
    def _dynamics(self, q, qd):
        q = _vec(q, 4, "q")
        qd = _vec(qd, 4, "qd")
        self._actuator_maps(q)  # range check
        M = np.empty((4, 4))
        bias = np.empty(4)
        A = np.empty((4, 4))
        combined_model_k(q, qd, self.P, M, bias, A, *self._scratch)
        return M, bias, A

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) (4,4) of (15)."""
        return self._dynamics(q, np.zeros(4))[0]

    def bias_forces(self, q, qd) -> np.ndarray:
        """C~(q, q') q' + G(q) (4,) of (15)."""
        return self._dynamics(q, qd)[1]

    def input_matrix(self, q) -> np.ndarray:
        """A(q) (4,4) of (15), diagonal."""
        return self._dynamics(q, np.zeros(4))[2]


def load_model(path: str) -> RobotModel:
    """Load ``cpm.yaml`` (validated) into a :class:`RobotModel`."""
    return RobotModel(load_robot(path), source=str(path))
