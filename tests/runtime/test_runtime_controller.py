"""The Controller's cycle against a scripted firmware double that speaks the protocol (encoded and
decoded with firmware_protocol): estop and faults on the wire in the same cycle, stale data,
implausible readings, firmware faults, jog lease timing, command validation and refusals.
The arm of the double does not move (closed-loop behaviour is tested against the emulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.config.control import load_control
from cpmctl.config.runtime import ApproachConfig, RuntimeSections, SafetyConfig
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.modes import Mode
from cpmctl.transport.base import Link
from firmware_protocol import (
    CommandCode,
    DeviceCommand,
    DeviceState,
    Fault,
    Heartbeat,
    Status,
    VersionAnswer,
    VersionRequest,
    VoltageCommand,
    WatchdogConfig,
    decode,
    encode,
    encoder_messages,
)

T = 1e-3
Q0 = np.array([0.3, 0.5, -1.3, 0.9])


class FirmwareDouble(Link):
    """Answers like the firmware (SPEC.md): version, watchdog config, device commands, and one
    ENCODER_A/B pair per VOLTAGE_CMD with the same seq. ``silent`` drops everything (cable pull)."""

    def __init__(self, reading):
        super().__init__("double")
        self.reading = tuple(reading)
        self.state = DeviceState.DISABLED
        self.faults = Fault.NONE
        self.inbox: list = []
        self.sent: list = []  # decoded host messages, in order, with the cycle they arrived in
        self.silent = False
        self.cycle = 0

    def _open_impl(self): pass

    def _close_impl(self): pass

    def _send_impl(self, frame):
        msg = decode(frame)
        self.sent.append((self.cycle, msg))
        if self.silent:
            return
        if isinstance(msg, VersionRequest):
            self.inbox.append(encode(VersionAnswer(1, 0, 7)))
        elif isinstance(msg, WatchdogConfig):
            self.inbox.append(encode(Status(self.state, self.faults)))
        elif isinstance(msg, DeviceCommand):
            if msg.command == CommandCode.ENABLE and not self.faults:
                self.state = DeviceState.ENABLED
            elif msg.command in (CommandCode.DISABLE, CommandCode.ESTOP):
                self.state = DeviceState.DISABLED
            elif msg.command == CommandCode.CLEAR_FAULT:
                self.faults = Fault.NONE
                self.state = DeviceState.DISABLED
            self.inbox.append(encode(Status(self.state, self.faults)))
        elif isinstance(msg, VoltageCommand):
            a, b = encoder_messages(msg.seq, self.state, self.reading)
            self.inbox += [encode(a), encode(b)]

    def _recv_impl(self, timeout):
        return self.inbox.pop(0) if self.inbox else None

    def voltages(self, cycle):
        return [m.u for c, m in self.sent if c == cycle and isinstance(m, VoltageCommand)]

    def commands(self, cycle=None):
        return [m.command for c, m in self.sent if isinstance(m, DeviceCommand) and (cycle is None or c == cycle)]


@pytest.fixture(scope="module")
def control(repo):
    return load_control(str(repo / "config" / "controller.yaml"))


def reading_of(model, q):
    d = model.actuator_extension(q)
    return (q[0] * model.params.motors.waist.gear_ratio, *d)


def make(control, **safety):
    rt = RuntimeSections(safety=SafetyConfig(**safety)) if safety else RuntimeSections()
    fw = FirmwareDouble(reading_of(control.model, Q0))
    fw.open()
    ctl = Controller(control, rt, fw)
    ctl.handshake(sleep=lambda s: None)
    return ctl, fw


def run(ctl, fw, n, start=None):
    t0 = ctl.now if start is None else start
    for k in range(1, n + 1):
        fw.cycle += 1
        ctl.cycle(t0 + k * T)


def test_handshake_takes_the_first_reading_as_the_state(control):
    ctl, fw = make(control)
    assert isinstance(fw.sent[0][1], VersionRequest)
    assert any(isinstance(m, WatchdogConfig) and m.timeout == pytest.approx(0.05) for _, m in fw.sent)
    np.testing.assert_allclose(ctl.est.q, Q0, atol=2e-6)  # the wire LSBs: 0.25 um, 2 pi / 65536 / r1
    assert ctl.modes.mode == Mode.DISABLED


def test_hold_enables_and_holds_with_gravity_voltages(control):
    ctl, fw = make(control)
    assert ctl.request({"cmd": "hold"})["ok"]
    run(ctl, fw, 20)
    assert ctl.modes.mode == Mode.HOLD
    assert CommandCode.ENABLE in fw.commands()
    u = np.array(fw.voltages(fw.cycle)[0])
    m = control.model
    expected = np.linalg.solve(m.input_matrix(Q0), m.bias_forces(Q0, np.zeros(4)))
    np.testing.assert_allclose(u, expected, atol=0.01)  # 4 mV LSB on the wire


def test_estop_sends_disable_and_zero_volts_in_the_same_cycle(control):
    ctl, fw = make(control)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, 10)
    assert any(abs(x) > 0.1 for x in fw.voltages(fw.cycle)[0])
    ctl.inbox.put(_posted(ctl, {"cmd": "estop"}))  # as the socket thread would
    fw.cycle += 1
    ctl.cycle(ctl.now + T)
    assert fw.commands(fw.cycle) == [CommandCode.DISABLE]
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]
    assert ctl.modes.mode == Mode.ESTOP  # latched until reset (test_runtime_estop_latch.py)
    # and the DISABLE frame went out before the voltage frame of that cycle
    kinds = [type(m) for c, m in fw.sent if c == fw.cycle]
    assert kinds.index(DeviceCommand) < kinds.index(VoltageCommand)


def _posted(ctl, req):
    from cpmctl.runtime.controller import _Pending

    return _Pending(ctl.parser.parse(req))


def test_a_cable_pull_faults_after_the_configured_cycles_with_zero_volts(control):
    ctl, fw = make(control, stale_timeout=4 * T)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, 10)
    fw.silent = True
    fw.inbox.clear()  # the cable is cut: nothing in flight arrives either
    pulled = fw.cycle
    run(ctl, fw, 3)
    assert ctl.modes.mode == Mode.HOLD  # 3 stale cycles: not yet
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.FAULT
    assert ctl.faults[0].code.name == "ENCODER_STALE"
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]
    assert fw.commands(fw.cycle) == [CommandCode.DISABLE]
    assert fw.cycle - pulled == 4
    status = ctl.status()
    assert status["faults"][0]["code"] == "ENCODER_STALE" and "4.0 ms (limit 4 ms)" in status["faults"][0]["reason"]


def test_fault_latches_until_reset_then_start_is_accepted_again(control):
    ctl, fw = make(control, stale_timeout=2 * T)
    ctl.request({"cmd": "hold"})
    fw.silent = True
    run(ctl, fw, 3)
    assert ctl.modes.mode == Mode.FAULT
    fw.silent = False
    run(ctl, fw, 5)
    assert ctl.modes.mode == Mode.FAULT  # data is back, but the fault latches
    r = ctl.request({"cmd": "start", "path": "paper-fig4"})
    assert not r["ok"] and r["kind"] == "refused" and "reset first" in r["error"]
    assert ctl.request({"cmd": "reset"})["ok"]
    fw.cycle += 1
    ctl.cycle(ctl.now + T)
    assert CommandCode.CLEAR_FAULT in fw.commands(fw.cycle)
    run(ctl, fw, 5)
    assert ctl.modes.mode == Mode.DISABLED and not ctl.faults
    assert ctl.request({"cmd": "hold"})["ok"]


def test_firmware_fault_bits_latch_a_fault_naming_them(control):
    ctl, fw = make(control)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, 5)
    fw.faults = Fault.OVERCURRENT | Fault.OVERTEMPERATURE
    fw.state = DeviceState.FAULT
    fw.inbox.append(encode(Status(DeviceState.FAULT, fw.faults)))
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.FAULT
    f = ctl.faults[0]
    assert f.code.name == "FIRMWARE_FAULT" and "OVERCURRENT" in f.reason and "OVERTEMPERATURE" in f.reason


def test_implausible_reading_faults_immediately(control):
    ctl, fw = make(control)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, 5)
    r = list(fw.reading)
    r[1] += 0.01  # 10 mm in one cycle
    fw.reading = tuple(r)
    run(ctl, fw, 2)
    assert ctl.modes.mode == Mode.FAULT and ctl.faults[0].code.name == "ENCODER_IMPLAUSIBLE"
    assert "shoulder extension rate" in ctl.faults[0].reason


def test_jog_lease_lapses_to_hold_within_lease_plus_one_period(control):
    ctl, fw = make(control)
    r = ctl.request({"cmd": "jog", "joint": 1, "velocity": 0.1})
    assert r["ok"] and ctl.modes.mode == Mode.JOG
    t_cmd = ctl.now
    lapsed_at = None
    for k in range(1, 400):
        fw.cycle += 1
        ctl.cycle(t_cmd + k * T)
        if ctl.modes.mode != Mode.JOG:
            lapsed_at = ctl.now
            break
    assert ctl.modes.mode == Mode.HOLD
    assert 0.2 - 1e-9 <= lapsed_at - t_cmd <= 0.2 + T + 1e-9
    assert "jog lease lapsed" in ctl.modes.last.reason
    # the reference moved at 0.1 rad/s during the lease, then stopped
    assert ctl.q_ref[0] - Q0[0] == pytest.approx(0.1 * 0.2, abs=2 * 0.1 * T)
    before = ctl.q_ref.copy()
    run(ctl, fw, 50)
    np.testing.assert_array_equal(ctl.q_ref, before)


def test_renewing_keeps_the_jog_alive(control):
    # following error and stall relaxed: the double's arm never moves, so a 0.75 s jog against it
    # IS a stall (both tested in test_motion_faults.py); only the lease is under test here
    ctl, fw = make(control, stall_time=10.0, following_error_min=1.0)
    ctl.request({"cmd": "jog", "axis": "z", "velocity": 0.02})
    for _ in range(5):
        run(ctl, fw, 150)
        assert ctl.modes.mode == Mode.JOG
        ctl.request({"cmd": "jog", "axis": "z", "velocity": 0.02})
    assert ctl.request({"cmd": "jog", "stop": True})["ok"]
    assert ctl.modes.mode == Mode.HOLD


@pytest.mark.parametrize(
    "req, text",
    [
        ({"cmd": "fly"}, "unknown command 'fly'"),
        ({"cmd": "start", "path": "nowhere"},
         "unknown path 'nowhere' (known: paper-fig3, paper-fig4, vertical-ellipse)"),
        ({"cmd": "start", "controller": "lqr"}, "'controller' must be robust, state-feedback or pid"),
        ({"cmd": "start", "speed": 0.5}, "speed 500 mm/s exceeds the limit 200 mm/s"),
        ({"cmd": "start", "speed": "fast"}, "'speed' must be a finite number in m/s"),
        ({"cmd": "stop", "now": True}, "stop: unknown field 'now'"),
        ({"cmd": "jog", "joint": 2}, "jog: missing field 'velocity'"),
        ({"cmd": "jog", "joint": 2, "velocity": 9.0}, "exceeds the limit"),
        ({"cmd": 3}, "needs a string 'cmd'"),
    ],
)
def test_bad_requests_get_an_error_naming_what_is_wrong(control, req, text):
    ctl, _ = make(control)
    r = ctl.request(req)
    assert r["ok"] is False and r["kind"] == "invalid"
    assert text in r["error"]


def test_start_is_refused_while_jogging_and_stop_is_harmless_at_rest(control):
    ctl, fw = make(control)
    assert ctl.request({"cmd": "stop"})["ok"]
    ctl.request({"cmd": "jog", "joint": 4, "velocity": 0.1})
    r = ctl.request({"cmd": "start"})
    assert r["ok"] is False and r["kind"] == "refused" and "JOG" in r["error"]


def test_the_record_carries_the_cycle(control):
    ctl, fw = make(control)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, 3)
    from cpmctl.runtime import record as R

    rec = ctl.rec
    assert rec[R.R_MODE] == int(Mode.HOLD)
    np.testing.assert_allclose(rec[R.R_Q : R.R_Q + 4], ctl.est.q)
    np.testing.assert_allclose(rec[R.R_Y : R.R_Y + 4], control.model.wrist_output(Q0), atol=2e-6)
    np.testing.assert_allclose(rec[R.R_U : R.R_U + 4], ctl.u)
    assert rec[R.R_SEQ] == fw.sent[-1][1].seq if isinstance(fw.sent[-1][1], VoltageCommand) else True
    assert math.isfinite(rec[R.R_T])


def test_heartbeat_at_ten_hertz(control):
    ctl, fw = make(control)
    n0 = sum(isinstance(m, Heartbeat) for _, m in fw.sent)
    run(ctl, fw, 1000)
    assert sum(isinstance(m, Heartbeat) for _, m in fw.sent) - n0 == 10


def test_start_is_refused_outside_the_soft_limits_but_hold_and_jog_back_work(control):
    q = Q0.copy()
    q[1] = control.model.joint_limits[1, 0] - 0.02  # sagged below the shoulder's limit
    fw = FirmwareDouble(reading_of(control.model, q))
    fw.open()
    ctl = Controller(control, RuntimeSections(), fw)
    ctl.handshake(sleep=lambda s: None)
    r = ctl.request({"cmd": "start", "path": "paper-fig3"})
    assert not r["ok"] and r["kind"] == "refused" and "shoulder joint q2" in r["error"]
    assert ctl.request({"cmd": "hold"})["ok"]
    run(ctl, fw, 20)
    assert ctl.modes.mode == Mode.HOLD and not ctl.faults
    assert ctl.request({"cmd": "jog", "joint": 2, "velocity": -0.1})["ok"]  # outward: the jog does not move
    run(ctl, fw, 50)
    assert ctl.q_ref[1] == pytest.approx(q[1], abs=2e-6)
    assert ctl.request({"cmd": "jog", "joint": 2, "velocity": 0.1})["ok"]  # inward: it moves
    run(ctl, fw, 50)
    assert ctl.q_ref[1] > q[1] + 0.004


def test_a_can_bus_error_latches_bus_error_with_zero_volts(control):
    from cpmctl.transport.errors import LinkBusError

    ctl, fw = make(control)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, 5)
    real = fw._recv_impl

    def bus_off(timeout):
        fw._recv_impl = real
        raise LinkBusError("double", "bus_off", "controller is bus-off", 1)

    fw._recv_impl = bus_off
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.FAULT
    assert ctl.faults[0].code.name == "BUS_ERROR" and "bus-off" in ctl.faults[0].reason
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)] and CommandCode.DISABLE in fw.commands(fw.cycle)


def test_consecutive_loop_overruns_latch_loop_overrun(control):
    from cpmctl.runtime.loop import LoopTiming

    ctl, fw = make(control)
    ctl.timing = LoopTiming()
    ctl.request({"cmd": "hold"})
    ctl.timing.late_cycles = ctl.rt.loop.max_consecutive_misses - 1
    run(ctl, fw, 3)
    assert ctl.modes.mode == Mode.HOLD
    ctl.timing.late_cycles = ctl.rt.loop.max_consecutive_misses
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.FAULT and ctl.faults[0].code.name == "LOOP_OVERRUN"
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]


def test_a_start_on_the_circle_axis_is_a_singularity_fault_with_a_controlled_stop(control):
    from cpmctl.model.kinematics import inverse_kinematics_k

    m = control.model
    q = np.zeros(4)
    assert inverse_kinematics_k(np.array([0.0, 0.5, 0.1, 0.0]), m.P, -1.0, q) == 0  # paper-fig4's centre
    fw = FirmwareDouble(reading_of(m, q))
    fw.open()
    # the law itself on the axis: capture the start directly (the governor would approach sigma(0) first)
    ctl = Controller(control, RuntimeSections(approach=ApproachConfig(capture_distance=0.2)), fw)
    ctl.handshake(sleep=lambda s: None)
    assert ctl.request({"cmd": "start", "path": "paper-fig4"})["ok"]
    run(ctl, fw, 2)
    assert ctl.modes.mode == Mode.FAULT
    f = ctl.faults[0]
    assert f.code.name == "SINGULARITY" and "centre" in f.reason and f.controlled_stop
    assert any(abs(v) > 0.1 for v in fw.voltages(fw.cycle)[0])  # holding the pose first ...
    run(ctl, fw, int(ctl.rt.safety.controlled_stop_time / T) + 2)
    assert fw.voltages(fw.cycle) == [(0.0, 0.0, 0.0, 0.0)]  # ... then 0 V
    assert CommandCode.DISABLE in fw.commands()
