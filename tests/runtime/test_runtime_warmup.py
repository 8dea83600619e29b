"""READY=1 promises that every kernel the cycle calls is compiled: after warm_up(), driving the
Controller through every mode must not add a single numba signature (a compile inside the loop
takes seconds and would trip the firmware watchdog)."""

from __future__ import annotations

import importlib
import pkgutil

import cpmctl
from cpmctl.config.control import load_control
from cpmctl.config.controller import load_controller
from cpmctl.config.emulator import load_emulator
from cpmctl.config.runtime import runtime_sections
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.warmup import warm_up

DAEMON_PACKAGES = ("cpmctl.model", "cpmctl.paths", "cpmctl.control", "cpmctl.runtime")


def daemon_dispatchers():
    from numba.core.registry import CPUDispatcher

    found = {}
    for info in pkgutil.walk_packages(cpmctl.__path__, "cpmctl."):
        if not info.name.startswith(DAEMON_PACKAGES):
            continue
        mod = importlib.import_module(info.name)
        for value in vars(mod).values():
            if isinstance(value, CPUDispatcher):
                found[f"{value.py_func.__module__}.{value.__name__}"] = value
    return found


def test_no_kernel_compiles_after_warm_up(repo):
    cfg = str(repo / "config/controller.yaml")
    control = load_control(cfg)
    emu = InProcessEmulator(load_emulator(str(repo / "config/emulator.yaml")))
    try:
        ctl = Controller(control, runtime_sections(load_controller(cfg)), emu.host_link)
        warm_up(control)
        kernels = daemon_dispatchers()
        assert len(kernels) > 20  # the scan really sees the kernels
        before = {name: len(d.signatures) for name, d in kernels.items()}
        ctl.handshake(sleep=emu.sleep)
        t = 0.0
        requests = [
            {"cmd": "hold"},
            {"cmd": "jog", "joint": 1, "velocity": 0.1},
            {"cmd": "jog", "axis": "x", "velocity": 0.01},
            {"cmd": "start", "path": "paper-fig3", "controller": "robust"},
            {"cmd": "stop"},  # STOPPING -> HOLD: the bumpless hand-over
            {"cmd": "start", "path": "paper-fig3", "controller": "state-feedback"},
            {"cmd": "hold"},
            {"cmd": "start", "path": "paper-fig4", "controller": "robust"},  # far: the approach governor
            {"cmd": "stop"},  # the approach slowed to HOLD
            {"cmd": "start", "path": "paper-fig4", "controller": "pid", "trajectory_start": 0.0},
            {"cmd": "estop"},
            {"cmd": "reset"},
        ]
        for req in requests:
            ctl.request(req)
            for _ in range(700):
                ctl.cycle(t)
                emu.service()
                t += ctl.period
        after = {name: len(d.signatures) for name, d in kernels.items()}
        compiled_late = {name: (before[name], n) for name, n in after.items() if n != before[name]}
        assert not compiled_late, f"kernels compiled inside the loop, after warm-up: {compiled_late}"
    finally:
        emu.close()
