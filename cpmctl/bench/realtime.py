"""The real-time run: ``cpmctl daemon`` against ``cpmctl emulator --clock realtime`` in another
process, over a pty, path following on ``paper-fig3`` (a benchmark, not a test).

:func:`run_realtime` -> ``period_error_us_p99``, ``missed_cycles`` (and ``exec_us_p99``): the
medians over ``runs`` runs of ``seconds`` each of the daemon's own loop statistics (its
``status``, which cover the loop from its first cycle); every run is listed under
``realtime_runs``. Beside them, :func:`cpmctl.bench.host_floor.measure_host_floor` says what the
machine allows any loop (``host_floor``), and :func:`cpmctl.bench.cycle_floor.measure_cycle_floor` what it
adds to any cycle that computes and writes a frame (``cycle_floor``).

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
import tempfile
import time
from pathlib import Path

from cpmctl.bench.cycle import DEFAULT_CONTROLLER, DEFAULT_EMULATOR, PATH_NAME, BenchUnavailable, _log
from cpmctl.bench.topology import Topology, check_transport, median_of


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
    check_transport(transport, runs)
    ctl_src = str(controller_config or DEFAULT_CONTROLLER)
    emu_path = str(emulator_config or DEFAULT_EMULATOR)
    results = []
    with tempfile.TemporaryDirectory(prefix="cpmctl-bench-") as tmp:
        ctl_path, loop_cfg = _profile_config(ctl_src, f"{tmp}/controller.yaml", fifo_priority, spin_us)
        for k in range(runs):
            _log(f"realtime run {k + 1} of {runs}")
            results.append(_one_run(seconds, ctl_path, emu_path, transport, fifo_priority, emulator_busy_poll,
                                    f"{tmp}/run{k}", ready_timeout, foxglove))
    from cpmctl.bench.cycle_floor import measure_cycle_floor
    from cpmctl.bench.host_floor import measure_host_floor

    _log(f"host floor: the loop alone and CPU availability, {floor_seconds:g} s each")
    floor = measure_host_floor(floor_seconds, loop_cfg["rate_hz"], loop_cfg["spin_us"])
    _log(f"cycle floor: fixed work, a pty write and a poll per cycle, {floor_seconds:g} s")
    cycle_floor = measure_cycle_floor(floor_seconds, loop_cfg["rate_hz"], loop_cfg["spin_us"], loop_cfg["cpus"])

    def med(key: str):
        return median_of(r[key] for r in results)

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
        "cycle_floor": cycle_floor,
    }


def _one_run(seconds: float, ctl_path: str, emu_path: str, transport: str, fifo_priority: int | None,
             busy_poll: bool, tmp: str, ready_timeout: float, foxglove: bool = False) -> dict:
    from cpmctl import ipc

    emu_fifo = None if fifo_priority is None else max(1, fifo_priority - 1)
    with Topology(tmp, ctl_path, emu_path, transport, emulator_fifo_priority=emu_fifo,
                  emulator_busy_poll=busy_poll, ready_timeout=ready_timeout) as topo:
        ctl_sock = topo.ctl_sock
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
    from cpmctl.runtime.rtsched import parse_cpus

    cpus = parse_cpus(rt.loop.realtime.cpus, source=path, key="loop.realtime.cpus")
    return path, {"rate_hz": float(rt.loop.rate_hz), "spin_us": float(rt.loop.spin_us), "cpus": cpus}
