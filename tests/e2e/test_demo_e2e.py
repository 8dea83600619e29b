"""`cpmctl demo` live: the real emulator and daemon as its children, real time, over a pty.

Each test checks what the demo promises at its end by the children's own PIDs (reported in the
``--json`` summary and on stderr): no process left, the temporary directory gone (or, after a
fault, kept with the dump only), the plant at 0 V as the emulator itself reports it.

Most runs use a copy of the shipped configs with e2e_helpers.daemon_config's limits for a shared
machine (why: this loaded 2-core VM stalls the loop for milliseconds, a fault at 0 V by design,
and the stop -> HOLD -> disable path would never run); test_shipped_configs_... runs what ships.
"""

from __future__ import annotations

import contextlib
import json
import os
import pty
import re
import select
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from e2e_helpers import CONFIG, PY, REPO, daemon_config, sigint_default

from cpmctl.cli.children import pid_running

pytestmark = pytest.mark.slow

TIMEOUT = 420.0  # s: a cold numba cache on a loaded 2-core machine
SYSTEMD = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")


def _relaxed_checkout(tmp: Path) -> Path:
    """A working directory whose config/ is the shipped one, controller.yaml relaxed (see above)."""
    (tmp / "config").mkdir()
    daemon_config(tmp, name="config/controller")
    for name in ("emulator.yaml", "cpm.yaml"):
        shutil.copy(CONFIG / name, tmp / "config" / name)
    return tmp


def _env(tmp: Path) -> dict:
    (tmp / "tmpdir").mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k not in SYSTEMD}
    env["TMPDIR"] = str(tmp / "tmpdir")  # the demo's mkdtemp lands here, unique to this test
    return env


def _summary(text: str) -> dict:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("{")]
    assert lines, f"no JSON summary in:\n{text[-3000:]}"
    return json.loads(lines[-1])


def _assert_nothing_left(summary: dict, removed: bool = True) -> None:
    pids = [c["pid"] for c in summary["children"].values()]
    assert len(pids) >= 2, summary
    assert not [p for p in pids if pid_running(p)], summary
    assert summary["children_left"] == []
    if removed:
        assert summary["tmpdir_removed"] and not os.path.exists(summary["tmpdir"]), summary


def _assert_clean_stop(summary: dict, code: int, signal_name: str | None) -> None:
    assert code == 0, summary
    assert summary["fault"] is None
    if signal_name:
        assert summary["reason"] == signal_name and summary["signals"][0] == signal_name
    assert summary["last_status"]["mode"] == "DISABLED"
    assert summary["plant_at_end"]["state"] == "DISABLED"
    assert summary["plant_at_end"]["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0]
    assert all(c["exit"] == "exit status 0" for c in summary["children"].values()), summary
    _assert_nothing_left(summary)


ON_PATH_3S = re.compile(r", ([3-9]|\d\d+)(?: of [\d.]+)? s \(Ctrl-C stops\)")  # the header: 3 s or more on the path


def test_ctrl_c_on_a_terminal_stops_on_the_path_disables_and_cleans_up(tmp_path):
    cwd, env = _relaxed_checkout(tmp_path), _env(tmp_path)
    pid, fd = pty.fork()
    if pid == 0:  # the child: the demo on a terminal of its own
        try:
            os.chdir(cwd)
            sigint_default()
            os.execve(PY, [PY, "-m", "cpmctl", "demo", "--json"], env)
        finally:
            os._exit(127)
    out = b""
    sent = False
    deadline = time.monotonic() + TIMEOUT
    try:
        while time.monotonic() < deadline:
            r, _, _ = select.select([fd], [], [], 0.5)
            if r:
                try:
                    chunk = os.read(fd, 65536)
                except OSError:  # EIO: the terminal's last writer has gone
                    break
                if not chunk:
                    break
                out += chunk
            text = out.decode(errors="replace")
            if not sent and "mode               PATH" in text and ON_PATH_3S.search(text):
                os.write(fd, b"\x03")  # Ctrl-C, as typed: the terminal sends SIGINT to its foreground group
                sent = True
        status = _wait_exit(pid, 120.0)
    finally:
        with contextlib.suppress(ProcessLookupError, ChildProcessError):
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        os.close(fd)
    text = out.decode(errors="replace")
    assert sent, text[-3000:]
    assert "\x1b[2K" in text and re.search(r"\x1b\[\d+F", text), "the view is redrawn in place on a terminal"
    _assert_clean_stop(_summary(text), os.waitstatus_to_exitcode(status), "SIGINT")


def _wait_exit(pid: int, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        time.sleep(0.2)
    raise AssertionError(f"the demo (pid {pid}) did not exit within {timeout:g} s")


@contextlib.contextmanager
def _demo(cwd: Path, env: dict, *args: str, err_path: Path):
    """``cpmctl demo --json ARGS`` as a child (stderr to err_path); killed and reaped at the end
    if it is still running, whatever the test did."""
    with open(err_path, "w") as err:  # the child keeps its own copy
        p = subprocess.Popen([PY, "-m", "cpmctl", "demo", "--json", *args], cwd=cwd, env=env,
                             stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=err, text=True,
                             preexec_fn=sigint_default)
    try:
        yield p
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def _wait_text(path: Path, pred, p: subprocess.Popen, what: str) -> str:
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        text = path.read_text(errors="replace")
        if pred(text):
            return text
        if p.poll() is not None:
            break
        time.sleep(0.2)
    raise AssertionError(f"no {what} (demo exit {p.poll()}):\n{path.read_text(errors='replace')[-3000:]}")


@pytest.mark.parametrize("transport, controller", [("serial", "state-feedback"), ("slcan", "robust")])
def test_sigint_without_a_terminal_prints_lines_and_cleans_up(tmp_path, transport, controller):
    cwd, env = _relaxed_checkout(tmp_path), _env(tmp_path)
    err = tmp_path / "demo.err"
    with _demo(cwd, env, "--controller", controller, "--transport", transport, err_path=err) as p:
        _wait_text(err, lambda t: re.search(r"^t=([3-9]|\d\d+)s mode=PATH", t, re.M), p, "3 s on the path")
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=120)
    text = err.read_text()
    assert "\x1b" not in text  # a log, not a terminal: plain lines
    assert f"following paper-fig3 with {controller}" in text and f"daemon ready ({transport})" in text
    summary = _summary(out)
    _assert_clean_stop(summary, p.returncode, "SIGINT")
    assert summary["controller"] == controller and summary["transport"] == transport
    assert f"started the daemon, pid {summary['children']['daemon']['pid']}" in text


def test_a_killed_daemon_is_named_and_nothing_is_left(tmp_path):
    cwd, env = _relaxed_checkout(tmp_path), _env(tmp_path)
    err = tmp_path / "demo.err"
    with _demo(cwd, env, err_path=err) as p:
        text = _wait_text(err, lambda t: "following paper-fig3" in t, p, "path start")
        daemon_pid = int(re.search(r"started the daemon, pid (\d+)", text).group(1))
        os.kill(daemon_pid, signal.SIGKILL)
        out, _ = p.communicate(timeout=120)
    text = err.read_text()
    assert p.returncode == 1, text
    assert f"the daemon (pid {daemon_pid}) exited unexpectedly: killed by SIGKILL" in text
    assert "Traceback" not in text
    summary = _summary(out)
    assert summary["reason"] == "child exited" and summary["children"]["daemon"]["pid"] == daemon_pid
    _assert_nothing_left(summary)


def test_shipped_configs_run_to_the_duration_or_report_a_fault_with_its_dump(tmp_path):
    """What ships, from the checkout: on an idle machine this ends at --duration with exit 0; on
    a loaded one the daemon may fault (host stalls); then the fault and its dump must be shown."""
    env = _env(tmp_path)
    err = tmp_path / "demo.err"
    with _demo(REPO, env, "--duration", "4", err_path=err) as p:
        out, _ = p.communicate(timeout=TIMEOUT)
    text = err.read_text()
    summary = _summary(out)
    assert summary["reason"] in ("duration", "fault"), text
    if summary["reason"] == "duration":
        _assert_clean_stop(summary, p.returncode, None)
        return
    assert p.returncode == 1
    codes = [f["code"] for f in summary["fault"]["faults"]]
    assert codes and f"FAULT: {codes[0]}" in text
    dump = summary["flight_dump"]
    assert dump and f"flight-recorder dump: {dump}" in text
    assert summary["kept"] == summary["tmpdir"] and Path(dump).is_file() and dump.startswith(summary["kept"])
    left = sorted(e.name for e in Path(summary["kept"]).iterdir())
    assert set(left) <= {"state", "daemon.log", "emulator.log"}, left  # no pty link, socket or notify left
    assert summary["plant_at_end"]["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0]
    _assert_nothing_left(summary, removed=False)
    shutil.rmtree(summary["kept"])


def test_a_killed_demo_still_ends_its_children_through_the_parent_death_signal(tmp_path):
    """SIGKILL gives the demo no chance to clean up: the kernel's PR_SET_PDEATHSIG sends its
    children SIGTERM, and the daemon does its own controlled stop to 0 V and DISABLE."""
    cwd, env = _relaxed_checkout(tmp_path), _env(tmp_path)
    err = tmp_path / "demo.err"
    with _demo(cwd, env, err_path=err) as p:
        text = _wait_text(err, lambda t: "following paper-fig3" in t, p, "path start")
        pids = [int(x) for x in re.findall(r"started the \w+, pid (\d+)", text)]
        tmpdir = Path(re.search(r"files in (\S+)", text).group(1))
        p.kill()
        p.communicate(timeout=30)
        deadline = time.monotonic() + 60.0
        while any(pid_running(x) for x in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(pids) == 2 and not [x for x in pids if pid_running(x)], pids
        daemon_log = (tmpdir / "daemon.log").read_text()
        assert "SIGTERM: controlled stop" in daemon_log and "stopped: 0 V, firmware disabled" in daemon_log
