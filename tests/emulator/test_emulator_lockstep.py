"""The emulator in lock-step and real-time clock modes, seen from the host through the protocol:
one plant period per cycle handshake, determinism, latency, 0 V unless ENABLED, quantised
encoders, the true state for metrics, and the same behaviour over a python-can virtual bus."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cpmctl.config.emulator import load_emulator
from cpmctl.emulator.device import REALTIME, EmulatedDevice
from cpmctl.emulator.faults import SEND
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.transport import LinkBusError
from firmware_protocol import (
    EXTENSION_LSB,
    CommandCode,
    CountingDecoder,
    CycleAssembler,
    DeviceCommand,
    DeviceState,
    EncoderA,
    EncoderB,
    Heartbeat,
    Status,
    StatusRequest,
    VersionAnswer,
    VersionRequest,
    VoltageCommand,
    WatchdogConfig,
    encode,
)


class Host:
    """A minimal controller side: protocol codec, cycle assembler, link counters. No control.
    ``emu``: the in-process emulator this host drives lock-step (its turn before each drain)."""

    def __init__(self, link, emu=None):
        self.link = link
        self.emu = emu
        self.decoder = CountingDecoder()
        self.assembler = CycleAssembler()
        self.seq = 0
        self.statuses: list[Status] = []
        self.version: VersionAnswer | None = None
        self.bus_errors: list[str] = []
        self.cycles = []

    def send(self, msg) -> None:
        self.link.send(encode(msg))

    def drain(self):
        if self.emu is not None:
            self.emu.service()  # lock-step: the device takes what was sent and answers
        fresh = None
        for _ in range(1000):
            try:
                frame = self.link.recv(0.0)
            except LinkBusError as err:
                self.bus_errors.append(err.kind)
                continue
            if frame is None:
                break
            msg = self.decoder.decode(frame)
            if isinstance(msg, (EncoderA, EncoderB)):
                cyc = self.assembler.feed(msg)
                if cyc is not None:
                    fresh = cyc
                    self.cycles.append(cyc)
            elif isinstance(msg, Status):
                self.statuses.append(msg)
            elif isinstance(msg, VersionAnswer):
                self.version = msg
        return fresh

    def start(self, enable: bool = True, watchdog: float | None = None) -> None:
        self.send(VersionRequest())
        self.drain()
        if watchdog is not None:  # before ENABLE: refused while enabled
            self.send(WatchdogConfig(watchdog))
        if enable:
            self.send(DeviceCommand(CommandCode.ENABLE))
            self.drain()

    def cycle(self, u=(0.0, 0.0, 0.0, 0.0)):
        """Send this cycle's VOLTAGE_CMD; return the reply's EncoderCycle (or None)."""
        self.send(VoltageCommand(self.seq, tuple(float(x) for x in u)))
        self.seq = (self.seq + 1) & 0xFF
        return self.drain()


@pytest.fixture(scope="module")
def scenarios(repo):
    return {
        "default": load_emulator(str(repo / "config" / "emulator.yaml")),
        "nominal": load_emulator(str(repo / "config" / "emulator-nominal.yaml")),
    }


def rig(cfg, transport="memory"):
    emu = InProcessEmulator(cfg, transport=transport)
    host = Host(emu.host_link, emu)
    host.start()
    return emu, host


def test_one_plant_period_per_cycle_handshake(scenarios):
    emu, host = rig(scenarios["default"])
    with emu:
        assert emu.device.cycle == 0  # version and enable do not advance time
        for k in range(250):
            cyc = host.cycle()
            assert cyc is not None and cyc.seq == k % 256 and cyc.state == DeviceState.ENABLED
        assert emu.device.cycle == 250
        assert emu.device.plant_time == pytest.approx(0.25)
        assert host.assembler.counters["complete"] == 250
        assert host.assembler.counters["lost"] == host.assembler.counters["incomplete"] == 0


def test_the_reply_is_the_state_at_the_end_of_the_period(scenarios):
    """Nominal scenario (no quantisation, no noise): the reported extensions and waist motor
    angle are the true plant's, to the protocol's LSB, right after the period was integrated."""
    emu, host = rig(scenarios["nominal"])
    with emu:
        for _ in range(50):
            cyc = host.cycle((3.0, 8.0, -5.0, 4.0))
            true_d = emu.device.plant.extensions()
            np.testing.assert_allclose(cyc.position[1:], true_d, atol=EXTENSION_LSB / 2 + 1e-12)
            waist = emu.device.plant.waist_motor_angle()
            assert cyc.position[0] == pytest.approx(waist, abs=np.pi / 65536 + 1e-12)


def test_runs_are_deterministic(scenarios):
    def run():
        emu, host = rig(scenarios["default"])
        with emu:
            readings = [host.cycle((2.0, 10.0 * np.sin(0.01 * k), -4.0, 1.0)).position for k in range(300)]
            return np.array(readings), emu.q
    (r1, q1), (r2, q2) = run(), run()
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(q1, q2)


def test_encoders_are_quantised_and_noisy_in_the_default_scenario(scenarios):
    emu, host = rig(scenarios["default"])
    with emu:
        cycles = [host.cycle((0.0, 6.0, -6.0, 6.0)) for _ in range(200)]
    d = np.array([c.position[1:] for c in cycles])
    counts = d / 2e-6
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)  # whole 2 um steps
    waist = np.array([c.position[0] for c in cycles])
    wc = waist / (2 * np.pi / 4096)
    np.testing.assert_allclose(wc, np.round(wc), atol=1e-6)
    assert len(np.unique(np.round(wc))) > 1  # noise of ~half a count flips the reading


def test_latency_delays_the_voltage_by_one_period(scenarios):
    nominal = scenarios["nominal"]
    delayed = dataclasses.replace(nominal, latency_periods=1)
    u = (0.0, 12.0, 0.0, 0.0)
    applied = {}
    for name, cfg in (("none", nominal), ("one", delayed)):
        emu, host = rig(cfg)
        with emu:
            history = []
            for _ in range(3):
                host.cycle(u)
                history.append(emu.applied_voltage[1])
            applied[name] = history
    assert applied["none"] == [12.0, 12.0, 12.0]
    assert applied["one"] == [0.0, 12.0, 12.0]


def test_zero_volts_unless_enabled(scenarios):
    emu = InProcessEmulator(scenarios["nominal"])
    host = Host(emu.host_link, emu)
    with emu:
        host.start(enable=False)
        cyc = host.cycle((10.0, 10.0, 10.0, 10.0))
        assert cyc.state == DeviceState.DISABLED
        np.testing.assert_array_equal(emu.applied_voltage, 0.0)
        host.send(DeviceCommand(CommandCode.ENABLE))
        host.cycle((10.0, 10.0, 10.0, 10.0))
        np.testing.assert_array_equal(emu.applied_voltage, 10.0)
        host.send(DeviceCommand(CommandCode.DISABLE))
        host.drain()
        np.testing.assert_array_equal(emu.applied_voltage, 0.0)  # at once, not at the next cycle


def test_status_reports_the_truth(scenarios):
    emu, host = rig(scenarios["default"])
    with emu:
        for _ in range(20):
            host.cycle((1.0, 2.0, 3.0, 4.0))
        st = emu.status()
    for key in ("applied_voltage_V", "watchdog_tripped", "faults", "q", "qd", "state", "cycles", "counters"):
        assert key in st
    assert st["applied_voltage_V"] == [1.0, 2.0, 3.0, 4.0]  # latency 1: the previous command
    assert st["q"] == emu.q.tolist() and st["cycles"] == 20 and st["state"] == "ENABLED"
    assert st["counters"]["voltage_accepted"] == 20 and not st["watchdog_tripped"]


def test_virtual_bus_gives_the_same_run(scenarios):
    out = {}
    for transport in ("memory", "virtual"):
        emu, host = rig(scenarios["default"], transport)
        with emu:
            for k in range(100):
                host.cycle((0.0, 5.0, -3.0 + 0.05 * k, 1.0))
            out[transport] = (emu.q, [c.position for c in host.cycles])
    np.testing.assert_array_equal(out["memory"][0], out["virtual"][0])
    assert out["memory"][1] == out["virtual"][1]


def _realtime_enabled(scenarios, t, u):
    """A real-time device at wall time ``t``: version checked, ENABLED, voltage ``u`` commanded."""
    dev = EmulatedDevice(scenarios["nominal"], REALTIME)
    dev.update(t)
    dev.receive(encode(VersionRequest()), t)
    dev.receive(encode(DeviceCommand(CommandCode.ENABLE)), t)
    dev.receive(encode(VoltageCommand(0, u)), t)
    return dev


def test_realtime_clock_advances_with_the_wall_clock(scenarios):
    """Driven by a fake clock: one period per period elapsed; a late controller's voltage stays
    applied; with no command for the watchdog timeout, 0 V and WATCHDOG."""
    t = 100.0
    dev = _realtime_enabled(scenarios, t, (0.0, 6.0, 0.0, 0.0))
    assert dev.cycle == 0
    dev.update(t + 0.0105)  # 10.5 ms later
    assert dev.cycle == 10
    np.testing.assert_array_equal(dev.applied_voltage, [0.0, 6.0, 0.0, 0.0])  # held while late
    dev.update(t + 0.0495)
    assert dev.firmware.enabled
    dev.update(t + 0.0515)
    assert not dev.firmware.enabled and dev.firmware.watchdog_tripped
    np.testing.assert_array_equal(dev.applied_voltage, 0.0)


def _encoder_seqs(out):
    """(seq, shoulder extension [m]) of the EncoderA replies among a device's outgoing items."""
    dec = CountingDecoder()
    msgs = [dec.decode(frame) for kind, frame in out if kind == SEND]
    return [(m.seq, m.shoulder_extension) for m in msgs if isinstance(m, EncoderA)]


def test_realtime_paces_commands_found_queued_after_a_stall(scenarios):
    """A descheduled emulator finds 5 periods due and 5 VOLTAGE_CMDs queued (the controller kept
    its 1 kHz): each command is answered one plant period after the one before, as the firmware
    on its microcontroller would have, not all with one sample 5 periods newer."""
    t = 100.0
    dev = _realtime_enabled(scenarios, t, (0.0, 8.0, 0.0, 0.0))
    dev.update(t + 0.0201)  # moving: 20 periods at 8 V on the shoulder
    assert dev.cycle == 20
    now = t + 0.0251  # 5 periods due, nothing run
    cycles, replies = [], []
    for k in range(5):
        out = dev.receive(encode(VoltageCommand(1 + k, (0.0, 8.0, 0.0, 0.0))), now, queued_after=4 - k)
        cycles.append(dev.cycle)
        replies += _encoder_seqs(out)
    assert cycles == [21, 22, 23, 24, 25]  # one period before each, the last one up to date
    assert [s for s, _ in replies] == [1, 2, 3, 4, 5]
    steps = np.diff([d for _, d in replies])  # the shoulder actuator's reading, period by period
    assert np.all(steps != 0.0) and np.ptp(steps) < 0.5 * np.abs(steps).mean()  # even steps, no jump
    assert dev.counters["paced_commands"] == 4
    assert _encoder_seqs(dev.update(now)) == [] and dev.cycle == 25  # nothing left to catch up


def test_realtime_pacing_after_a_stall_longer_than_the_watchdog_does_not_trip_it(scenarios):
    """The emulator alone was descheduled for 60 ms (watchdog 50 ms) while the controller kept
    sending: 60 commands wait, each arrived on time. The periods owed are checked at the times
    they ended, so the watchdog must not trip, as it would not on the real firmware."""
    t = 100.0
    dev = _realtime_enabled(scenarios, t, (0.0, 0.0, 0.0, 0.0))
    assert dev.firmware.watchdog_timeout == pytest.approx(0.05)
    now = t + 0.0605
    for k in range(60):
        dev.receive(encode(VoltageCommand(1 + k, (0.0, 0.0, 0.0, 0.0))), now, queued_after=59 - k)
    assert dev.cycle == 60 and dev.firmware.enabled and not dev.firmware.watchdog_tripped
    dev.update(now + 0.0509)  # and then nothing more: it trips once 50 ms have passed on the wall
    assert dev.firmware.watchdog_tripped and dev.firmware.trip_age > 0.05


def test_realtime_runs_every_period_due_before_a_lone_late_command(scenarios):
    """One command after the same stall: the firmware would have run all 5 periods by the time it
    arrived, so its reply carries the newest sample."""
    t = 100.0
    dev = _realtime_enabled(scenarios, t, (0.0, 0.0, 0.0, 0.0))
    dev.update(t + 0.0201)
    out = dev.receive(encode(VoltageCommand(1, (0.0, 0.0, 0.0, 0.0))), t + 0.0251)
    assert dev.cycle == 25 and [s for s, _ in _encoder_seqs(out)] == [1]
    assert dev.counters["paced_commands"] == 0


def test_realtime_batch_counts_only_voltage_commands_as_queued(scenarios):
    """The server hands over what it read in one pass: 3 VOLTAGE_CMDs mixed with a heartbeat and
    a status request after a 3-period stall. One period runs before each command, none for the
    other frames, and every command is answered."""
    t = 100.0
    dev = _realtime_enabled(scenarios, t, (0.0, 8.0, 0.0, 0.0))
    dev.update(t + 0.0101)
    assert dev.cycle == 10
    frames = [encode(Heartbeat(1)), encode(VoltageCommand(1, (0.0, 8.0, 0.0, 0.0))), encode(StatusRequest()),
              encode(VoltageCommand(2, (0.0, 8.0, 0.0, 0.0))), encode(VoltageCommand(3, (0.0, 8.0, 0.0, 0.0)))]
    out = dev.receive_batch(frames, t + 0.0131)
    assert dev.cycle == 13 and [s for s, _ in _encoder_seqs(out)] == [1, 2, 3]
    steps = np.diff([d for _, d in _encoder_seqs(out)])
    assert np.all(steps != 0.0)  # one period apart, not one sample for all three
    assert dev.counters["paced_commands"] == 2

