"""Benchmark of the public model API from Python, against pinocchio's on the same arm.

:func:`run` returns a JSON-ready dict, each figure the median over batches of the mean time of
one call [us], the rounds of ours and pinocchio's interleaved so that a loaded host slows both:

* ``model_api_us_median``: ``RobotModel.mass_matrix(q)`` + ``RobotModel.bias_forces(q, qd)``
  (validated, allocating their results);
* ``model_api_out_us_median``: the same with ``out=`` (preallocated results);
* ``model_kernel_us_median``: the compiled :func:`cpmctl.model.dynamics.combined_model_k` alone
  (M and C~ q' + G in one call, no validation): what the maths cost;
* ``model_pinocchio_us_median``: ``pinocchio.crba`` + ``pinocchio.rnea`` (M, and C q' + G at
  q'' = 0) on the four DH links of cpm.yaml as a pinocchio chain;
* ``model_api_vs_pinocchio``: the ratio of the first to the last (goal: <= 3).

Without pinocchio (``pip install 'cpmctl[pinocchio]'``) its keys are null and
``model_pinocchio_note`` says why. A benchmark, not a test: nothing here is asserted.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from cpmctl.config.shipped import shipped_path

DEFAULT_ROBOT = Path(shipped_path("cpm.yaml"))
GOAL_RATIO = 3.0
Q = (0.3, 0.5, -1.3, 0.9)  # a pose inside every joint's range [rad]
QD = (0.2, -0.1, 0.3, 0.05)  # [rad/s]


def _batch_us(fn, batch: int) -> float:
    t0 = time.perf_counter_ns()
    for _ in range(batch):
        fn()
    return (time.perf_counter_ns() - t0) / batch / 1e3


def pinocchio_arm(params):
    """(pinocchio, model, data) of the arm's four DH links (T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)),
    each link's mass, COM and inertia about the COM in DH frame i, gravity -g z0; or None without pinocchio."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    from cpmctl.config.robot import LINKS

    g = params.geometry
    dh = [(g.d1, 0.0, math.pi / 2), (0.0, g.a2, 0.0), (0.0, g.a3, 0.0), (0.0, g.a4, 0.0)]
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity, 0.0, 0.0, 0.0]))
    parent, placement = 0, pin.SE3.Identity()
    for i, name in enumerate(LINKS):
        d, a, alpha = dh[i]
        ca, sa = math.cos(alpha), math.sin(alpha)
        frame = pin.SE3(np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]]), np.array([a, 0.0, d]))
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"q{i + 1}")
        link = getattr(params.links, name)
        model.appendBodyToJoint(jid, pin.Inertia(float(link.mass), np.asarray(link.com, float),
                                                 np.asarray(link.inertia, float)), frame)
        parent, placement = jid, frame
    return pin, model, model.createData()


def run(calls: int = 20000, robot: str | os.PathLike[str] | None = None, batch: int = 200) -> dict:
    """Measure ``calls`` calls of each (in batches of ``batch``, the rounds interleaved)."""
    from cpmctl.config import load_robot
    from cpmctl.model import RobotModel
    from cpmctl.model.dynamics import combined_model_k

    params = load_robot(str(DEFAULT_ROBOT if robot is None else robot))
    model = RobotModel(params)
    q, qd = np.array(Q), np.array(QD)
    M, b, A = np.empty((4, 4)), np.empty(4), np.empty((4, 4))
    scratch = (np.empty((4, 4, 4)), np.empty(4), np.empty((3, 3)))
    mass_matrix, bias_forces = model.mass_matrix, model.bias_forces
    fns = {
        "api": lambda: (mass_matrix(q), bias_forces(q, qd)),
        "api_out": lambda: (mass_matrix(q, out=M), bias_forces(q, qd, out=b)),
        "kernel": lambda: combined_model_k(q, qd, model.P, M, b, A, *scratch),
    }
    arm = pinocchio_arm(params)
    note = None
    if arm is None:
        note = "pinocchio is not installed (pip install 'cpmctl[pinocchio]'): its half is skipped"
    else:
        pin, pm, pd = arm
        zero = np.zeros(4)
        fns["pinocchio"] = lambda: (pin.crba(pm, pd, q), pin.rnea(pm, pd, q, qd, zero))
    times: dict[str, list[float]] = {k: [] for k in fns}
    for fn in fns.values():
        fn()  # compile / load, and warm the caches
    for _ in range(max(1, calls // batch)):
        for key, fn in fns.items():
            times[key].append(_batch_us(fn, batch))
    med = {k: round(float(np.median(v)), 3) for k, v in times.items()}
    pin_us = med.get("pinocchio")
    return {
        "model_api_us_median": med["api"],
        "model_api_out_us_median": med["api_out"],
        "model_kernel_us_median": med["kernel"],
        "model_pinocchio_us_median": pin_us,
        "model_api_vs_pinocchio": None if pin_us is None else round(med["api"] / pin_us, 2),
        "model_api_goal_ratio": GOAL_RATIO,
        "model_pinocchio_note": note,
        "model_calls": max(1, calls // batch) * batch,
    }
