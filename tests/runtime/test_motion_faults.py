"""Following error and stall detection (issue 11 item 2), lock-step against the in-process
emulator with the DEFAULT uncertain plant: with the shoulder encoder frozen (``freeze_encoder``,
undetected by the firmware), a jog, a hold, a path run, a controlled stop and the PID's trajectory
tracking each end in a latched fault at 0 V within 1 s, naming the shoulder and the mode, while
the TRUE shoulder (the emulator's plant) stays inside its joint limits. Without the fault, the
same runs stay fault-free (the no-false-alarm side is covered by every other lock-step test,
which runs with these checks on)."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.config.control import load_control
from cpmctl.config.controller import load_controller
from cpmctl.config.emulator import FaultSpec, load_emulator
from cpmctl.config.runtime import runtime_sections
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.modes import Mode
from cpmctl.runtime.motion_check import S_ARMED

SHOULDER = 1
FREEZE = FaultSpec(kind="freeze_encoder", at_cycle=0, count=10**6, axis=SHOULDER, detected=False)


@pytest.fixture()
def rig(repo):
    cfg = str(repo / "config" / "controller.yaml")
    control = load_control(cfg)
    emu = InProcessEmulator(load_emulator(str(repo / "config" / "emulator.yaml")))
    ctl = Controller(control, runtime_sections(load_controller(cfg)), emu.host_link)
    ctl.handshake(sleep=emu.sleep)
    clock = {"k": 0}
    lo, hi = control.model.joint_limits[SHOULDER]
    true_q2 = []

    def run(seconds, renew=None, until_fault=False):
        for _ in range(int(round(seconds / ctl.period))):
            if renew is not None and clock["k"] % 100 == 0:
                ctl.request(renew)  # the operator keeps the jog's lease alive
            ctl.cycle(clock["k"] * ctl.period)
            emu.service()  # lock-step: the device's turn
            clock["k"] += 1
            true_q2.append(float(emu.q[SHOULDER]))
            if until_fault and ctl.modes.mode == Mode.FAULT:
                return

    def freeze_and_expect_fault(mode, renew=None, frozen_since=None):
        assert ctl.modes.mode == mode and not ctl.faults
        if frozen_since is None:
            emu.inject(FREEZE)
        t0 = ctl.now if frozen_since is None else frozen_since
        n0 = len(true_q2)
        run(2.0, renew=renew, until_fault=True)
        assert ctl.modes.mode == Mode.FAULT, "no fault within 2 s of the freeze"
        f = ctl.faults[0]
        print(f"{mode.name}: {f.code.name} after {f.time - t0:.3f} s: {f.reason}")
        assert f.code.name in ("STALL", "FOLLOWING_ERROR") and "shoulder" in f.reason and mode.name in f.reason
        assert f.time - t0 <= 1.0
        assert np.all(ctl.u == 0.0)  # 0 V in the fault's own cycle
        run(0.002)
        assert np.all(emu.applied_voltage == 0.0) and emu.status()["state"] != "ENABLED"
        peak = max(true_q2[n0:])
        assert lo <= min(true_q2[n0:]) and peak <= hi, f"true shoulder reached {peak:.4f} rad (limits {lo}, {hi})"
        return f

    yield ctl, emu, run, freeze_and_expect_fault
    emu.close()


def test_a_frozen_shoulder_encoder_during_a_jog_faults_within_1_s(rig):
    ctl, emu, run, freeze_and_expect_fault = rig
    jog = {"cmd": "jog", "joint": 2, "velocity": 0.3}
    assert ctl.request(jog)["ok"]
    run(0.5, renew=jog)
    freeze_and_expect_fault(Mode.JOG, renew=jog)


def test_a_frozen_shoulder_encoder_in_hold_faults_within_1_s(rig):
    # HOLD takes over the jog's reference (as when the lease lapses): the servo keeps pushing the
    # shoulder towards it and the frozen reading never says it arrived (issue 11: +22 V for 8 s)
    ctl, emu, run, freeze_and_expect_fault = rig
    jog = {"cmd": "jog", "joint": 2, "velocity": 0.3}
    assert ctl.request(jog)["ok"]
    run(0.3, renew=jog)
    emu.inject(FREEZE)
    t0 = ctl.now
    run(0.02, renew=jog)
    assert ctl.request({"cmd": "hold"})["ok"]
    freeze_and_expect_fault(Mode.HOLD, frozen_since=t0)


def test_a_frozen_shoulder_encoder_while_following_a_path_faults_within_1_s(rig):
    ctl, emu, run, freeze_and_expect_fault = rig
    assert ctl.request({"cmd": "start", "path": "paper-fig3", "controller": "robust"})["ok"]
    run(4.0)  # onto the circle and along it
    assert ctl.sup.armed
    freeze_and_expect_fault(Mode.PATH)


def test_a_frozen_shoulder_encoder_during_a_controlled_stop_faults_within_1_s(rig):
    ctl, emu, run, freeze_and_expect_fault = rig
    assert ctl.request({"cmd": "start", "path": "paper-fig3", "controller": "robust"})["ok"]
    run(4.0)
    assert ctl.request({"cmd": "stop"})["ok"]  # ramps 100 mm/s to 0 in 0.4 s on the path
    run(0.01)
    freeze_and_expect_fault(Mode.STOPPING)


def test_a_frozen_shoulder_encoder_during_pid_trajectory_tracking_faults_within_1_s(rig):
    ctl, emu, run, freeze_and_expect_fault = rig
    assert ctl.request({"cmd": "start", "path": "paper-fig4", "controller": "robust"})["ok"]
    run(5.0)  # onto the circle (the PID baseline has no approach of its own)
    assert ctl.request({"cmd": "stop"})["ok"]
    run(1.5)
    assert ctl.modes.mode == Mode.HOLD
    assert ctl.request({"cmd": "start", "path": "paper-fig4", "controller": "pid"})["ok"]
    run(2.0)
    assert ctl.motion.S[S_ARMED] == 1.0  # the following error is armed
    freeze_and_expect_fault(Mode.TRAJECTORY)
