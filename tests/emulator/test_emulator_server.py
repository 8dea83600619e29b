"""The emulator server in this process, on a python-can virtual bus channel: the loop thread, the
status socket's status / inject / clear_injections commands, and a clean close."""

from __future__ import annotations

import threading
import time

import pytest
from test_emulator_lockstep import Host

from cpmctl.config.emulator import load_emulator
from cpmctl.emulator.server import EmulatorServer
from cpmctl.errors import CommandError
from cpmctl.ipc import request
from cpmctl.transport import CanLink
from firmware_protocol import DeviceState, Fault, VoltageCommand


def wait_cycle(host, u=(0.0, 0.0, 0.0, 0.0), timeout=2.0):
    host.send(VoltageCommand(host.seq, u))
    host.seq = (host.seq + 1) & 0xFF
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        cyc = host.drain()
        if cyc is not None:
            return cyc
        time.sleep(0.0005)
    return None


@pytest.mark.parametrize("busy_poll", [False, True], ids=["sleeps", "busy-polls"])
def test_server_on_a_virtual_bus(tmp_path, repo, busy_poll):
    cfg = load_emulator(str(repo / "config" / "emulator-nominal.yaml"))
    channel = f"emu-server-{id(tmp_path)}"
    sock = str(tmp_path / "emu.sock")
    server = EmulatorServer(cfg, "virtual", channel, sock, "lockstep", busy_poll=busy_poll).start()
    stop = threading.Event()
    loop = threading.Thread(target=server.serve, args=(stop,), daemon=True)
    loop.start()
    host = Host(CanLink("virtual", channel).open())
    try:
        # a 1 s watchdog: in lock-step it still runs on the wall clock, and this process may be
        # descheduled for tens of ms on a loaded machine (the watchdog is tested without a clock)
        host.start(watchdog=1.0)
        deadline = time.monotonic() + 2.0
        while not host.statuses and time.monotonic() < deadline:
            host.drain()
            time.sleep(0.001)
        for _ in range(10):
            cyc = wait_cycle(host, (0.0, 4.0, 0.0, 0.0))
            assert cyc is not None and cyc.state == DeviceState.ENABLED
        st = request(sock, {"cmd": "status"})
        assert st["ok"] and st["cycles"] == 10 and st["transport"]["kind"] == "virtual"
        assert st["applied_voltage_V"] == [0.0, 4.0, 0.0, 0.0]
        reply = request(sock, {"cmd": "inject", "kind": "bus_off", "count": 5})
        assert reply["ok"] and reply["injection"]["kind"] == "bus_off"
        for _ in range(5):
            assert wait_cycle(host, timeout=0.02) is None
        assert host.bus_errors == ["bus_off"]
        cyc = wait_cycle(host)
        assert cyc.state == DeviceState.FAULT and host.statuses[-1].faults & Fault.BUS
        assert request(sock, {"cmd": "clear_injections"})["ok"]
        assert not request(sock, {"cmd": "teleport"})["ok"]
    finally:
        stop.set()
        loop.join(2.0)
        host.link.close()
        server.close()
    assert not loop.is_alive()
    assert not (tmp_path / "emu.sock").exists()


def test_bad_transport_and_clock_are_command_errors(repo):
    cfg = load_emulator(str(repo / "config" / "emulator-nominal.yaml"))
    with pytest.raises(CommandError, match="--transport must be one of serial, slcan, virtual"):
        EmulatorServer(cfg, "carrier-pigeon", "x")
    with pytest.raises(CommandError, match="--clock must be one of"):
        EmulatorServer(cfg, "serial", "x", clock="sundial")


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_the_status_socket_paces_a_per_cycle_reader_only_in_real_time(tmp_path, repo, clock):
    """In lock-step the experiment runner reads the plant's truth once per control cycle, as fast as
    the simulation runs: the socket must not pace it (its operator-facing bounds, 100 requests/s per
    client and a 2 % CPU share, made a 2.5 s serial experiment take 60 s). Under the real-time clock
    the same burst is still paced."""
    from cpmctl.ipc import JsonLineClient

    cfg = load_emulator(str(repo / "config" / "emulator-nominal.yaml"))
    sock = str(tmp_path / "emu.sock")
    server = EmulatorServer(cfg, "virtual", f"emu-pace-{clock}-{id(tmp_path)}", sock, clock).start()
    try:
        client = JsonLineClient(sock)
        try:
            for _ in range(150):  # more than the 50-request burst of a paced client
                assert client.request({"cmd": "status"})["ok"]
        finally:
            client.close()
        c = server._ipc.counters
    finally:
        server.close()
    if clock == "lockstep":
        assert c["rate_paused"] == 0 and c["throttled_turns"] == 0, c
    else:
        assert c["rate_paused"] + c["throttled_turns"] > 0, c
