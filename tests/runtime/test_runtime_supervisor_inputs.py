"""The Supervisor raises every fault (issue 12): the checks on what a cycle read (link, encoder,
firmware) and on what the laws returned, each with the code docs/fault-policy.md gives it and a
reason naming the value. The controller only latches these records."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.config.runtime import SafetyConfig
from cpmctl.control import layout as CL
from cpmctl.runtime.estimator import EST_NOT_NEWER, EST_OK, EST_RATE
from cpmctl.runtime.supervisor import FaultCode, Supervisor
from firmware_protocol import DeviceState, Fault


@pytest.fixture()
def sup(model):
    return Supervisor(SafetyConfig(), model.P, model.joint_limits, 1e-3)


def test_link_and_encoder_inputs(sup):
    assert sup.transport(None, 1.0) is None
    f = sup.transport("ttyUSB0: device gone", 1.0)
    assert f.code == FaultCode.TRANSPORT and f.reason == "ttyUSB0: device gone" and not f.controlled_stop

    class Est:
        def describe_rejection(self):
            return "elbow extension rate 0.9 m/s exceeds 0.5 m/s"

    assert sup.encoder(EST_OK, Est(), 1.0) is None
    assert sup.encoder(EST_NOT_NEWER, Est(), 1.0) is None  # a repeated frame is not a fault
    f = sup.encoder(EST_RATE, Est(), 2.0, "first encoder sample: ")
    assert f.code == FaultCode.ENCODER_IMPLAUSIBLE
    assert f.reason == "first encoder sample: elbow extension rate 0.9 m/s exceeds 0.5 m/s"
    assert sup.encoder_flags((False, False, False, False), 1.0) is None
    f = sup.encoder_flags((False, True, False, True), 1.0)
    assert f.code == FaultCode.ENCODER_FAULT and f.reason == "firmware flags the encoder of shoulder, wrist invalid"


def test_firmware_bits_state_and_enable_timeout(sup):
    assert sup.firmware(0, DeviceState.ENABLED, 1.0) is None
    f = sup.firmware(int(Fault.OVERCURRENT | Fault.WATCHDOG), DeviceState.FAULT, 1.0)
    assert f.code == FaultCode.FIRMWARE_FAULT and "OVERCURRENT" in f.reason and "WATCHDOG" in f.reason
    assert sup.firmware(0, DeviceState.FAULT, 1.0).reason == "firmware is in FAULT"

    class Fw:
        state, status, state_since, state_source = DeviceState.DISABLED, None, 0.2, "STATUS"

    limit = sup.cfg.enable_timeout
    assert sup.firmware_state(Fw, 1.0, 1.0 + limit) is None  # at the bound: not yet
    f = sup.firmware_state(Fw, 1.0, 1.0 + limit + 1e-3)
    assert f.code == FaultCode.FIRMWARE_STATE and "firmware is DISABLED, not ENABLED" in f.reason
    Fw.state = DeviceState.ENABLED
    assert sup.firmware_state(Fw, 1.0, 100.0) is None


def test_law_output_no_output_is_singularity_or_law_fault_and_else_margin_and_deviation(sup):
    diag = np.zeros(CL.DIAG_LEN)
    diag[CL.D_MARGIN] = 0.5
    assert sup.law_output(0, "robust", "beta", diag, 0.1, 1.0) is None
    f = sup.law_output(CL.F_CENTRE, "robust", "beta", diag, 0.1, 1.0)
    assert f.code == FaultCode.SINGULARITY and f.controlled_stop and "the robust law reports" in f.reason
    f = sup.law_output(CL.F_NONFINITE, "pid", "J(q_ref)", diag, 0.1, 1.0)
    assert f.code == FaultCode.LAW_FAULT and not f.controlled_stop and "the pid law gave no output" in f.reason
    diag[CL.D_MARGIN] = 0.5 * sup.cfg.singularity_margin_floor
    f = sup.law_output(0, "pid", "J(q_ref)", diag, 0.1, 1.0)
    assert f.code == FaultCode.SINGULARITY and "rcond_1(J(q_ref))" in f.reason
    diag[CL.D_MARGIN] = 0.5
    sup.armed = True  # after convergence: beyond deviation_limit + deviation_per_speed |v| trips
    diag[CL.D_DISTANCE] = sup.deviation_bound(0.1) * 1.01
    assert sup.law_output(0, "robust", "beta", diag, 0.1, 1.0).code == FaultCode.PATH_DEVIATION
    assert sup.law_output(0, "robust", "beta", diag, 0.2, 1.0) is None  # a faster reference, a wider bound


def test_servo_motion_and_approach_findings(sup):
    assert sup.servo_output(False, 1.0) is None
    assert sup.servo_output(True, 1.0).code == FaultCode.LAW_FAULT
    assert sup.motion(True, "HOLD: waist stalls", 1.0).code == FaultCode.STALL
    assert sup.motion(False, "JOG: elbow lags", 1.0).code == FaultCode.FOLLOWING_ERROR
    f = sup.approach_failed("wrist 40 mm from the path after 8 s", 1.0)
    assert f.code == FaultCode.APPROACH_TIMEOUT and f.controlled_stop
