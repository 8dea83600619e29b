"""The arm's coordinate frames from q, for the 3D view: pure NumPy, no I/O.

The CPM's Denavit-Hartenberg table (config/cpm.yaml, paper Sec. IV-A):

    link   theta   d    a    alpha
    1      q1      d1   0    +pi/2     waist (worm gear)
    2      q2      0    a2   0         upper arm (shoulder actuator)
    3      q3      0    a3   0         forearm (elbow actuator); frame 3's origin is the wrist
    4      q4      0    a4   0         end effector (wrist actuator); frame 4 at the tool

T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) is frame i in frame i-1. Frame 3's origin is the
wrist point of h(q) (y1, y2, y3) and y4 = q2 + q3 + q4 is frame 4's pitch: the tests check this
composition against the closed form of :mod:`cpmctl.model.kinematics` to 1e-9 m.
"""

from __future__ import annotations

import math

import numpy as np

BASE_FRAME = "cpm_base"
# child frame names, frame i = FRAMES[i - 1]; frame i-1 is the parent of frame i
FRAMES = ("cpm_waist", "cpm_upper_arm", "cpm_forearm", "cpm_tool")
WRIST_FRAME = FRAMES[2]  # its origin is the output point of h(q)


def dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """The 4x4 homogeneous transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def link_transforms(q, d1: float, a2: float, a3: float, a4: float) -> list[np.ndarray]:
    """[T_1, T_2, T_3, T_4]: frame i in frame i-1 (4x4 each) for joint angles q (4,) [rad]."""
    table = ((q[0], d1, 0.0, math.pi / 2), (q[1], 0.0, a2, 0.0), (q[2], 0.0, a3, 0.0), (q[3], 0.0, a4, 0.0))
    return [dh(float(th), d, a, al) for th, d, a, al in table]


def chain(transforms: list[np.ndarray]) -> list[np.ndarray]:
    """The frames in the base frame: [T_1, T_1 T_2, T_1 T_2 T_3, ...]."""
    out, acc = [], np.eye(4)
    for t in transforms:
        acc = acc @ t
        out.append(acc)
    return out


def quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) unit quaternion of a rotation matrix (Shepperd's method, w >= 0)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return x / n, y / n, z / n, w / n


def joint_points(q, d1: float, a2: float, a3: float, a4: float) -> np.ndarray:
    """(5, 3) in the base frame: the base foot, then the origins of frames 1..4 (shoulder axis,
    elbow, wrist, tool): the links drawn as one line strip."""
    frames = chain(link_transforms(q, d1, a2, a3, a4))
    return np.array([np.zeros(3)] + [f[:3, 3] for f in frames])


def in_path_plane(p, centre, frame) -> tuple[float, float, float]:
    """Coordinates of point p in the path's frame: (along Y_c1, along Y_c2, along Y_c3) from o_c."""
    Y = np.asarray(frame, dtype=float)
    d = np.asarray(p, dtype=float) - np.asarray(centre, dtype=float)
    return float(Y[0] @ d), float(Y[1] @ d), float(Y[2] @ d)
