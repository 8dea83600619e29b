"""The checked public model API: :func:`load_model` -> :class:`RobotModel`.

The wrapper checks shape and dtype, then makes ONE call of a checked kernel
(:mod:`cpmctl.model.checked`: finiteness, the actuators' domain and strokes, then the maths);
it packs the parameters into the flat vector ``P`` once, at construction. All inputs and
outputs are float64 NumPy arrays in SI units; ``out=`` writes into the caller's array.
"""

from __future__ import annotations

import numpy as np

from cpmctl.config import load_robot
from cpmctl.config.robot import ACTUATORS, JOINTS, LINKS, RobotParams
from cpmctl.errors import ModelError
from cpmctl.model import checked as C
from cpmctl.model import layout as L
from cpmctl.model.inertia import body_pi, stroke_average_actuator_pi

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


_F64 = np.dtype(np.float64)


def _vec(x, n: int, what: str) -> np.ndarray:
    """x as a writeable contiguous float64 (n,) array (converted or copied when it is not one);
    raises ModelError naming ``what``. Finiteness is checked inside the kernels."""
    if (type(x) is np.ndarray and x.dtype is _F64 and x.shape == (n,) and x.flags.c_contiguous
            and x.flags.writeable):
        return x
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as err:  # ragged sequences
        raise ModelError(f"{what}: expected {n} real numbers, got {x!r} ({err})") from None
    if a.dtype.kind not in "biuf":
        raise ModelError(f"{what}: expected real numbers, got dtype {a.dtype} ({x!r})")
    if a.shape != (n,):
        raise ModelError(f"{what}: expected shape ({n},), got {a.shape}")
    return np.array(a, dtype=np.float64)  # a copy: contiguous and writeable


def _out(out, shape: tuple[int, ...], what: str, inputs=()) -> np.ndarray:
    """A new float64 array of ``shape``, or ``out`` after checking that the kernel may write it."""
    if out is None:
        return np.empty(shape)
    if not (type(out) is np.ndarray and out.dtype is _F64 and out.shape == shape and out.flags.c_contiguous
            and out.flags.writeable):
        got = f"{type(out).__name__} {getattr(out, 'dtype', '')} {getattr(out, 'shape', '')}".strip()
        raise ModelError(f"{what}: out must be a writeable C-contiguous float64 array of shape {shape}, got {got}")
    if any(np.shares_memory(out, x) for x in inputs):
        raise ModelError(f"{what}: out must not share memory with an input")
    return out


class RobotModel:
    """The nominal CPM model of (15): kinematics, actuator maps and dynamics.

    Every method validates its inputs (shape, dtype, finite, and the actuators' domain or stroke
    where the map needs it) and raises ModelError naming the bad argument. A float64 C-contiguous
    array of the right shape goes straight into ONE call of a checked kernel
    (:mod:`cpmctl.model.checked`), which checks the rest in the same call; anything else (a list,
    another dtype, a strided view) is converted first, or refused with the reason. ``out=``
    writes into a preallocated float64 array instead of allocating; it must not overlap an input.
    """

    def __init__(self, params: RobotParams, source: str = "<params>"):
        self.params = params
        self.source = source
        self.P = pack(params)
        self.joint_limits = np.array([getattr(params.joint_limits, n) for n in JOINTS])
        self.stroke = np.array([getattr(params.actuators, n).stroke for n in ACTUATORS])
        self.voltage_limit = params.voltage_limit
        self._work = np.zeros(C.MODEL_WORK_LEN)

    # The public methods share one shape: try the kernel on the arguments as given (TypeError:
    # not float64 contiguous arrays; code: a wrong shape, a value outside the domain); on any
    # failure, _slow validates and converts them (raising ModelError), calls again, and names
    # the bad value. The aliasing check of out= is there too (a kernel would read what it wrote).
    def _slow(self, method: str, kernel, inputs, out, shape, extra=()):
        args = [_vec(x, n, f"{method}: {name}") for (x, n, name) in inputs]
        result = _out(out, shape, method, args)
        code = kernel(*args, self.P, result, *extra)
        if code:
            self._raise(code, method, {name: a for (_, _, name), a in zip(inputs, args, strict=True)})
        return result

    def _raise(self, code: int, method: str, args: dict):
        kind, i = C.decode(code)
        for bad, name in ((C.BAD_Q, "q"), (C.BAD_QD, "qd"), (C.BAD_D, "d")):
            if kind == bad:
                raise ModelError(f"{method}: {name}[{i}] is not finite: {name} = {args[name].tolist()}")
        if kind == C.BAD_DOMAIN:
            q = args["q"]
            name = ACTUATORS[i - 1]
            th = q[i] + getattr(self.params.actuators, name).beta
            raise ModelError(f"{method}: q[{i}] = {q[i]:g} rad: q + beta = {th:g} rad is outside (0, pi), "
                             f"where the {name} actuator map l is invertible")
        if kind == C.BAD_STROKE:
            d = args["d"]
            lo, hi = self.stroke[i]
            raise ModelError(f"{method}: d[{i}] = {d[i]:.6g} m is outside the {ACTUATORS[i]} actuator stroke "
                             f"[{lo:g}, {hi:g}] m")
        raise ModelError(f"{method}: model kernel error code {code}")  # pragma: no cover - a new code

    # --- kinematics ------------------------------------------------------------------------
    def wrist_output(self, q, out=None) -> np.ndarray:
        """h(q) (4,): wrist position [m] and end-effector pitch y4 [rad]."""
        y = np.empty(4) if out is None else out
        try:
            if out is None or out is not q:
                if C.wrist_output_checked_k(q, self.P, y) == 0:
                    return y
        except TypeError:
            pass
        return self._slow("wrist_output", C.wrist_output_checked_k, ((q, 4, "q"),), out, (4,))

    def output_jacobian(self, q, out=None) -> np.ndarray:
        """dh/dq (4,4)."""
        J = np.empty((4, 4)) if out is None else out
        try:
            if C.output_jacobian_checked_k(q, self.P, J) == 0:
                return J
        except TypeError:
            pass
        return self._slow("output_jacobian", C.output_jacobian_checked_k, ((q, 4, "q"),), out, (4, 4))

    # --- actuators (14) --------------------------------------------------------------------
    def actuator_maps(self, q, out=None) -> np.ndarray:
        """Rows l(q), l'(q), l''(q) (3,3) for shoulder, elbow, wrist (uses q[1:4]).
        Raises ModelError where q + beta leaves (0, pi), the branch on which l is invertible."""
        maps = np.empty((3, 3)) if out is None else out
        try:
            if C.actuator_maps_checked_k(q, self.P, maps) == 0:
                return maps
        except TypeError:
            pass
        return self._slow("actuator_maps", C.actuator_maps_checked_k, ((q, 4, "q"),), out, (3, 3))

    def actuator_extension(self, q) -> np.ndarray:
        """d = l(q) (3,) [m] for shoulder, elbow, wrist (uses q[1:4])."""
        return self.actuator_maps(q)[0]

    def actuator_extension_derivatives(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(dl/dq, d2l/dq2), each (3,)."""
        m = self.actuator_maps(q)
        return m[1], m[2]

    def joint_angles_from_extension(self, d, out=None) -> np.ndarray:
        """q[1:4] = l^-1(d) (3,) [rad]. Raises ModelError outside the stroke."""
        q = np.empty(3) if out is None else out
        try:
            if (out is None or out is not d) and C.joint_angles_checked_k(d, self.P, q) == 0:
                return q
        except TypeError:
            pass
        return self._slow("joint_angles_from_extension", C.joint_angles_checked_k, ((d, 3, "d"),), out, (3,))

    # --- dynamics (15) ---------------------------------------------------------------------
    def mass_matrix(self, q, out=None) -> np.ndarray:
        """M(q) (4,4) of (15)."""
        M = np.empty((4, 4)) if out is None else out
        try:
            if C.mass_matrix_checked_k(q, self.P, M, self._work) == 0:
                return M
        except TypeError:
            pass
        return self._slow("mass_matrix", C.mass_matrix_checked_k, ((q, 4, "q"),), out, (4, 4), (self._work,))

    def bias_forces(self, q, qd, out=None) -> np.ndarray:
        """C~(q, q') q' + G(q) (4,) of (15)."""
        b = np.empty(4) if out is None else out
        try:
            if (out is None or (out is not q and out is not qd)) and \
                    C.bias_forces_checked_k(q, qd, self.P, b, self._work) == 0:
                return b
        except TypeError:
            pass
        return self._slow("bias_forces", C.bias_forces_checked_k, ((q, 4, "q"), (qd, 4, "qd")), out, (4,),
                          (self._work,))

    def input_matrix(self, q, out=None) -> np.ndarray:
        """A(q) (4,4) of (15), diagonal."""
        A = np.empty((4, 4)) if out is None else out
        try:
            if C.input_matrix_checked_k(q, self.P, A, self._work) == 0:
                return A
        except TypeError:
            pass
        return self._slow("input_matrix", C.input_matrix_checked_k, ((q, 4, "q"),), out, (4, 4), (self._work,))


def load_model(path: str) -> RobotModel:
    """Load ``cpm.yaml`` (validated) into a :class:`RobotModel`."""
    return RobotModel(load_robot(path), source=str(path))
