"""Every injected fault is seen by the host as what it is, through the protocol's own counters
and status bits (CycleAssembler, CountingDecoder, STATUS, the encoder status bits, the link's
error counters), over the in-memory link, a python-can virtual bus, and the serial and slcan
pty pairs. Faults are injected at run time or scripted in the scenario."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_emulator_lockstep import Host

from cpmctl.config.emulator import FaultSpec, emulator_from_dict, load_emulator
from cpmctl.emulator.device import LOCKSTEP, EmulatedDevice
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.emulator.outlets import make_outlet
from cpmctl.transport import KINDS, open_link_pair
from firmware_protocol import CommandCode, DeviceCommand, DeviceState, Fault, VersionRequest, VoltageCommand


@pytest.fixture(scope="module")
def nominal(repo):
    return load_emulator(str(repo / "config" / "emulator-nominal.yaml"))


def running(cfg, transport="memory", warm=5):
    emu = InProcessEmulator(cfg, transport=transport)
    host = Host(emu.host_link, emu)
    host.start()
    for _ in range(warm):
        host.cycle()
    return emu, host


def test_drop_out_one_frame_is_an_incomplete_cycle_two_are_a_lost_cycle(nominal):
    emu, host = running(nominal)
    with emu:
        emu.inject(FaultSpec(kind="drop", count=1))
        for _ in range(3):
            host.cycle()
        assert host.assembler.counters["incomplete"] == 1 and host.assembler.counters["lost"] == 0
        emu.inject(FaultSpec(kind="drop", count=2))
        for _ in range(3):
            host.cycle()
        assert host.assembler.counters["incomplete"] == 1 and host.assembler.counters["lost"] == 1
        assert host.decoder.errors == 0


def test_drop_in_loses_commands_without_a_reply_and_status_lags(nominal):
    emu, host = running(nominal)
    with emu:
        t0 = emu.device.plant_time
        emu.inject(FaultSpec(kind="drop", direction="in", count=3))
        replies = [host.cycle() for _ in range(3)]
        assert replies == [None, None, None]
        assert emu.device.plant_time == pytest.approx(t0 + 0.003)  # the plant went on
        cyc = host.cycle()
        assert cyc is not None and host.assembler.counters["lost"] == 3
        st = emu.device.firmware.status()
        assert st.last_voltage_seq == cyc.seq and st.stale_cmd_count == 0


def test_delayed_frames_arrive_stale(nominal):
    emu, host = running(nominal)
    with emu:
        emu.inject(FaultSpec(kind="delay", count=2, delay_periods=3))
        for _ in range(6):
            host.cycle()
        c = host.assembler.counters
        assert c["stale"] == 2 and c["lost"] == 1  # both halves of one cycle came 3 cycles late


@pytest.mark.parametrize("transport", ["memory", "virtual"])
def test_corrupt_out_on_can_is_an_error_frame(nominal, transport):
    emu, host = running(nominal, transport)
    with emu:
        emu.inject(FaultSpec(kind="corrupt", count=3))
        for _ in range(4):
            host.cycle()
        assert host.bus_errors == ["error_frame"] * 3
        assert host.link.counters["error_frame"] == 3
        assert host.decoder.errors == 0  # nothing wrong got through


def test_corrupt_in_counts_in_the_firmwares_rx_errors(nominal):
    emu, host = running(nominal)
    with emu:
        before = emu.device.firmware.status().rx_error_count
        emu.inject(FaultSpec(kind="corrupt", direction="in", count=2))
        assert [host.cycle() for _ in range(2)] == [None, None]
        host.send(DeviceCommand(CommandCode.DISABLE))  # any command brings a STATUS
        host.drain()
        assert host.statuses[-1].rx_error_count == before + 2


def test_detected_frozen_encoder_sets_its_bit_and_latches_encoder(nominal):
    emu, host = running(nominal)
    with emu:
        emu.inject(FaultSpec(kind="freeze_encoder", axis=2, count=20, detected=True))
        cyc = host.cycle((0.0, 0.0, 8.0, 0.0))
        assert cyc.encoder_fault == (False, False, True, False)
        assert cyc.state == DeviceState.FAULT
        assert host.statuses[-1].faults & Fault.ENCODER
        np.testing.assert_array_equal(emu.applied_voltage, 0.0)
        host.send(DeviceCommand(CommandCode.CLEAR_FAULT))
        host.drain()
        assert host.statuses[-1].faults & Fault.ENCODER  # refused: the cause persists
        for _ in range(20):
            host.cycle()
        host.send(DeviceCommand(CommandCode.CLEAR_FAULT))
        host.drain()
        assert host.statuses[-1].state == DeviceState.DISABLED and host.statuses[-1].faults == Fault.NONE


def test_undetected_frozen_encoder_reads_a_constant(nominal):
    emu, host = running(nominal)
    with emu:
        emu.inject(FaultSpec(kind="freeze_encoder", axis=1, count=50, detected=False))
        cycles = [host.cycle((0.0, 12.0, 0.0, 0.0)) for _ in range(50)]
        reported = {c.position[1] for c in cycles}
        assert len(reported) == 1
        assert cycles[-1].encoder_fault == (False,) * 4 and cycles[-1].state == DeviceState.ENABLED
        assert abs(emu.device.plant.extensions()[0] - cycles[0].position[1]) > 1e-3  # truth moved on
        after = host.cycle((0.0, 12.0, 0.0, 0.0))
        assert after.position[1] == pytest.approx(emu.device.plant.extensions()[0], abs=1e-6)


def test_jump_encoder_offsets_the_reading(nominal):
    emu, host = running(nominal)
    with emu:
        emu.inject(FaultSpec(kind="jump_encoder", axis=3, amount=0.005, count=2, detected=False))
        jumped = host.cycle()
        assert jumped.position[3] - emu.device.plant.extensions()[2] == pytest.approx(0.005, abs=1e-6)
        host.cycle()
        back = host.cycle()
        assert back.position[3] == pytest.approx(emu.device.plant.extensions()[2], abs=1e-6)


def test_silent_is_a_cable_pull_and_the_watchdog_trips(nominal):
    emu, host = running(nominal)
    with emu:
        emu.inject(FaultSpec(kind="silent", count=80))
        replies = [host.cycle((0.0, 5.0, 0.0, 0.0)) for _ in range(80)]
        assert all(r is None for r in replies)
        assert not emu.device.firmware.enabled  # 50 ms without a command that got through
        np.testing.assert_array_equal(emu.applied_voltage, 0.0)
        cyc = host.cycle()
        assert cyc.state == DeviceState.FAULT
        assert host.statuses[-1].faults & Fault.WATCHDOG
        assert host.assembler.counters["lost"] == 80


@pytest.mark.parametrize("transport", ["memory", "virtual"])
def test_bus_off_is_signalled_and_latched_as_bus(nominal, transport):
    emu, host = running(nominal, transport)
    with emu:
        emu.inject(FaultSpec(kind="bus_off", count=10))
        replies = [host.cycle() for _ in range(10)]
        assert host.bus_errors == ["bus_off"] and replies == [None] * 10
        assert host.link.counters["bus_off"] == 1
        cyc = host.cycle()
        assert cyc.state == DeviceState.FAULT
        assert host.statuses[-1].faults & Fault.BUS


def test_faults_scripted_in_the_scenario(repo, nominal):
    data = {
        "plant": {"model": "cpm.yaml", "initial_q": [0.0, 0.6, -1.6, 1.0]},
        "faults": {"glitch": {"kind": "drop", "at_cycle": 10, "count": 2},
                   "late": {"kind": "delay", "at_time": 0.020, "count": 2, "delay_periods": 2}},
    }
    cfg = emulator_from_dict(data, str(repo / "config" / "scripted.yaml"))
    emu, host = running(cfg, warm=0)
    with emu:
        for _ in range(30):
            host.cycle()
        c = host.assembler.counters
        assert c["lost"] == 2 and c["stale"] == 2  # the dropped cycle, the delayed cycle
        assert host.cycles[9].seq == 9 and host.cycles[10].seq == 11  # cycle 10 (seq 10) was dropped


@pytest.mark.parametrize(("kind", "counter"), [("serial", "crc_error"), ("slcan", "rx_malformed")])
def test_corrupt_out_on_a_pty_is_a_damaged_frame(nominal, kind, counter):
    """The same fault over the real pty transports: the serial host's decoder counts a CRC error,
    python-can's slcan host a malformed line; the rest of the cycle arrives intact."""
    host_link, dev_link = open_link_pair(kind)
    dev = EmulatedDevice(nominal, LOCKSTEP)
    outlet = make_outlet(KINDS[kind].medium, dev_link)
    host = Host(host_link)

    def exchange(msg):
        host.send(msg)
        deadline = time.monotonic() + 2.0
        frame = None
        while frame is None and time.monotonic() < deadline:
            frame = dev_link.recv(0.01)
        assert frame is not None
        outlet.send(dev.receive(frame, 0.0))

    try:
        exchange(VersionRequest())
        dev.inject(FaultSpec(kind="corrupt", count=1))
        for seq in range(3):
            exchange(VoltageCommand(seq, (0.0, 0.0, 0.0, 0.0)))
        deadline = time.monotonic() + 2.0
        c = host.assembler.counters
        while c["complete"] < 2 and time.monotonic() < deadline:
            host.drain()
            time.sleep(0.005)
        assert host_link.counters.get(counter) == 1
        assert c["incomplete"] == 1 and c["complete"] == 2
        assert host.decoder.errors == 0
    finally:
        host_link.close()
        dev_link.close()


def test_clear_injections_releases_held_frames(nominal):
    emu, host = running(nominal)
    with emu:
        emu.inject(FaultSpec(kind="delay", count=2, delay_periods=50))
        host.cycle()
        emu.inject(FaultSpec(kind="silent", count=1000))
        emu.clear_injections()
        assert host.drain() is not None  # the held cycle arrived
        assert host.cycle() is not None  # and the line is back
        assert emu.status()["injections"] == []
