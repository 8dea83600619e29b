"""Fill the per-cycle record (layout: :mod:`cpmctl.runtime.record`) in one jitted call.

The law's diagnostics (:mod:`cpmctl.control.layout`) supply xi (20), eta (20), u before
saturation, the transversal error and the singularity margin; y = h(q) is evaluated here.
"""

from __future__ import annotations

from numba import njit

from cpmctl.control.layout import D_DISTANCE, D_ETA, D_MARGIN, D_U_RAW, D_XI
from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.model.kinematics import wrist_output_k
from cpmctl.runtime.record import (
    R_CYCLE,
    R_D,
    R_ETA,
    R_EXEC_TIME,
    R_FAULT,
    R_FLAGS,
    R_FW_FAULTS,
    R_MARGIN,
    R_MODE,
    R_PERIOD_ERROR,
    R_Q,
    R_QD,
    R_SEQ,
    R_T,
    R_TRANSVERSAL_ERROR,
    R_U,
    R_U_RAW,
    R_WAIST_MOTOR_ANGLE,
    R_XI,
    R_Y,
)


@njit(cache=True)
def fill_record_k(rec, t, cycle, seq, mode, fault, flags, fw_faults, raw, q, qd, P, diag, u,
                  period_error, exec_time):
    """rec (REC_LEN,) <- one cycle. raw (4,): waist motor angle [rad], d2..d4 [m]; diag (DIAG_LEN,)."""
    rec[R_T] = t
    rec[R_CYCLE] = cycle
    rec[R_SEQ] = seq
    rec[R_MODE] = mode
    rec[R_FAULT] = fault
    rec[R_FLAGS] = flags
    rec[R_FW_FAULTS] = fw_faults
    rec[R_WAIST_MOTOR_ANGLE] = raw[0]
    for k in range(3):
        rec[R_D + k] = raw[k + 1]
    for i in range(4):
        rec[R_Q + i] = q[i]
        rec[R_QD + i] = qd[i]
        rec[R_U + i] = u[i]
        rec[R_U_RAW + i] = diag[D_U_RAW + i]
    wrist_output_k(q, P, rec[R_Y : R_Y + 4])
    for k in range(6):
        rec[R_XI + k] = diag[D_XI + k]
    rec[R_ETA] = diag[D_ETA]
    rec[R_ETA + 1] = diag[D_ETA + 1]
    rec[R_TRANSVERSAL_ERROR] = diag[D_DISTANCE]
    rec[R_MARGIN] = diag[D_MARGIN]
    rec[R_PERIOD_ERROR] = period_error
    rec[R_EXEC_TIME] = exec_time


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
