"""`cpmctl emulator` as a separate process: the watchdog when the controller process is killed
mid-motion, python-can's own slcan interface across processes with run-time fault injection
through the status socket, `cpmctl --socket PATH status --json`, clean exit on SIGTERM, and
one-line errors (exit 2) for bad scenario files and link paths."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from cpmctl.ipc import JsonLineClient, request
from cpmctl.transport import CanLink, LinkBusError
from firmware_protocol import (
    CommandCode,
    CountingDecoder,
    CycleAssembler,
    DeviceCommand,
    DeviceState,
    EncoderA,
    EncoderB,
    Status,
    VersionAnswer,
    VersionRequest,
    VoltageCommand,
    WatchdogConfig,
    encode,
)

pytestmark = pytest.mark.slow
PY = sys.executable

# The controller side, as its own process: enable, then VOLTAGE_CMDs at 1 kHz (absolute deadlines).
CONTROLLER = r"""
import sys, time
from cpmctl.transport import SerialLink
from firmware_protocol import (CommandCode, CountingDecoder, DeviceCommand, DeviceState, Status,
                               VersionRequest, VoltageCommand, WatchdogConfig, encode)
link = SerialLink(sys.argv[1]).open()
dec = CountingDecoder()
link.send(encode(VersionRequest()))
# 200 ms, not the 50 ms default: this child must not trip it by being descheduled on a loaded
# 2-core machine before the test kills it; the semantics checked below are the same.
link.send(encode(WatchdogConfig(0.2)))
link.send(encode(DeviceCommand(CommandCode.ENABLE)))
seq, t, said = 0, time.monotonic(), False
while True:
    link.send(encode(VoltageCommand(seq, (0.0, 6.0, -4.0, 2.0))))
    seq = (seq + 1) & 0xFF
    while (f := link.recv(0.0)) is not None:
        m = dec.decode(f)
        if isinstance(m, Status) and m.state == DeviceState.ENABLED and not said:
            print("enabled", flush=True)
            said = True
    t += 0.001
    time.sleep(max(0.0, t - time.monotonic()))
"""


def start_emulator(tmp_path, repo, *args, config="emulator.yaml"):
    link, sock = tmp_path / "tty", tmp_path / "emu.sock"
    cmd = [PY, "-m", "cpmctl", "emulator", "--config", str(repo / "config" / config), "--link", str(link),
           "--socket", str(sock), *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120.0  # a cold numba cache compiles the plant first
    while not (sock.exists() and link.is_symlink()):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"emulator did not start: rc={proc.returncode} stderr={err!r}")
        time.sleep(0.05)
    return proc, link, sock


def stop_emulator(proc) -> tuple[int, str, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=10)
    return proc.returncode, out, err


def test_watchdog_when_the_controller_is_killed_mid_motion(tmp_path, repo):
    emu, link, sock = start_emulator(tmp_path, repo, "--transport", "serial", "--clock", "realtime")
    ctl = subprocess.Popen([PY, "-c", CONTROLLER, str(link)], stdout=subprocess.PIPE, text=True)
    try:
        assert ctl.stdout.readline().strip() == "enabled"
        with JsonLineClient(str(sock)) as client:
            deadline = time.monotonic() + 10.0
            st = client.request({"cmd": "status"})
            while not (st["state"] == "ENABLED" and st["applied_voltage_V"] == [0.0, 6.0, -4.0, 2.0]):
                assert time.monotonic() < deadline, st
                time.sleep(0.01)
                st = client.request({"cmd": "status"})
            time.sleep(0.2)  # mid-motion
            st = client.request({"cmd": "status"})
            assert abs(st["qd"][1]) > 1e-3 and not st["watchdog_tripped"]
            os.kill(ctl.pid, signal.SIGKILL)
            t_kill = time.monotonic()
            # Status queries alone, as fast as we can send them, must not keep it alive.
            feeds = []  # last_feed_s of every reply after the kill
            while not st["watchdog_tripped"]:
                assert time.monotonic() - t_kill < 5.0, st
                st = client.request({"cmd": "status"})
                feeds.append(st["watchdog"]["last_feed_s"])
        wd = st["watchdog"]
        timeout = wd["timeout_s"]
        assert st["state"] == "FAULT" and [f["code"] for f in st["faults"]] == ["WATCHDOG"]
        assert st["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0]
        # The status queries kept coming, far closer together than the timeout, and it still
        # tripped: they do not feed it (the firmware unit tests show the same without a clock).
        # It trips at its first watchdog check after the deadline: the check before the trip still
        # saw a fresh feed. (How late that check comes is the OS's scheduling of the emulator on a
        # shared machine, not the firmware's logic, so no wall-clock bound is asserted here.)
        assert wd["tripped_after_feed_s"] > timeout, wd
        assert wd["check_before_trip_s"] - wd["last_feed_s"] <= timeout, wd
        assert wd["tripped_at_s"] > wd["check_before_trip_s"], wd
        # queries answered while it ran on towards the trip did not move its last feed
        assert feeds.count(wd["last_feed_s"]) >= 2, feeds
    finally:
        ctl.kill()
        ctl.wait()
        rc, out, err = stop_emulator(emu)
    assert rc == 0 and out == ""
    assert not link.exists() and not link.is_symlink() and not sock.exists()
    print(f"watchdog tripped {wd['tripped_after_feed_s'] * 1e3:.2f} ms after the last command, "
          f"{(wd['tripped_at_s'] - wd['check_before_trip_s']) * 1e3:.2f} ms after the previous check",
          file=sys.stderr)


def _enabled_pair(tmp_path, repo):
    """A real-time emulator and the CONTROLLER child, ENABLED and commanding its voltage."""
    emu, link, sock = start_emulator(tmp_path, repo, "--transport", "serial", "--clock", "realtime")
    ctl = subprocess.Popen([PY, "-c", CONTROLLER, str(link)], stdout=subprocess.PIPE, text=True)
    assert ctl.stdout.readline().strip() == "enabled"
    deadline = time.monotonic() + 10.0
    st = request(str(sock), {"cmd": "status"})
    while not (st["state"] == "ENABLED" and st["applied_voltage_V"] == [0.0, 6.0, -4.0, 2.0]):
        assert time.monotonic() < deadline, st
        time.sleep(0.01)
        st = request(str(sock), {"cmd": "status"})
    return emu, ctl, sock


def test_sigstop_of_the_controller_alone_past_the_watchdog_trips_it(tmp_path, repo):
    """The controller process stopped for 0.6 s (its watchdog is 0.2 s) while the emulator runs:
    the emulated firmware saw no command and trips, as the robot's would."""
    emu, ctl, sock = _enabled_pair(tmp_path, repo)
    try:
        os.kill(ctl.pid, signal.SIGSTOP)
        time.sleep(0.6)
        st = request(str(sock), {"cmd": "status"})
        os.kill(ctl.pid, signal.SIGCONT)
        assert st["watchdog_tripped"] and st["state"] == "FAULT", st["watchdog"]
        assert st["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0]
        assert st["watchdog"]["tripped_after_feed_s"] > st["watchdog"]["timeout_s"]
    finally:
        ctl.kill()
        ctl.wait()
        stop_emulator(emu)


def test_sigstop_of_the_emulator_alone_does_not_trip_it(tmp_path, repo):
    """The emulator process stopped for 0.6 s (watchdog 0.2 s) while the controller kept sending:
    the firmware clock leaves the gap out, the queued commands are paced and feed the watchdog,
    no trip; its status counts the gap."""
    emu, ctl, sock = _enabled_pair(tmp_path, repo)
    try:
        before = request(str(sock), {"cmd": "status"})
        os.kill(emu.pid, signal.SIGSTOP)
        time.sleep(0.6)
        os.kill(emu.pid, signal.SIGCONT)
        time.sleep(0.3)
        st = request(str(sock), {"cmd": "status"})
        assert st["state"] == "ENABLED" and not st["watchdog_tripped"], (st["faults"], st["watchdog"])
        gaps = st["host_gaps"]
        assert gaps["count"] >= 1 and gaps["longest_s"] >= 0.55, gaps
        # the commands queued meanwhile were paced (the pty holds about 100 of them; then the
        # controller's own write blocks until the emulator reads again)
        assert gaps["credited_periods"] >= 50, gaps
        assert st["counters"]["paced_commands"] > before["counters"]["paced_commands"]
        print(f"emulator SIGSTOP 0.6 s: host_gaps {gaps}", file=sys.stderr)
    finally:
        ctl.kill()
        ctl.wait()
        stop_emulator(emu)


class SlcanHost:
    def __init__(self, path):
        self.link = CanLink("slcan", str(path), sleep_after_open=0).open()
        self.dec, self.asm = CountingDecoder(), CycleAssembler()
        self.statuses, self.bus_errors, self.seq = [], [], 0

    def _next(self, timeout):
        try:
            return self.link.recv(timeout)
        except LinkBusError as err:
            self.bus_errors.append(err.kind)
            return None

    def _malformed(self):
        return self.link.counters.get("rx_malformed", 0)

    def drain(self, wait=5.0):
        """This cycle's two encoder frames: until both arrived (a complete cycle), or the ones
        missing are lines python-can could not parse (an injected corruption), or ``wait``. By
        count, not by silence: a descheduled process must not turn into a lost cycle."""
        fresh = None
        seen, malformed0 = 0, self._malformed()
        deadline = time.monotonic() + wait
        while fresh is None and seen + self._malformed() - malformed0 < 2 and time.monotonic() < deadline:
            m = self.dec.decode(f) if (f := self._next(0.02)) is not None else None
            if isinstance(m, (EncoderA, EncoderB)):
                seen += 1
                fresh = self.asm.feed(m) or fresh
            elif isinstance(m, Status):
                self.statuses.append(m)
        return fresh

    def await_message(self, pred, wait=5.0):
        """The first message for which ``pred`` is true (STATUS messages are kept), or None."""
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            m = self.dec.decode(f) if (f := self._next(0.02)) is not None else None
            if isinstance(m, Status):
                self.statuses.append(m)
            if m is not None and pred(m):
                return m
        return None

    def cycle(self, u=(0.0, 0.0, 0.0, 0.0)):
        self.link.send(encode(VoltageCommand(self.seq, u)))
        self.seq = (self.seq + 1) & 0xFF
        return self.drain()


def test_slcan_across_processes_with_faults_injected_through_the_socket(tmp_path, repo):
    emu, link, sock = start_emulator(tmp_path, repo, "--transport", "slcan", "--clock", "lockstep",
                                     config="emulator-nominal.yaml")
    host = None
    try:
        host = SlcanHost(link)
        host.link.send(encode(VersionRequest()))
        assert host.await_message(lambda m: isinstance(m, VersionAnswer)) is not None
        # 1 s, not the 50 ms default: the watchdog runs on the wall clock even in lock-step, and
        # this host (python-can's slcan) must not trip it by being descheduled on a loaded machine.
        host.link.send(encode(WatchdogConfig(1.0)))
        host.link.send(encode(DeviceCommand(CommandCode.ENABLE)))  # the watchdog runs from here:
        for _ in range(20):  # cycle at once
            cyc = host.cycle((0.0, 3.0, 0.0, 0.0))
            assert cyc is not None and cyc.state == DeviceState.ENABLED
        reply = request(str(sock), {"cmd": "inject", "kind": "corrupt", "count": 2})
        assert reply["ok"] and reply["injection"]["kind"] == "corrupt"
        for _ in range(3):
            host.cycle()
        assert host.link.counters.get("rx_malformed") == 2  # python-can could not parse 2 lines
        assert host.asm.counters["incomplete"] + host.asm.counters["lost"] >= 1
        host.link.send(encode(DeviceCommand(CommandCode.DISABLE)))  # before we stop cycling
        assert host.await_message(lambda m: isinstance(m, Status) and m.state == DeviceState.DISABLED)
        bad = request(str(sock), {"cmd": "inject", "kind": "teleport"})
        assert not bad["ok"] and "kind" in bad["error"] and "teleport" in bad["error"]
        out = subprocess.run([PY, "-m", "cpmctl", "--socket", str(sock), "status", "--json"],
                             capture_output=True, text=True, timeout=30)
        assert out.returncode == 0, out.stderr
        st = json.loads(out.stdout)
        assert st["state"] == "DISABLED" and st["cycles"] == 23 and len(st["q"]) == 4
        assert not st["watchdog_tripped"]
        assert st["counters"]["fault_corrupted_out"] == 2
        assert st["transport"]["kind"] == "slcan"
    finally:
        if host is not None:
            host.link.close()
        rc, out, err = stop_emulator(emu)
    assert rc == 0 and out == "" and "ready" in err
    assert not link.is_symlink() and not sock.exists()


def run_cli(*args):
    return subprocess.run([PY, "-m", "cpmctl", "emulator", *args], capture_output=True, text=True, timeout=120)


def test_bad_scenario_file_is_one_line_exit_2(tmp_path, repo):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"plant:\n  model: {repo / 'config' / 'cpm.yaml'}\n  initial_q: [0, 0.6, -1.6, 1.0]\n"
                   "  link_mass_scale: -1\n")
    r = run_cli("--config", str(bad), "--link", str(tmp_path / "tty"))
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "plant.link_mass_scale" in lines[0] and "must be > 0" in lines[0]


@pytest.mark.parametrize("case", ["no directory", "a regular file", "a live symlink"])
def test_bad_link_path_is_one_line_exit_2(tmp_path, repo, case):
    if case == "no directory":
        path = tmp_path / "missing" / "tty"
    elif case == "a regular file":
        path = tmp_path / "tty"
        path.write_text("")
    else:
        path = tmp_path / "tty"
        os.symlink(tmp_path, path)  # points at something that exists
    r = run_cli("--config", str(repo / "config" / "emulator-nominal.yaml"), "--link", str(path))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0]
    if case != "no directory":
        assert path.exists()  # left alone


def test_a_stale_symlink_is_replaced(tmp_path, repo):
    os.symlink(tmp_path / "gone", tmp_path / "tty")
    emu, link, sock = start_emulator(tmp_path, repo, "--transport", "serial", config="emulator-nominal.yaml")
    try:
        assert os.readlink(link).startswith("/dev/")
    finally:
        rc, _, _ = stop_emulator(emu)
    assert rc == 0 and not link.is_symlink()
