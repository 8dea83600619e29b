"""The real-time run: ``cpmctl daemon`` against ``cpmctl emulator --clock realtime`` in another
process, over a pty, path following on ``paper-fig3`` (a benchmark, not a test).

:func:`run_realtime` -> ``period_error_us_p99``, ``missed_cycles`` (and ``exec_us_p99``): the
medians over ``runs`` runs of ``seconds`` each of the daemon's own loop statistics (its
``status``, which cover the loop from its first cycle); every run is listed under
``realtime_runs``. Beside them, :func:`cpmctl.bench.host_floor.measure_host_floor` says what the
machine allows any loop (``host_floor``).

The profile of the run is reported under ``realtime_profile``:

* the daemon runs the given controller.yaml (default the repository's), with ``loop.spin_us``
  replaced when ``spin_us`` is given, and SCHED_FIFO + mlockall when ``fifo_priority`` is;
* the emulator sleeps between frames unless ``emulator_busy_poll`` (``cpmctl emulator
  --busy-poll``). Measured on a 2-core VM, the busy-polling emulator was no better for the
  daemon (median p99 1 us either way) and worse at its tail: with two busy processes on two
  cores, any third (a CLI call, the kernel's pty work) stalls one of them for milliseconds.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cpmctl.bench.cycle import DEFAULT_CONTROLLER, DEFAULT_EMULATOR, PATH_NAME, BenchUnavailable, _log


def run_realtime(
    seconds: float = 10.0,
    runs: int = 3,
    controller_config: str | os.PathLike | None = None,
    emulator_config: str | os.PathLike | None = None,
    transport: str = "serial",
    fifo_priority: int | None = None,
    spin_us: float | None = None,
    emulator_busy_poll: bool = False,
    floor_seconds: float = 2.0,
    foxglove: bool = False,
    ready_timeout: float = 180.0,
) -> dict:
    """``runs`` real-time runs of ``seconds``; medians, every run, the profile and the host floor."""
    if transport not in ("serial", "slcan"):
        raise ValueError(f"transport must be serial or slcan, got {transport!r}")
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    ctl_src = str(controller_config or DEFAULT_CONTROLLER)
    emu_path = str(emulator_config or DEFAULT_EMULATOR)
    results = []
    with tempfile.TemporaryDirectory(prefix="cpmctl-bench-") as tmp:
        ctl_path, loop_cfg = _profile_config(ctl_src, f"{tmp}/controller.yaml", fifo_priority, spin_us)
        for k in range(runs):
            _log(f"realtime run {k + 1} of {runs}")
            results.append(_one_run(seconds, ctl_path, emu_path, transport, fifo_priority, emulator_busy_poll,
                                    f"{tmp}/run{k}", ready_timeout, foxglove))
    from cpmctl.bench.host_floor import measure_host_floor

    _log(f"host floor: the loop alone and CPU availability, {floor_seconds:g} s each")
    floor = measure_host_floor(floor_seconds, loop_cfg["rate_hz"], loop_cfg["spin_us"])

    def med(key: str):
        values = [r[key] for r in results if r[key] is not None]
        return float(statistics.median(values)) if values else None

    missed = med("missed_cycles")
    return {
        "period_error_us_p99": med("period_error_us_p99"),
        "missed_cycles": None if missed is None else int(missed),
        "exec_us_p99": med("exec_us_p99"),
        "realtime_rate_hz": loop_cfg["rate_hz"],
        "realtime_seconds": seconds,
        "realtime_transport": transport,
        "realtime_runs": results,
        "realtime_runs_ended_in_fault": sum(1 for r in results if r["mode_at_end"] == "FAULT"),
        "realtime_profile": {
            "controller_config": ctl_src,
            "spin_us": loop_cfg["spin_us"],
            "spin_us_from": "--spin-us" if spin_us is not None else "config",
            "sched": "fifo" if fifo_priority is not None else "as configured",
            "emulator_busy_poll": bool(emulator_busy_poll),
            "foxglove_bridge": bool(foxglove),
        },
        "host_floor": floor,
    }


def _one_run(seconds: float, ctl_path: str, emu_path: str, transport: str, fifo_priority: int | None,
             busy_poll: bool, tmp: str, ready_timeout: float, foxglove: bool = False) -> dict:
    from cpmctl import ipc

    os.makedirs(tmp)
    procs: list[_Proc] = []
    link, emu_sock, ctl_sock = f"{tmp}/dev", f"{tmp}/emu.sock", f"{tmp}/ctl.sock"
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(f"{tmp}/notify")
    cli = [sys.executable, "-m", "cpmctl"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("NOTIFY_SOCKET", None)
    link_args = ["--transport", "serial", "--port", link]
    if transport == "slcan":
        link_args = ["--transport", "can", "--can-interface", "slcan", "--can-channel", link]
    try:
        emu = _Proc([*cli, "emulator", "--config", emu_path, "--transport", transport, "--link", link,
                     "--socket", emu_sock, "--clock", "realtime", *(["--busy-poll"] if busy_poll else [])],
                    env, f"{tmp}/emulator.log", "the emulator")
        procs.append(emu)
        if fifo_priority is not None:  # the emulator stands in for firmware: it must not be starved either
            _set_fifo(emu.popen.pid, max(1, fifo_priority - 1))
        _wait_for(lambda: os.path.exists(link) and os.path.exists(emu_sock), 60.0, emu)
        _log(f"emulator up on {transport}; starting the daemon")
        daemon = _Proc([*cli, "daemon", "--config", ctl_path, *link_args, "--socket", ctl_sock,
                        "--state-dir", f"{tmp}/state"],
                       dict(env, NOTIFY_SOCKET=f"{tmp}/notify"), f"{tmp}/daemon.log", "the daemon")
        procs.append(daemon)
        _wait_ready(notify, ready_timeout, daemon)
        start = {"cmd": "start", "path": PATH_NAME, "controller": "robust"}
        reply = ipc.request(ctl_sock, start)
        faults_before_start: list = []
        if not reply.get("ok") and "in FAULT" in str(reply.get("error")):
            # The host can stall the idle loop before the run starts: report it as a measured
            # fault, then do what an operator does (reset, start) once.
            first = ipc.request(ctl_sock, {"cmd": "status"})
            faults_before_start = _codes(first)
            _log(f"daemon in FAULT before the run ({', '.join(map(str, faults_before_start))}); reset, start")
            ipc.request(ctl_sock, {"cmd": "reset"})
            reply = ipc.request(ctl_sock, start)
        start_refused = None
        if not reply.get("ok"):
            if "in FAULT" not in str(reply.get("error")):
                raise BenchUnavailable(f"realtime: start refused: {reply.get('error')}")
            # It faulted again at once (a host this loaded stalls the idle loop): the loop still
            # runs, in FAULT at 0 V, and its timing is still measured; the run says so.
            start_refused = str(reply.get("error"))
            _log(f"daemon still in FAULT after a reset; measuring the loop in FAULT: {start_refused}")
        else:
            _log(f"daemon READY, path following for {seconds:g} s")
        bridge = contextlib.nullcontext()
        if foxglove:  # `cpmctl foxglove` attached, a client subscribed to every channel
            from cpmctl.foxglove.attach import attach_foxglove

            bridge = attach_foxglove(ctl_sock, f"{tmp}/foxglove.log")
        with bridge as fox:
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
        "period_error_us_p99": _num(loop.get("period_error_us_p99")),
        "missed_cycles": missed,
        "missed_cycles_during_run": missed - int(before.get("loop", {}).get("missed_cycles") or 0),
        "exec_us_p99": _num(loop.get("exec_us_p99")),
        "exec_us_median": _num(loop.get("exec_us_p50")),
        "exec_us_max": _num(loop.get("exec_us_max")),
        "mode_at_end": st.get("mode"),
        "faults": _codes(st),
        "faults_before_start": faults_before_start,
        "start_refused": start_refused,
        "realtime_applied": (st.get("daemon") or {}).get("realtime"),
        **({"foxglove_messages": fox.messages, "foxglove_client": fox.client} if foxglove else {}),
    }


def _num(x) -> float | None:
    return None if x is None else float(x)


def _codes(status: dict) -> list:
    return [f.get("code") for f in status.get("faults", []) if isinstance(f, dict)]


def _profile_config(src: str, dst: str, priority: int | None, spin_us: float | None) -> tuple[str, dict]:
    """(path, loop) of the config the daemon runs: ``src`` itself, or a copy at ``dst`` with the
    model path made absolute and loop.realtime (SCHED_FIFO + mlockall) / loop.spin_us set."""
    from cpmctl.config.controller import load_controller
    from cpmctl.config.runtime import runtime_sections

    path = src
    if priority is not None or spin_us is not None:
        import yaml

        from cpmctl.config.yamlio import resolve_relative

        data = yaml.safe_load(Path(src).read_text())
        data["model"] = resolve_relative(src, data["model"])
        loop = data.get("loop") or {}
        data["loop"] = loop
        if priority is not None:
            loop["realtime"] = {**(loop.get("realtime") or {}), "sched_fifo": True, "priority": int(priority),
                                "mlockall": True}
        if spin_us is not None:
            loop["spin_us"] = float(spin_us)
        Path(dst).write_text(yaml.safe_dump(data, sort_keys=False))
        path = dst
    rt = runtime_sections(load_controller(path))  # a bad --spin-us is a config error, named here
    return path, {"rate_hz": float(rt.loop.rate_hz), "spin_us": float(rt.loop.spin_us)}


def _set_fifo(pid: int, priority: int) -> None:
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as err:
        _log(f"emulator left at normal scheduling: {err.strerror or err}")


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
