"""The operator CLI against a live control socket: a Controller on the protocol-speaking firmware
double, run by the fixed-rate loop in a thread, served by the ControlServer. Checks the JSON
status contract, exit codes (0 ok, 1 refused, 2 bad command), one-line errors, and that a
command posted from the socket thread is applied by the loop."""

from __future__ import annotations

import json
import os
import threading

import pytest
from test_runtime_controller import Q0, FirmwareDouble, reading_of

from cpmctl.cli import main
from cpmctl.config.control import load_control
from cpmctl.config.runtime import LoopConfig, RuntimeSections, SafetyConfig
from cpmctl.ipc import request
from cpmctl.runtime.control_server import ControlServer
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.loop import FixedRateLoop

RATE = 200.0  # Hz: light on a shared machine; the logic is rate-independent


@pytest.fixture(scope="module")
def live(tmp_path_factory, repo):
    control = load_control(str(repo / "config" / "controller.yaml"))
    # No overrun fault on a shared machine: one stall of this thread would latch it for every
    # later test in the module (LOOP_OVERRUN itself is tested on a fake clock).
    # Following error and stall relaxed: the double's arm never moves, so any jog against it is a
    # stall (both are tested against the emulator in test_motion_faults.py).
    rt = RuntimeSections(loop=LoopConfig(rate_hz=RATE, spin_us=0.0, max_consecutive_misses=10**6),
                         safety=SafetyConfig(stall_time=10.0, following_error_min=1.0))
    fw = FirmwareDouble(reading_of(control.model, Q0))
    fw.open()
    ctl = Controller(control, rt, fw)
    ctl.handshake(sleep=lambda s: None)
    loop = FixedRateLoop(RATE, 0.0)
    ctl.timing = loop.timing
    path = str(tmp_path_factory.mktemp("sock") / "ctl.sock")
    # reply deadline 2 s, not the daemon's 0.5: on a loaded 2-core machine this test's loop thread
    # can be held off longer (the deadline itself is tested in tests/runtime/test_command_path.py)
    server = ControlServer(ctl, path, loop.stats, reply_timeout=2.0).start()
    lock = threading.Lock()  # the double's lists are read by the test thread

    def body(tm):
        with lock:
            fw.cycle += 1
            ctl.cycle(tm.deadline_ns * 1e-9)
        return True

    th = threading.Thread(target=loop.run, args=(body,), daemon=True)
    th.start()
    yield path, ctl, fw, lock
    loop.stop()
    th.join(2.0)
    server.close()
    fw.close()


def cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_status_json_has_the_contract_keys(live, capsys):
    path, *_ = live
    code, out, err = cli(capsys, "--socket", path, "status", "--json")
    assert code == 0 and err == ""
    s = json.loads(out)
    for key in ("mode", "faults", "transversal_error_mm", "speed_mm_s", "loop"):
        assert key in s
    for key in ("rate_hz", "period_error_us_p99", "exec_us_p99", "missed_cycles"):
        assert key in s["loop"]
    assert s["loop"]["rate_hz"] == RATE
    assert isinstance(s["faults"], list)


def test_the_socket_is_mode_0660(live):
    path, *_ = live
    assert os.stat(path).st_mode & 0o777 == 0o660


def test_hold_then_estop_through_the_cli(live, capsys):
    path, ctl, fw, lock = live
    code, out, _ = cli(capsys, "--socket", path, "hold")
    assert code == 0 and "HOLD" in out
    code, out, _ = cli(capsys, "--socket", path, "estop")
    assert code == 0 and "ESTOP" in out
    with lock:
        assert fw.commands()[-1].name == "DISABLE"
    code, _, err = cli(capsys, "--socket", path, "hold")  # latched (issue 10): only reset leaves it
    assert code == 1 and "in ESTOP (estop command at" in err and "reset first" in err
    code, out, _ = cli(capsys, "--socket", path, "reset")
    assert code == 0 and "DISABLED" in out


def test_a_bad_command_exits_2_with_one_line_naming_it(live, capsys):
    path, *_ = live
    code, out, err = cli(capsys, "--socket", path, "start", "--path", "nowhere")
    assert code == 2
    assert err.strip().count("\n") == 0 and "unknown path 'nowhere'" in err and "Traceback" not in err
    code, _, err = cli(capsys, "--socket", path, "jog", "--joint", "2", "--velocity", "5")
    assert code == 2 and "exceeds the limit 0.3 rad/s" in err


def test_usage_errors_exit_2(live, capsys):
    path, *_ = live
    with pytest.raises(SystemExit) as e:
        main(["--socket", path, "jog", "--joint", "2"])
    assert e.value.code == 2
    capsys.readouterr()


def test_a_refused_command_exits_1(live, capsys):
    path, *_ = live
    code, _, err = cli(capsys, "--socket", path, "reset")  # DISABLED after the estop's reset above
    assert code == 1 and "nothing to reset (mode DISABLED)" in err


def test_no_daemon_is_one_line_and_exit_1(tmp_path, capsys):
    code, _, err = cli(capsys, "--socket", str(tmp_path / "none.sock"), "status")
    assert code == 1 and "no such socket" in err and "Traceback" not in err


def test_raw_requests_are_validated_by_the_socket(live):
    path, *_ = live
    r = request(path, {"cmd": "status", "verbose": True})
    assert r["ok"] is False and "unknown field 'verbose'" in r["error"]
    r = request(path, {"cmd": "jog", "axis": "q", "velocity": 0.01})
    assert r["ok"] is False and r["kind"] == "invalid" and "'axis' must be one of x, y, z" in r["error"]


def test_jog_for_renews_the_lease_then_holds(live, capsys):
    path, ctl, fw, lock = live
    code, _, err = cli(capsys, "--socket", path, "jog", "--joint", "4", "--velocity", "0.1", "--for", "0.6")
    assert code == 0, err
    with lock:
        transitions = [t.as_dict() for t in ctl.modes.history]
    assert transitions[-1]["to"] == "HOLD" and transitions[-1]["reason"] == "jog stop"  # ended by the CLI
    first = [t for t in transitions if t["to"] == "JOG"][-1]
    while True:  # a renewal that came too late on a loaded machine lapses, the next one restarts the jog
        i = transitions.index(first)
        if i >= 2 and transitions[i - 1]["reason"].startswith("jog lease lapsed"):
            first = transitions[i - 2]
        else:
            break
    assert transitions[-1]["time"] - first["time"] > 0.5  # the 0.6 s jog, kept alive by renewals


def test_a_reader_that_goes_away_ends_the_cli_quietly(repo):
    """``cpmctl ... | head``: the CLI's stdout closes under it; no traceback, no error line."""
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "cpmctl", "config", "check", str(repo / "config" / "controller.yaml")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # before it writes
    err = p.stderr.read().decode()
    assert p.wait(60) == 1 and err == "", err
