"""Benchmarks of the whole control cycle and of the real-time loop (not tests: measurements).

:func:`run_cycle` -> ``cycle_us_median``, ``cycle_us_p99``: one whole controller cycle
(``Controller.cycle``: receive and decode this cycle's encoder frames, estimate, supervise, the
law kernel of the mode, saturate, encode and send the voltage command, fill the record, push it
into the flight recorder), driven lock-step against the in-process emulator. Only the
controller's share is timed: the emulator is serviced (plant step, encoder replies) before the
timer starts, so its pumped link's receive finds the frames already waiting.

:func:`run_realtime` -> ``period_error_us_p99``, ``missed_cycles`` (and ``exec_us_p99``): a
real-time run of ``cpmctl daemon`` against ``cpmctl emulator --clock realtime`` in ANOTHER
process over a pty (serial), path following on ``paper-fig3`` for ``seconds``; the numbers are
the daemon's own loop statistics (its ``status``), which cover the loop from its first cycle.

Either raises :class:`BenchUnavailable` when a part it needs is missing (reported, not fatal).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO_CONFIG = Path(__file__).resolve().parents[2] / "config"
DEFAULT_CONTROLLER = REPO_CONFIG / "controller.yaml"
DEFAULT_EMULATOR = REPO_CONFIG / "emulator.yaml"
PATH_NAME = "paper-fig3"


class BenchUnavailable(RuntimeError):
    """A benchmark part could not run here (a missing module, a process that did not start)."""


def _log(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)


# --- one whole controller cycle, lock-step ----------------------------------------------------------
def run_cycle(
    cycles: int = 5000,
    warmup: int = 1000,
    controller_config: str | os.PathLike | None = None,
    emulator_config: str | os.PathLike | None = None,
    controller: str = "robust",
) -> dict:
    """Median and p99 of one ``Controller.cycle`` [us] over ``cycles`` cycles after ``warmup``."""
    try:
        from cpmctl.config.control import load_control
        from cpmctl.config.controller import load_controller
        from cpmctl.config.emulator import load_emulator
        from cpmctl.config.runtime import runtime_sections
        from cpmctl.emulator.inprocess import InProcessEmulator
        from cpmctl.runtime.controller import Controller
        from cpmctl.runtime.recorder import FlightRecorder
    except ImportError as err:
        raise BenchUnavailable(f"cycle: {err}") from None
    ctl_path = str(controller_config or DEFAULT_CONTROLLER)
    emu_path = str(emulator_config or DEFAULT_EMULATOR)
    rt = runtime_sections(load_controller(ctl_path))
    period = rt.loop.period
    emu = InProcessEmulator(load_emulator(emu_path))
    try:
        link = emu.host_link  # a PumpedLink: its recv services the emulator when nothing is queued
        rec = FlightRecorder(rt.recorder.seconds, rt.loop.rate_hz)  # in memory: the daemon pushes every cycle
        ctl = Controller(load_control(ctl_path), rt, link, recorder=rec)
        ctl.handshake()
        reply = ctl.request({"cmd": "start", "path": PATH_NAME, "controller": controller})
        if not reply.get("ok"):
            raise BenchUnavailable(f"cycle: start refused: {reply.get('error')}")
        pump, link.pump = link.pump, None  # from here the emulator runs only outside the timed region
        times = np.empty(cycles, dtype=np.int64)
        clock = time.perf_counter_ns
        for k in range(warmup + cycles):
            emu.service()  # the plant's share (consume the last command, step, reply): not timed
            t0 = clock()
            ctl.cycle(k * period)
            t1 = clock()
            if k >= warmup:
                times[k - warmup] = t1 - t0
        link.pump = pump
        mode = ctl.modes.mode.name
        faults = [f.code.name for f in ctl.faults]
    finally:
        with contextlib.suppress(Exception):
            emu.close()
    if mode != "PATH":
        raise BenchUnavailable(f"cycle: the controller left PATH during the run (mode {mode}, faults {faults})")
    us = times / 1e3
    return {
        "cycle_us_median": round(float(np.median(us)), 2),
        "cycle_us_p99": round(float(np.percentile(us, 99)), 2),
        "cycle_count": int(cycles),
        "cycle_mode": mode,
        "cycle_controller": controller,
    }


# --- the real-time loop against an emulator process -------------------------------------------------
def run_realtime(
    seconds: float = 10.0,
    controller_config: str | os.PathLike | None = None,
    emulator_config: str | os.PathLike | None = None,
    transport: str = "serial",
    ready_timeout: float = 180.0,
    fifo_priority: int | None = None,
) -> dict:
    """Run daemon + emulator processes for ``seconds`` of path following; the daemon's loop stats.

    ``transport``: ``serial`` (COBS frames on the pty) or ``slcan`` (the emulator is an slcan
    adapter on the pty; the daemon uses python-can's slcan interface). ``fifo_priority``: run the
    daemon's loop SCHED_FIFO at this priority with mlockall (a temporary copy of the config with
    ``loop.realtime`` set; needs the permission, see systemd/cpmctl.service). Default: as
    configured (off in the repository's config). The emulator process then runs SCHED_FIFO one
    priority below.
    """
    from cpmctl import ipc

    if transport not in ("serial", "slcan"):
        raise ValueError(f"transport must be serial or slcan, got {transport!r}")
    ctl_path = str(controller_config or DEFAULT_CONTROLLER)
    emu_path = str(emulator_config or DEFAULT_EMULATOR)
    procs: list[_Proc] = []
    with tempfile.TemporaryDirectory(prefix="cpmctl-bench-") as tmp:
        link, emu_sock, ctl_sock = f"{tmp}/dev", f"{tmp}/emu.sock", f"{tmp}/ctl.sock"
        notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        notify.bind(f"{tmp}/notify")
        cli = [sys.executable, "-m", "cpmctl"]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.pop("NOTIFY_SOCKET", None)
        if fifo_priority is not None:
            ctl_path = _realtime_config(ctl_path, f"{tmp}/controller.yaml", fifo_priority)
        link_args = ["--transport", "serial", "--port", link]
        if transport == "slcan":
            link_args = ["--transport", "can", "--can-interface", "slcan", "--can-channel", link]
        try:
            emu = _Proc(
                [*cli, "emulator", "--config", emu_path, "--transport", transport, "--link", link,
                 "--socket", emu_sock, "--clock", "realtime"],
                env, f"{tmp}/emulator.log", "the emulator",
            )
            procs.append(emu)
            if fifo_priority is not None:  # the emulator stands in for firmware: it must not be starved either
                _set_fifo(emu.popen.pid, max(1, fifo_priority - 1))
            _wait_for(lambda: os.path.exists(link) and os.path.exists(emu_sock), 60.0, emu)
            _log(f"emulator up on {transport}; starting the daemon")
            daemon = _Proc(
                [*cli, "daemon", "--config", ctl_path, *link_args, "--socket", ctl_sock,
                 "--state-dir", f"{tmp}/state"],
                dict(env, NOTIFY_SOCKET=f"{tmp}/notify"), f"{tmp}/daemon.log", "the daemon",
            )
            procs.append(daemon)
            _wait_ready(notify, ready_timeout, daemon)
            reply = ipc.request(ctl_sock, {"cmd": "start", "path": PATH_NAME, "controller": "robust"})
            faults_before_start: list = []
            if not reply.get("ok") and "in FAULT" in str(reply.get("error")):
                # A loaded machine can make the idle loop overrun before the run starts: report it
                # as a measured fault, then do what an operator does (reset, start) once.
                first = ipc.request(ctl_sock, {"cmd": "status"})
                faults_before_start = [f.get("code") for f in first.get("faults", []) if isinstance(f, dict)]
                _log(f"daemon in FAULT before the run ({', '.join(map(str, faults_before_start))}); reset, start")
                ipc.request(ctl_sock, {"cmd": "reset"})
                reply = ipc.request(ctl_sock, {"cmd": "start", "path": PATH_NAME, "controller": "robust"})
            if not reply.get("ok"):
                raise BenchUnavailable(f"realtime: start refused: {reply.get('error')}")
            _log(f"daemon READY, path following for {seconds:g} s")
            before = ipc.request(ctl_sock, {"cmd": "status"})
            time.sleep(seconds)
            st = ipc.request(ctl_sock, {"cmd": "status"})
            with contextlib.suppress(Exception):
                ipc.request(ctl_sock, {"cmd": "stop"})
        finally:
            notify.close()
            for p in reversed(procs):
                p.terminate()
    loop = st.get("loop", {})
    missed = int(loop.get("missed_cycles") or 0)
    return {
        "period_error_us_p99": loop.get("period_error_us_p99"),
        "missed_cycles": missed,
        "missed_cycles_during_run": missed - int(before.get("loop", {}).get("missed_cycles") or 0),
        "exec_us_p99": loop.get("exec_us_p99"),
        "realtime_rate_hz": loop.get("rate_hz"),
        "realtime_seconds": seconds,
        "realtime_transport": transport,
        "realtime_mode_at_end": st.get("mode"),
        "realtime_faults": [f.get("code") for f in st.get("faults", []) if isinstance(f, dict)],
        "realtime_faults_before_start": faults_before_start,
        "realtime_sched": "fifo" if fifo_priority is not None else "as configured",
        "realtime_applied": (st.get("daemon") or {}).get("realtime"),
    }


def _set_fifo(pid: int, priority: int) -> None:
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as err:
        _log(f"emulator left at normal scheduling: {err.strerror or err}")


def _realtime_config(src: str, dst: str, priority: int) -> str:
    """A copy of controller.yaml at dst with loop.realtime on (model path made absolute)."""
    import yaml

    from cpmctl.config.yamlio import resolve_relative

    data = yaml.safe_load(Path(src).read_text())
    data["model"] = resolve_relative(src, data["model"])
    loop = data.setdefault("loop", {}) or {}
    data["loop"] = loop
    loop["realtime"] = {**(loop.get("realtime") or {}), "sched_fifo": True, "priority": int(priority), "mlockall": True}
    Path(dst).write_text(yaml.safe_dump(data, sort_keys=False))
    return dst


class _Proc:
    """A child process whose stderr goes to a file (a pipe nobody reads would stall it)."""

    def __init__(self, argv: list[str], env: dict, log_path: str, what: str):
        self.what = what
        self.log_path = log_path
        with open(log_path, "w") as log:
            self.popen = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                          stderr=log)

    def check(self) -> None:
        if self.popen.poll() is not None:
            raise BenchUnavailable(f"realtime: {self.what} exited with {self.popen.returncode}: {self.tail()}")

    def tail(self) -> str:
        with contextlib.suppress(OSError):
            lines = [ln for ln in Path(self.log_path).read_text(errors="replace").splitlines() if ln.strip()]
            if lines:
                return lines[-1]
        return "(no output)"

    def terminate(self) -> None:
        p = self.popen
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=15.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _wait_for(ok, timeout: float, proc: _Proc) -> None:
    deadline = time.monotonic() + timeout
    while not ok():
        proc.check()
        if time.monotonic() > deadline:
            raise BenchUnavailable(f"realtime: {proc.what} did not come up within {timeout:g} s")
        time.sleep(0.05)


def _wait_ready(notify: socket.socket, timeout: float, proc: _Proc) -> None:
    """Play systemd: wait for READY=1 on the notify socket."""
    deadline = time.monotonic() + timeout
    notify.settimeout(0.2)
    while time.monotonic() < deadline:
        proc.check()
        try:
            msg = notify.recv(4096).decode(errors="replace")
        except TimeoutError:
            continue
        if "READY=1" in msg.split("\n"):
            return
    raise BenchUnavailable(f"realtime: no READY=1 from the daemon within {timeout:g} s")


def machine_info() -> dict:
    """What the numbers depend on."""
    import platform

    import numba

    info = {
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "load_average_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
    }
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu_model"] = line.split(":", 1)[1].strip()
                break
    return info


def to_json(obj: dict) -> str:
    return json.dumps(obj, sort_keys=False)
