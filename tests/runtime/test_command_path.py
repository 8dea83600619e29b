"""Issue 11, the command path in lock-step (items 5, 8 and the command-path watchdog): a command is
carried out and acknowledged, or never carried out; an oversized number is a typed error; the
systemd watchdog is fed only while the socket thread turns, and a dead command path ends in a
controlled stop. Each test names what it reproduces; each failed on the code before the fix."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from test_runtime_controller import Q0, FirmwareDouble, make, reading_of, run

from cpmctl.config.runtime import RuntimeSections, SafetyConfig
from cpmctl.runtime import sdnotify
from cpmctl.runtime.controller import Controller, _Pending
from cpmctl.runtime.daemon import Daemon
from cpmctl.runtime.loop import LoopTiming
from cpmctl.runtime.modes import Mode
from firmware_protocol import CommandCode
from firmware_protocol.messages import VoltageCommand


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def test_item5_a_command_reported_as_not_carried_out_never_runs(control):
    """Reproduces item 5: post() replied 'did not answer within 1 s' but left the command queued,
    and the loop applied it when it ran again (the reply said refused, then the mode went to PATH)."""
    ctl, fw = make(control)
    cmd = ctl.parser.parse({"cmd": "start", "path": "paper-fig4", "controller": "robust"})
    reply = ctl.post(cmd, timeout=0.05)  # no cycle runs: the loop never takes it
    assert reply["ok"] is False and reply["kind"] == "expired" and "not carried out" in reply["error"]
    run(ctl, fw, 20)
    assert ctl.modes.mode == Mode.DISABLED  # before: PATH


def test_item5_the_loop_drops_a_command_past_its_deadline_and_says_so(control):
    """A command the loop reaches after its deadline (the waiter has not withdrawn it yet) is dropped
    by the loop itself, with a reply naming how late it was."""
    ctl, fw = make(control)
    p = _Pending(ctl.parser.parse({"cmd": "hold"}), deadline=time.monotonic() - 0.2)
    ctl.inbox.put(p)
    run(ctl, fw, 2)
    assert p.event.is_set() and p.reply["kind"] == "expired" and "after its deadline" in p.reply["error"]
    assert ctl.modes.mode == Mode.DISABLED


def test_item5_a_command_taken_in_time_is_carried_out_and_acknowledged(control):
    ctl, fw = make(control)
    replies = []
    th = threading.Thread(target=lambda: replies.append(ctl.post(ctl.parser.parse({"cmd": "hold"}), 5.0)))
    th.start()
    deadline = time.monotonic() + 5.0
    while th.is_alive() and time.monotonic() < deadline:
        run(ctl, fw, 1)
        time.sleep(0.001)
    th.join(5.0)
    assert replies == [{"ok": True, "mode": "HOLD"}] and ctl.modes.mode == Mode.HOLD


def test_item8_speed_10_to_the_400_is_a_typed_error(control):
    """Reproduces item 8: '"speed": 10**400' answered 'internal error: OverflowError' (math.isfinite
    of an int beyond float range raises). Same for a jog velocity and trajectory_start."""
    ctl, _ = make(control)
    r = ctl.request({"cmd": "start", "path": "paper-fig4", "speed": 10**400})
    assert r["ok"] is False and r["kind"] == "invalid"
    assert r["error"].startswith("start: 'speed' must be a finite number in m/s, got 1000000000")
    assert "(401 characters)" in r["error"]  # the value is cut, not echoed in full
    r = ctl.request({"cmd": "jog", "joint": 1, "velocity": -(10**400)})
    assert r["kind"] == "invalid" and "'velocity' must be a finite number" in r["error"]
    r = ctl.request({"cmd": "start", "controller": "pid", "trajectory_start": 10**400})
    assert r["kind"] == "invalid" and "'trajectory_start' must be a finite arc position" in r["error"]


# --- the command-path watchdog ----------------------------------------------------------------------
class FakeNotifier:
    enabled = True

    def __init__(self):
        self.pings = 0
        self.lines = []

    def watchdog(self):
        self.pings += 1
        return True

    def status(self, line):
        self.lines.append(line)

    def stopping(self, line):
        self.lines.append(line)


class FakeServer:
    heartbeat_timeout = 1.0

    def __init__(self):
        self.ok = True

    def alive(self, now):
        return self.ok


class FakeLoop:
    period = 1e-3
    spin_ns = 950_000  # the shipped loop.spin_us


def lockstep_daemon(control):
    """A Daemon whose loop body runs in lock-step on the firmware double (no process, no socket)."""
    fw = FirmwareDouble(reading_of(control.model, Q0))
    fw.open()
    # stall and following error relaxed: the double's arm never moves, so driving it is a stall by
    # construction (tests/runtime/test_motion_faults.py tests those checks)
    rt = RuntimeSections(safety=SafetyConfig(stall_time=30.0, following_error_min=10.0))
    ctl = Controller(control, rt, fw)
    ctl.handshake(sleep=lambda s: None)
    d = Daemon("unused.yaml")
    d.ctl, d.rt, d.loop, d.server = ctl, rt, FakeLoop(), FakeServer()
    d._idle_spin_ns = int(rt.loop.idle_spin_us * 1e3)  # what Daemon's set-up derives from the config
    d.notifier = FakeNotifier()
    d.pinger = sdnotify.WatchdogPinger(d.notifier, 0.4)  # a ping due every 0.2 s
    return d, fw


def body_cycles(d, fw, tm, n):
    for _ in range(n):
        fw.cycle += 1
        tm.deadline_ns += 1_000_000
        if not d._body(tm):
            return False
    return True


def test_watchdog_is_fed_only_while_the_command_path_lives_and_its_death_stops_the_arm(control):
    """Reproduces the command-path half of item 1: after the socket thread died the systemd
    watchdog was still fed and the arm kept following the path. Now WATCHDOG=1 stops with the
    heartbeat, the daemon makes a controlled stop (PATH -> STOPPING -> HOLD), then 0 V + DISABLE,
    and the loop ends with exit code 1."""
    d, fw = lockstep_daemon(control)
    tm = LoopTiming()
    assert d.ctl.request({"cmd": "start", "path": "paper-fig4", "controller": "robust"})["ok"]
    assert body_cycles(d, fw, tm, 500)
    assert d.ctl.modes.mode == Mode.PATH and d.notifier.pings >= 2
    pings = d.notifier.pings
    d.server.ok = False  # the socket thread stopped turning
    assert body_cycles(d, fw, tm, 1)
    assert d.ctl.modes.mode == Mode.STOPPING  # the existing controlled stop, not a cut to 0 V
    finished = not body_cycles(d, fw, tm, 6000)
    assert finished and d.exit_code == 1 and d.notifier.pings == pings  # never fed again
    modes = [t.new for t in d.ctl.modes.history]
    assert modes[-3:] == [Mode.STOPPING, Mode.HOLD, Mode.DISABLED]
    assert CommandCode.DISABLE in fw.commands()
    last = [m for _, m in fw.sent if isinstance(m, VoltageCommand)][-1]
    np.testing.assert_array_equal(last.u, [0.0, 0.0, 0.0, 0.0])
    assert d.pinger.withheld >= 1


def test_a_live_command_path_keeps_the_watchdog_fed(control):
    d, fw = lockstep_daemon(control)
    tm = LoopTiming()
    assert body_cycles(d, fw, tm, 1000)
    assert d.notifier.pings >= 4 and d.pinger.withheld == 0 and d.exit_code == 0
