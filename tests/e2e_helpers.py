"""Helpers for the end-to-end tests: the emulator, the daemon and the CLI as separate processes.

Every process is started through :class:`Procs`, which kills what is still running when the test
(module) ends, and again at interpreter exit, so a failing test never leaves a 1 kHz loop behind.
Waiting is done by polling with generous timeouts (a shared 2-core machine); nothing here
asserts on timing.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from cpmctl import ipc

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config"
PY = sys.executable
START_TIMEOUT = 90.0  # s: a cold numba cache compiles for a while

_LIVE: list[subprocess.Popen] = []


def _kill_all() -> None:
    for p in list(_LIVE):
        with contextlib.suppress(Exception):
            if p.poll() is None:
                p.kill()
                p.wait(5)


atexit.register(_kill_all)


class Procs:
    """Child processes of one test module; ``close()`` kills every one still alive."""

    def __init__(self, tmp: Path):
        self.tmp = Path(tmp)
        self.procs: list[subprocess.Popen] = []

    def spawn(self, name: str, args: list[str], env: dict | None = None) -> subprocess.Popen:
        log = open(self.tmp / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        full_env = dict(os.environ)
        full_env.pop("NOTIFY_SOCKET", None)
        full_env.pop("WATCHDOG_USEC", None)
        full_env.pop("WATCHDOG_PID", None)
        full_env.update(env or {})
        p = subprocess.Popen([PY, "-m", "cpmctl", *args], stdout=log, stderr=subprocess.STDOUT, env=full_env,
                             cwd=str(self.tmp), start_new_session=True)
        p.log_path = self.tmp / f"{name}.log"  # type: ignore[attr-defined]
        self.procs.append(p)
        _LIVE.append(p)
        return p

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.wait(10)
            with contextlib.suppress(ValueError):
                _LIVE.remove(p)


def log_of(p: subprocess.Popen) -> str:
    try:
        return Path(p.log_path).read_text()  # type: ignore[attr-defined]
    except OSError:
        return ""


def wait_for(pred, timeout: float, what: str, proc: subprocess.Popen | None = None, every: float = 0.05):
    """Poll ``pred()`` until it returns a truthy value; AssertionError naming ``what`` otherwise."""
    t_end = time.monotonic() + timeout
    last_err = None
    while time.monotonic() < t_end:
        try:
            v = pred()
            if v:
                return v
        except (OSError, ValueError, KeyError) as err:
            last_err = err
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"{what}: the process exited with {proc.returncode}:\n{log_of(proc)[-3000:]}")
        time.sleep(every)
    extra = f"\n{log_of(proc)[-3000:]}" if proc is not None else ""
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what} (last error: {last_err}){extra}")


def status(sock: str) -> dict:
    return ipc.request(str(sock), {"cmd": "status"}, timeout=5.0)


def sigint_default() -> None:
    """In a child about to be interrupted: SIGINT back to its default. A non-interactive shell
    starts a background job (`pytest ... &`) with SIGINT ignored, every child inherits that, and
    Python then installs no KeyboardInterrupt handler: the test's Ctrl-C would never arrive."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _nice() -> None:
    sigint_default()
    os.nice(10)  # a CLI start-up (~1 s of imports) must not starve the 1 kHz processes


def cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """One ``cpmctl`` command, as the operator runs it (at a lower CPU priority than the loops)."""
    env = dict(os.environ)
    env.pop("NOTIFY_SOCKET", None)
    return subprocess.run([PY, "-m", "cpmctl", *args], capture_output=True, text=True, timeout=timeout, env=env,
                          preexec_fn=_nice)


def cli_popen(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "cpmctl", *args], preexec_fn=_nice, **kw)


# --- the emulator ----------------------------------------------------------------------------------
def start_emulator(procs: Procs, transport: str = "serial", name: str = "emu",
                   config: Path | str = CONFIG / "emulator.yaml") -> tuple[subprocess.Popen, str, str]:
    """``cpmctl emulator --clock realtime``; returns (process, link path, status socket)."""
    link = str(procs.tmp / f"{name}.dev")
    sock = str(procs.tmp / f"{name}.sock")
    p = procs.spawn(name, ["emulator", "--config", str(config), "--transport", transport, "--link", link,
                           "--socket", sock, "--clock", "realtime"])
    wait_for(lambda: os.path.exists(link) and os.path.exists(sock) and status(sock)["ok"], START_TIMEOUT,
             f"emulator {name} ({transport}) to serve {link} and {sock}", p)
    return p, link, sock


# --- the daemon -------------------------------------------------------------------------------------
def daemon_config(tmp: Path, name: str = "controller", **sections) -> str:
    """A controller.yaml for the test: the repo's, with the model path made absolute, the state
    directory in ``tmp``, settings for a shared machine (below) and ``sections`` merged in."""
    with open(CONFIG / "controller.yaml") as fh:
        data = yaml.safe_load(fh)
    data["model"] = str(CONFIG / "cpm.yaml")
    data["state_dir"] = str(tmp / f"{name}-state")
    # A shared 2-core machine runs the emulator, the daemon and other work: no spinning, and
    # limits that tolerate a descheduled process (the checks themselves are tested in-process).
    data["loop"]["spin_us"] = 0.0
    # the loop here really misses 20 deadlines in a row now and then (other work on 2 cores, no
    # spin): LOOP_OVERRUN itself is tested on a fake clock (test_fault_policy, test_runtime_controller)
    data["loop"]["max_consecutive_misses"] = 1000
    # other agents deschedule the emulator ALONE for tens of ms here (real firmware never stalls);
    # the daemon's own stalls are already not blamed on the encoder, so only that needs room
    data["safety"]["stale_timeout"] = 0.2
    data["safety"]["stale_timeout_max"] = 0.0  # that relaxed bound is flat: no stretch beyond it
    data["transport"]["watchdog_timeout"] = 0.5  # stays above stale_timeout, as the loader requires
    # A descheduled real-time emulator shares the periods it missed out among the commands it
    # finds queued (one period each), but when the daemon was descheduled too, the commands it
    # sent before and after its own stall arrive together and one reply still carries many
    # periods of motion (real firmware samples each command as it arrives). The rate checks are
    # tested in-process; here they are widened so that a starved emulator is not taken for a
    # broken encoder. Likewise pyserial reports a write that finished while this process was
    # descheduled for over 0.2 s as timed out (slcan): not a bus error on this machine.
    data["safety"]["max_bus_errors"] = 1000
    data["estimator"]["max_extension_rate"] = 2.0  # the largest the loader accepts (20 x the top speed)
    data["estimator"]["max_waist_rate"] = 50.0
    for key, value in sections.items():
        if isinstance(value, dict):
            data[key] = {**data.get(key, {}), **value}
        else:
            data[key] = value
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def start_daemon(procs: Procs, link: str, transport: str = "serial", name: str = "daemon",
                 config: str | None = None, env: dict | None = None, wait: bool = True):
    """``cpmctl daemon`` on ``link`` (serial: --port; slcan: --transport can --can-interface slcan)."""
    config = config or daemon_config(procs.tmp, name)
    sock = str(procs.tmp / f"{name}.sock")
    if transport == "serial":
        dev = ["--transport", "serial", "--port", link]
    else:
        dev = ["--transport", "can", "--can-interface", "slcan", "--can-channel", link]
    p = procs.spawn(name, ["daemon", "--config", config, *dev, "--socket", sock], env=env)
    if wait:
        wait_for(lambda: os.path.exists(sock) and status(sock)["ok"], START_TIMEOUT,
                 f"daemon {name} to serve {sock}", p)
    return p, sock


class NotifyListener:
    """Plays systemd: a NOTIFY_SOCKET datagram socket; records (monotonic time, message)."""

    def __init__(self, path: str):
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(path)
        self.sock.settimeout(0.2)
        self.messages: list[tuple[float, str]] = []
        self._stop = False
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            self.messages.append((time.monotonic(), data.decode(errors="replace")))

    def times(self, assignment: str) -> list[float]:
        return [t for t, m in self.messages if assignment in m.split("\n")]

    def close(self) -> None:
        self._stop = True
        self._th.join(2.0)
        self.sock.close()


def emulator_inject(sock: str, **spec) -> dict:
    return ipc.request(sock, {"cmd": "inject", **spec}, timeout=5.0)


def dump_json(obj) -> str:
    return json.dumps(obj, indent=1, default=str)


def terminate(p: subprocess.Popen, sig=signal.SIGTERM, timeout: float = 30.0) -> int:
    p.send_signal(sig)
    return p.wait(timeout)
