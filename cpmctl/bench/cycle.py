"""Benchmarks of the whole control cycle and of the real-time loop (not tests: measurements).

:func:`run_cycle` -> ``cycle_us_median``, ``cycle_us_p99``: one whole controller cycle
(``Controller.cycle``: receive and decode this cycle's encoder frames, estimate, supervise, the
law kernel of the mode, saturate, encode and send the voltage command, fill the record, push it
into the flight recorder), driven lock-step against the in-process emulator. Only the
controller's share is timed: the emulator is serviced (plant step, encoder replies) before the
timer starts, so the controller's receive finds the frames already waiting.

:mod:`cpmctl.bench.realtime` has the real-time run against an emulator process.

It raises :class:`BenchUnavailable` when a part it needs is missing (reported, not fatal).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from cpmctl.config.shipped import shipped_path

# the shipped configs (cpmctl/config/shipped: the repository's config/ in a checkout, packaged in a wheel)
DEFAULT_CONTROLLER = Path(shipped_path("controller.yaml"))
DEFAULT_EMULATOR = Path(shipped_path("emulator.yaml"))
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
    controller: str | None = None,
) -> dict:
    """Median and p99 of one ``Controller.cycle`` [us] over ``cycles`` cycles after ``warmup``;
    ``controller`` a law's name (default: the default law of cpmctl.control.laws, the robust one)."""
    try:
        from cpmctl.config.control import load_control
        from cpmctl.config.emulator import load_emulator
        from cpmctl.config.runtime import runtime_sections
        from cpmctl.control.laws import DEFAULT
        from cpmctl.emulator.inprocess import InProcessEmulator
        from cpmctl.runtime.controller import Controller
        from cpmctl.runtime.recorder import FlightRecorder
    except ImportError as err:
        raise BenchUnavailable(f"cycle: {err}") from None
    ctl_path = str(controller_config or DEFAULT_CONTROLLER)
    emu_path = str(emulator_config or DEFAULT_EMULATOR)
    control = load_control(ctl_path)  # controller.yaml parsed once
    rt = runtime_sections(control.file)
    controller = controller or DEFAULT.cli_name
    period = rt.loop.period
    emu = InProcessEmulator(load_emulator(emu_path))
    try:
        rec = FlightRecorder(rt.recorder.seconds, rt.loop.rate_hz)  # in memory: the daemon pushes every cycle
        ctl = Controller(control, rt, emu.host_link, recorder=rec)
        ctl.handshake(sleep=emu.sleep)  # lock-step: the handshake's waits are the emulator's turns
        reply = ctl.request({"cmd": "start", "path": PATH_NAME, "controller": controller})
        if not reply.get("ok"):
            raise BenchUnavailable(f"cycle: start refused: {reply.get('error')}")
        times = np.empty(cycles, dtype=np.int64)
        clock = time.perf_counter_ns
        for k in range(warmup + cycles):
            emu.service()  # the plant's share (consume the last command, step, reply): not timed
            t0 = clock()
            ctl.cycle(k * period)
            t1 = clock()
            if k >= warmup:
                times[k - warmup] = t1 - t0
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
