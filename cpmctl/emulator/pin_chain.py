"""The CPM as a pinocchio kinematic tree, built from cpm.yaml's DH parameters and inertias directly.

Independent of :mod:`cpmctl.model` on purpose (issue 15): nothing here evaluates the controller's
kernels. The tree has 10 coordinates Q (see ARM_Q, HOUSING_Q, ROD_Q):

* the arm: four revolute joints about the DH z axes, T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
  with (d, a, alpha) = (d1, 0, +pi/2), (0, a2, 0), (0, a3, 0), (0, a4, 0); link i's body (mass,
  COM, inertia about the COM, all in DH frame i) hangs on joint i at the placement
  Tz(d_i) Tx(a_i) Rx(alpha_i), and joint i+1 sits at that same placement.
* each linear actuator as TWO BODIES on two more joints, children of its parent link's DH frame
  (shoulder -> turret frame 1, elbow -> upper-arm frame 2, wrist -> forearm frame 3):
  a revolute "housing" joint about the parent's z axis at the housing pivot
  P_h = h (cos, sin)(housing_angle), whose x axis points along the actuator at angle phi; and a
  prismatic "rod" joint along that x axis whose coordinate is the extension s = d. The housing
  is a uniform slender segment over x in [0, L] of its joint frame, the push rod one over
  [0, L] of the rod joint frame, i.e. [d, d + L] along the actuator (the same mass model as
  cpm.yaml's comments: housing from the pivot, rod back from the rod-end pin).

The actuator joints are not free: phi and s follow q through the closed loop pivot - rod-end pin
(:mod:`cpmctl.emulator.pin_constraint`), so the housing and rod bodies move with their true
extension d_i, including their own rotation and sliding relative to the parent link.
"""

from __future__ import annotations

import math

import numpy as np

from cpmctl.config.robot import ACTUATORS, LINKS, RobotParams
from cpmctl.errors import ConfigError

N_Q = 10  # coordinates of the tree
# Joints are added depth first (pinocchio's CRBA needs every subtree contiguous in Q):
# q1, phi_s, s_s, q2, phi_e, s_e, q3, phi_w, s_w, q4.
ARM_Q = (0, 3, 6, 9)  # index of q_i in Q
HOUSING_Q = (1, 4, 7)  # index of phi_j in Q, actuator order shoulder, elbow, wrist
ROD_Q = (2, 5, 8)  # index of s_j in Q


def import_pinocchio(source: str = "<scenario>"):
    """pinocchio, or a ConfigError naming the scenario key that asked for it."""
    try:
        import pinocchio
    except ImportError:
        raise ConfigError(
            source,
            "plant.engine",
            "'pinocchio' needs the pinocchio library (PyPI package 'pin'): pip install 'cpmctl[pinocchio]'",
        ) from None
    return pinocchio


def dh_placements(params: RobotParams) -> list[tuple[float, float, float]]:
    """(d, a, alpha) of the four DH frames."""
    g = params.geometry
    return [(g.d1, 0.0, math.pi / 2), (0.0, g.a2, 0.0), (0.0, g.a3, 0.0), (0.0, g.a4, 0.0)]


def _dh_se3(pin, d: float, a: float, alpha: float):
    ca, sa = math.cos(alpha), math.sin(alpha)
    R = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    return pin.SE3(R, np.array([a, 0.0, d]))  # Tz(d) Tx(a) Rx(alpha): rotation applied last


def slender_inertia(pin, mass: float, length: float):
    """A uniform slender segment along x from 0 to ``length``: COM at length/2, I_c = diag(0, mL^2/12, mL^2/12)."""
    i_c = mass * length * length / 12.0
    return pin.Inertia(mass, np.array([0.5 * length, 0.0, 0.0]), np.diag([0.0, i_c, i_c]))


def build_chain(params: RobotParams, source: str = "<scenario>"):
    """(model, data) of the 10-coordinate tree with gravity -g z of the base frame."""
    pin = import_pinocchio(source)
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity, 0.0, 0.0, 0.0]))
    parent = 0
    placement = pin.SE3.Identity()
    for i, name in enumerate(LINKS):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"q{i + 1}")
        dh = _dh_se3(pin, *dh_placements(params)[i])
        link = getattr(params.links, name)
        body = pin.Inertia(float(link.mass), np.asarray(link.com, float), np.asarray(link.inertia, float))
        model.appendBodyToJoint(jid, body, dh)  # link data is given in DH frame i = dh of joint i
        if i < 3:  # the actuator driving joint i + 2 sits on this link, in its DH frame
            act = getattr(params.actuators, ACTUATORS[i])
            pivot = np.array([act.h * math.cos(act.housing_angle), act.h * math.sin(act.housing_angle), 0.0])
            hj = model.addJoint(jid, pin.JointModelRZ(), dh * pin.SE3(np.eye(3), pivot), f"{ACTUATORS[i]}_housing")
            model.appendBodyToJoint(hj, slender_inertia(pin, act.housing_mass, act.L), pin.SE3.Identity())
            rj = model.addJoint(hj, pin.JointModelPX(), pin.SE3.Identity(), f"{ACTUATORS[i]}_rod")
            model.appendBodyToJoint(rj, slender_inertia(pin, act.rod_mass, act.L), pin.SE3.Identity())
        parent, placement = jid, dh
    assert model.nq == N_Q and model.nv == N_Q
    assert [model.joints[model.getJointId(f"q{i + 1}")].idx_q for i in range(4)] == list(ARM_Q)
    return model, model.createData()


def wrist_point(pin, model, data, Q) -> np.ndarray:
    """The wrist (origin of DH frame 3, the output point of h(q)) in the base frame [m]."""
    pin.forwardKinematics(model, data, Q)
    return np.array(data.oMi[model.getJointId("q4")].translation)  # joint 4 sits at DH frame 3
