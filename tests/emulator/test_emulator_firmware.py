"""The firmware twin against firmware_protocol/SPEC.md: the state-machine table (section 6), the
watchdog fed only by accepted voltage commands (section 5), sequence numbers (section 4),
version refusal (section 3) and bad command frames. Time is passed in; no I/O."""

from __future__ import annotations

import pytest

from cpmctl.emulator.firmware import FirmwareTiming, FirmwareTwin
from firmware_protocol import (
    PROTOCOL_MAJOR,
    CommandCode,
    CommandResult,
    DeviceCommand,
    DeviceState,
    Fault,
    Frame,
    Heartbeat,
    MsgId,
    Status,
    StatusRequest,
    VersionAnswer,
    VersionRequest,
    VoltageCommand,
    WatchdogConfig,
    encode,
)

D, E, F = DeviceState.DISABLED, DeviceState.ENABLED, DeviceState.FAULT
OK = CommandResult.OK


def fw_in(state: DeviceState) -> FirmwareTwin:
    fw = FirmwareTwin(FirmwareTiming(watchdog_timeout=0.05))
    fw.handle(encode(VersionRequest()), 0.0, 0.0)
    if state == E:
        fw.handle(encode(DeviceCommand(CommandCode.ENABLE)), 0.0, 0.0)
    elif state == F:
        fw.handle(encode(DeviceCommand(CommandCode.ESTOP)), 0.0, 0.0)
    assert fw.state == state
    return fw


def command(fw, code, now=0.0):
    replies, accepted = fw.handle(encode(DeviceCommand(code)), now, now)
    assert accepted is None
    assert len(replies) == 1 and isinstance(replies[0], Status)  # every command is answered
    return replies[0]


# SPEC.md section 6, row by row: (state, command, result, next state)
TABLE = [
    (D, CommandCode.ENABLE, OK, E),
    (D, CommandCode.DISABLE, OK, D),
    (D, CommandCode.CLEAR_FAULT, OK, D),
    (E, CommandCode.DISABLE, OK, D),
    (E, CommandCode.ENABLE, OK, E),
    (E, CommandCode.CLEAR_FAULT, OK, E),
    (F, CommandCode.ENABLE, CommandResult.REFUSED_FAULT_LATCHED, F),
    (F, CommandCode.DISABLE, OK, F),
    (F, CommandCode.CLEAR_FAULT, OK, D),
    (D, CommandCode.ESTOP, OK, F),
    (E, CommandCode.ESTOP, OK, F),
    (F, CommandCode.ESTOP, OK, F),
]


@pytest.mark.parametrize(("state", "code", "result", "after"), TABLE)
def test_state_machine_table(state, code, result, after):
    fw = fw_in(state)
    st = command(fw, code)
    assert (st.cmd_result, st.state, fw.state) == (result, after, after)


def test_enable_needs_a_version_request_with_our_major():
    fw = FirmwareTwin()
    assert command(fw, CommandCode.ENABLE).cmd_result == CommandResult.REFUSED_VERSION
    replies, _ = fw.handle(encode(VersionRequest(PROTOCOL_MAJOR + 1, 0)), 0.0, 0.0)
    assert isinstance(replies[0], VersionAnswer) and replies[0].protocol_major == PROTOCOL_MAJOR
    assert command(fw, CommandCode.ENABLE).cmd_result == CommandResult.REFUSED_VERSION
    fw.handle(encode(VersionRequest()), 0.0, 0.0)
    st = command(fw, CommandCode.ENABLE)
    assert st.state == E and st.version_ok


def test_command_counter_counts_every_command_mod_16():
    fw = fw_in(D)
    counters = [command(fw, CommandCode.DISABLE).cmd_counter for _ in range(18)]
    assert counters == [(k + 1) % 16 for k in range(18)]


def test_watchdog_fed_only_by_voltage_commands():
    """ENABLED, 50 ms timeout: heartbeats, status requests and commands do not feed it."""
    fw = fw_in(E)
    t = 0.0
    for k in range(60):  # 60 ms of everything but voltage commands
        t = 0.001 * (k + 1)
        fw.handle(encode(Heartbeat(k)), t, t)
        fw.handle(encode(StatusRequest()), t, t)
        fw.handle(encode(WatchdogConfig(0.5)), t, t)  # refused while ENABLED, and no feed
        out = fw.tick(t, t)
        if fw.state == F:
            break
    assert fw.state == F and fw.faults == Fault.WATCHDOG
    assert 0.050 < t <= 0.052
    assert fw.trip_time == t and fw.trip_previous_check == pytest.approx(t - 0.001)  # the first check after
    assert fw.status().heartbeat_counter == k  # heartbeats are echoed, they just do not feed it
    assert any(isinstance(m, Status) and m.faults & Fault.WATCHDOG for m in out)  # STATUS at once


def test_voltage_commands_keep_the_watchdog_quiet():
    fw = fw_in(E)
    for k in range(1, 200):
        t = 0.001 * k
        _, acc = fw.handle(encode(VoltageCommand(k & 0xFF, (0.0, 0.0, 0.0, 0.0))), t, t)
        assert acc is not None
        fw.tick(t, t)
    assert fw.state == E and not fw.watchdog_tripped


@pytest.mark.parametrize("clock", ["wall", "plant"])
def test_watchdog_trips_on_either_clock(clock):
    """A dead controller stops plant time in lock-step (wall clock trips); commands lost on the
    way keep plant time running (plant clock trips)."""
    fw = fw_in(E)
    wall = plant = 0.0
    for _ in range(100):
        if clock == "wall":
            wall += 0.001
        else:
            plant += 0.001
        fw.tick(wall, plant)
    assert fw.state == F and fw.watchdog_tripped


def test_watchdog_latches_until_clear_fault_then_enable():
    fw = fw_in(E)
    fw.tick(1.0, 1.0)
    assert fw.state == F
    assert command(fw, CommandCode.ENABLE, 1.0).cmd_result == CommandResult.REFUSED_FAULT_LATCHED
    st = command(fw, CommandCode.CLEAR_FAULT, 1.0)
    assert st.state == D and st.faults == Fault.NONE
    assert command(fw, CommandCode.ENABLE, 1.0).state == E


def test_clear_fault_refused_while_a_cause_persists():
    fw = fw_in(E)
    fw.tick(1.0, 1.0)  # WATCHDOG
    fw.latch(Fault.ENCODER, "axis 2", 1.0)
    fw.active_causes = Fault.ENCODER
    st = command(fw, CommandCode.CLEAR_FAULT, 1.0)
    assert st.cmd_result == CommandResult.REFUSED_CAUSE_PERSISTS
    assert st.state == F and st.faults == Fault.ENCODER  # the persisting bit stays, WATCHDOG clears
    fw.active_causes = Fault.NONE
    assert command(fw, CommandCode.CLEAR_FAULT, 1.0).state == D


def test_stale_and_duplicate_voltage_commands_are_dropped_and_counted():
    fw = fw_in(E)
    seqs = [1, 2, 2, 3, 1, 4, 130, 5]  # duplicate, stale, 4, then 130 is 126 ahead: newer
    accepted = [fw.handle(encode(VoltageCommand(s, (1.0, 0, 0, 0))), 0.0, 0.0)[1] is not None for s in seqs]
    assert accepted == [True, True, False, True, False, True, True, False]
    st = fw.status()
    assert st.stale_cmd_count == 3 and st.last_voltage_seq == 130


def test_enable_and_disable_reset_the_sequence_tracker():
    fw = fw_in(E)
    fw.handle(encode(VoltageCommand(200, (0, 0, 0, 0))), 0.0, 0.0)
    assert fw.handle(encode(VoltageCommand(150, (0, 0, 0, 0))), 0.0, 0.0)[1] is None  # 50 behind 200
    command(fw, CommandCode.DISABLE)
    assert fw.handle(encode(VoltageCommand(150, (0, 0, 0, 0))), 0.0, 0.0)[1] is not None


def test_bad_command_frames_are_answered_refused_unknown():
    fw = fw_in(D)
    replies, _ = fw.handle(Frame(int(MsgId.DEVICE_CMD), bytes([9])), 0.0, 0.0)  # undefined command
    assert replies[0].cmd_result == CommandResult.REFUSED_UNKNOWN
    replies, _ = fw.handle(Frame(int(MsgId.DEVICE_CMD), b""), 0.0, 0.0)  # wrong length
    assert replies[0].cmd_result == CommandResult.REFUSED_UNKNOWN
    replies, _ = fw.handle(Frame(int(MsgId.WATCHDOG_CONFIG), (5000).to_bytes(2, "little")), 0.0, 0.0)  # 5 s
    assert replies[0].cmd_result == CommandResult.REFUSED_RANGE
    replies, _ = fw.handle(Frame(int(MsgId.VOLTAGE_CMD), bytes(3)), 0.0, 0.0)  # not a command: counted only
    assert replies == []
    replies, _ = fw.handle(Frame(0x7A3, b"\x01"), 0.0, 0.0)  # unknown id
    assert replies == []
    assert fw.status().rx_error_count == 5


def test_watchdog_config_applies_while_not_enabled():
    fw = fw_in(D)
    st = fw.handle(encode(WatchdogConfig(0.01)), 0.0, 0.0)[0][0]
    assert st.cmd_result == OK and fw.watchdog_timeout == pytest.approx(0.01)
    command(fw, CommandCode.ENABLE)
    fw.tick(0.0105, 0.0105)
    assert fw.state == F


def test_periodic_status_every_status_period():
    fw = FirmwareTwin(FirmwareTiming(status_period=0.1))
    times = [k * 0.01 for k in range(31)]
    sent = [t for t in times if any(isinstance(m, Status) for m in fw.tick(t, t))]
    assert sent == pytest.approx([0.0, 0.1, 0.2, 0.3], abs=0.011)
