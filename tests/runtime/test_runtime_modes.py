"""The mode table and the supervisor's checks (codes, reasons, arming of the following error)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from cpmctl.config.runtime import SafetyConfig
from cpmctl.errors import CommandError
from cpmctl.runtime.modes import ALLOWED, Mode, ModeMachine
from cpmctl.runtime.supervisor import CONTROLLED_STOP, FaultCode, Supervisor


def test_fault_latches_and_only_reset_to_disabled_leaves_it():
    assert ALLOWED[Mode.FAULT] == {Mode.DISABLED}
    for mode in Mode:
        if mode != Mode.FAULT:
            assert Mode.FAULT in ALLOWED[mode], mode  # a fault can happen anywhere
            assert Mode.DISABLED in ALLOWED[mode] or mode == Mode.DISABLED  # estop from anywhere


def test_path_modes_are_entered_only_from_rest_and_left_through_stopping_or_hold():
    for mode in (Mode.PATH, Mode.TRAJECTORY):
        sources = {m for m, targets in ALLOWED.items() if mode in targets}
        assert sources == {Mode.DISABLED, Mode.HOLD}
    assert ALLOWED[Mode.STOPPING] == {Mode.HOLD, Mode.DISABLED, Mode.FAULT, Mode.ESTOP}
    assert Mode.PATH not in ALLOWED[Mode.JOG]  # no start while jogging


def test_every_transition_is_logged_with_its_reason(caplog):
    mm = ModeMachine()
    with caplog.at_level(logging.INFO, logger="cpmctl.modes"):
        mm.transition(Mode.HOLD, "hold command", 1.0)
        mm.transition(Mode.FAULT, "ENCODER_STALE: no data", 2.5)
    assert "DISABLED -> HOLD: hold command" in caplog.text
    assert "HOLD -> FAULT: ENCODER_STALE: no data" in caplog.text
    assert [t.as_dict()["to"] for t in mm.history] == ["HOLD", "FAULT"]
    assert mm.since == 2.5


def test_a_forbidden_transition_is_refused_naming_both_modes():
    mm = ModeMachine()
    mm.transition(Mode.FAULT, "x", 0.0)
    with pytest.raises(CommandError, match="cannot go from FAULT to HOLD"):
        mm.transition(Mode.HOLD, "hold", 1.0)
    assert mm.mode == Mode.FAULT


# --- supervisor ------------------------------------------------------------------------------
@pytest.fixture()
def sup(model):
    return Supervisor(SafetyConfig(stale_timeout=0.003), model.P, model.joint_limits, 1e-3)


def test_stale_encoder_faults_at_the_timeout_while_driving(sup):
    assert sup.sample(False, 0.001, 1e-3, True) is None
    assert sup.sample(False, 0.002, 1e-3, True) is None
    f = sup.sample(False, 0.003, 1e-3, True)
    assert f.code == FaultCode.ENCODER_STALE and "3.0 ms (limit 3 ms)" in f.reason
    assert sup.sample(True, 0.004, 1e-3, True) is None and sup.stale == 0 and sup.stale_age == 0.0


def test_soft_limits_name_the_joint_and_the_actuator(sup, model):
    q = np.mean(model.joint_limits, axis=1)
    d = model.actuator_extension(q)
    assert sup.limits(q, d, 0.0) is None
    q_bad = q.copy()
    q_bad[2] = model.joint_limits[2, 1] + 0.01
    f = sup.limits(q_bad, d, 0.0)
    assert f.code == FaultCode.JOINT_LIMIT and "elbow joint q3" in f.reason
    d_bad = d.copy()
    d_bad[0] = model.params.actuators.shoulder.stroke[1] - 0.001  # inside the 2 mm end margin
    f = sup.limits(q, d_bad, 0.0)
    assert f.code == FaultCode.STROKE_LIMIT and "shoulder actuator" in f.reason


def test_following_error_arms_below_the_speed_scaled_bound_then_trips(sup):
    # bound = 10 mm + 0.05 s * |speed ref|: 15 mm at 100 mm/s
    assert sup.deviation_bound(0.1) == pytest.approx(0.015)
    sup.start_path(0.0)
    assert sup.deviation(0.080, 0.1, 1.0) is None  # approaching from 80 mm: not armed, no fault
    assert not sup.armed
    assert sup.deviation(0.0149, 0.1, 2.0) is None and not sup.armed  # arms below half the bound
    assert sup.deviation(0.0074, 0.1, 2.05) is None and sup.armed
    assert sup.deviation(0.0145, 0.1, 2.1) is None  # an overshoot inside the bound is fine
    f = sup.deviation(0.0151, 0.1, 2.2)
    assert f.code == FaultCode.PATH_DEVIATION and "15.10 mm exceeds the bound 15.00 mm" in f.reason
    assert sup.deviation(0.012, 0.0, 2.3).code == FaultCode.PATH_DEVIATION  # at standstill: 10 mm


def test_an_approach_that_never_converges_times_out(model):
    sup = Supervisor(SafetyConfig(approach_timeout=5.0), model.P, model.joint_limits, 1e-3)
    sup.start_path(10.0)
    assert sup.deviation(0.05, 0.1, 14.9) is None
    f = sup.deviation(0.05, 0.1, 15.1)
    assert f.code == FaultCode.APPROACH_TIMEOUT and "within 5 s" in f.reason


def test_singularity_margin_bus_errors_and_overruns(sup, model):
    assert sup.margin(0.09, "beta", 0.0) is None
    f = sup.margin(1e-4, "beta", 0.0)
    assert f.code == FaultCode.SINGULARITY and "rcond_1(beta)" in f.reason
    assert sup.margin(float("nan"), "beta", 0.0).code == FaultCode.SINGULARITY
    assert sup.bus_error("bus off", 0.0).code == FaultCode.BUS_ERROR  # default: the first one
    assert Supervisor.overrun(19, 20, 0.0) is None
    assert Supervisor.overrun(20, 20, 0.0).code == FaultCode.LOOP_OVERRUN


def test_controlled_stop_only_where_sensors_and_actuators_are_trusted():
    assert FaultCode.ENCODER_STALE not in CONTROLLED_STOP
    assert FaultCode.FIRMWARE_FAULT not in CONTROLLED_STOP
    assert FaultCode.LOOP_OVERRUN not in CONTROLLED_STOP
    assert FaultCode.PATH_DEVIATION in CONTROLLED_STOP


def test_hold_entered_outside_the_limits_tolerates_that_pose_and_ratchets_back_in(sup, model):
    lo = model.joint_limits[1, 0]
    q = np.mean(model.joint_limits, axis=1)
    d = model.actuator_extension(q)
    q[1] = lo - 0.03  # the shoulder sagged below its limit while disabled
    sup.allow_from(q, d)
    assert sup.limits(q, d, 0.0) is None  # holding there is allowed
    q[1] = lo - 0.035
    assert sup.limits(q, d, 0.0) is None  # within the 10 mrad allowance
    q[1] = lo - 0.041
    assert sup.limits(q, d, 0.0).code == FaultCode.JOINT_LIMIT  # further out: fault
    q[1] = lo + 0.05  # jogged back inside ...
    assert sup.limits(q, d, 0.0) is None
    q[1] = lo - 0.005  # ... and now the soft limit holds again
    assert sup.limits(q, d, 0.0).code == FaultCode.JOINT_LIMIT
    assert "shoulder joint q2" in sup.outside(q)
