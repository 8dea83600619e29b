"""Compile (or load from NUMBA_CACHE_DIR) every numba kernel the control cycle calls, before the
loop starts and before READY=1: a first call inside the loop would take seconds."""

from __future__ import annotations

import time

import numpy as np

from cpmctl.config.runtime import EstimatorConfig, HoldConfig, JogConfig, SafetyConfig
from cpmctl.control import layout as CL
from cpmctl.control.approach import plan_move, reference_k
from cpmctl.control.laws import LAWS
from cpmctl.model.kinematics import inverse_kinematics_k, wrist_output_k
from cpmctl.model.layout import MOT_R, mot_index
from cpmctl.paths.kernels import path_point_k
from cpmctl.runtime.estimator import ES_LEN, estimate_k, pack_estimator
from cpmctl.runtime.jog import JW_LEN, advance_reference_k, cartesian_joint_rates_k
from cpmctl.runtime.motion_check import S_LEN as MC_S_LEN
from cpmctl.runtime.motion_check import W_LEN as MC_W_LEN
from cpmctl.runtime.motion_check import motion_check_k, pack_motion_check
from cpmctl.runtime.record import new_record
from cpmctl.runtime.record_fill import fill_record_k
from cpmctl.runtime.servo import SERVO_STATE_LEN, SERVO_WORK_LEN, bumpless_integral_k, joint_servo_k, pack_servo


def warm_up(control) -> float:
    """Call each kernel once with representative float64 arrays; returns the seconds it took."""
    t0 = time.monotonic()
    model = control.model
    P = model.P
    q = np.mean(model.joint_limits, axis=1)
    qd = np.zeros(4)
    raw = np.array([q[0] * P[mot_index(0, MOT_R)], *model.actuator_extension(q)])
    S = np.zeros(ES_LEN)
    estimate_k(raw, 1e-3, P, pack_estimator(EstimatorConfig(), 1e-3), S, np.zeros(3), np.zeros(3))
    u = np.zeros(4)
    H = pack_servo(HoldConfig(), model.voltage_limit)
    joint_servo_k(q, qd, q.copy(), qd.copy(), 1e-3, P, H, np.zeros(SERVO_STATE_LEN), np.zeros(SERVO_WORK_LEN), u)
    bumpless_integral_k(q, qd, u, P, H, np.zeros(SERVO_STATE_LEN), np.zeros(SERVO_WORK_LEN))
    cartesian_joint_rates_k(q.copy(), np.zeros(3), P, np.asarray(JogConfig().max_joint_velocity), np.zeros(JW_LEN),
                            np.zeros(4))
    advance_reference_k(q, q.copy(), np.zeros(4), 1e-3, model.joint_limits[:, 0].copy(),
                        model.joint_limits[:, 1].copy(), 0.05, True)
    plan = plan_move(q, q + 0.01, P, (0.5,) * 4, (1.0,) * 4, 0.15)  # the approach governor's kernels
    reference_k(plan, 0.01, 1.0, 0.0, q.copy(), np.zeros(4), np.zeros(4))
    y = np.zeros(4)
    wrist_output_k(q, P, y)
    inverse_kinematics_k(y, P, float(control.elbow_sign), np.zeros(4))
    for name in control.paths:  # a PID trajectory's first point
        path = control.paths[name]
        path_point_k(int(path.kind), np.ascontiguousarray(path.params()), 0.0, np.zeros(4), np.zeros(4))
    diag = np.zeros(CL.DIAG_LEN)
    motion_check_k(q, qd, diag[CL.D_QREF : CL.D_QREF + 4], qd.copy(), True, u, 1e-3, P,
                   pack_motion_check(SafetyConfig()), np.zeros(MC_S_LEN), np.zeros(MC_W_LEN))
    for name in control.paths:  # every law's kernel on every path kind in use
        for law in LAWS.values():
            law.build(control, control.paths[name]).step(q, qd, 1e-3)
    fill_record_k(new_record(), 0.0, 0, 0, 0, 0, 0, 0, raw, q, qd, P, diag, u, 0.0, 0.0)
    return time.monotonic() - t0
