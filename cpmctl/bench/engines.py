"""Benchmark of the plant engines: how much faster than real time each one runs in lock-step.

:func:`run` returns ``{"engines": {NAME: {...}}, "engine_pinocchio_lockstep_factor": ...}`` with, per
engine and scenario, the plant alone (``plant_us_median``: one ``step`` of one control period)
and one whole lock-step cycle of the emulated device (``lockstep_us_median``: VOLTAGE_CMD frame
in, encoder frames out), each the median over batches, and ``realtime_factor`` = control period
/ lock-step cycle. Real time at 1 kHz needs a factor > 1 with margin; the goal is >= 5.
A benchmark, not a test: a loaded machine inflates every figure.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from cpmctl.config.emulator import EmulatorConfig, load_emulator
from cpmctl.config.shipped import shipped_path
from cpmctl.emulator.device import LOCKSTEP, EmulatedDevice
from cpmctl.emulator.plant import make_plant
from cpmctl.errors import ConfigError
from firmware_protocol import CommandCode, DeviceCommand, VersionRequest, VoltageCommand, encode

_U = (0.5, 6.0, -4.0, 2.0)
GOAL_FACTOR = 5.0


def _median_us(fn, batches: int, batch: int) -> float:
    fn()
    times = []
    for _ in range(batches):
        t0 = time.perf_counter_ns()
        for _ in range(batch):
            fn()
        times.append((time.perf_counter_ns() - t0) / batch / 1e3)
    return float(np.median(times))


def measure(cfg: EmulatorConfig, batches: int, batch: int) -> dict:
    plant = make_plant(cfg)
    u = np.array(_U)
    plant_us = _median_us(lambda: plant.step(u), batches, batch)
    dev = EmulatedDevice(cfg, LOCKSTEP)
    dev.receive(encode(VersionRequest()), 0.0)
    dev.receive(encode(DeviceCommand(CommandCode.ENABLE)), 0.0)
    frames = [encode(VoltageCommand(k & 0xFF, _U)) for k in range(256)]
    period = cfg.firmware.control_period
    state = {"k": 0}

    def cycle() -> None:
        k = state["k"] = state["k"] + 1
        now = k * period  # lock-step: the device never reads the wall clock
        dev.receive(frames[k & 0xFF], now)
        dev.update(now)

    lock_us = _median_us(cycle, batches, batch)
    return {
        "scenario": cfg.source,
        "engine": cfg.plant.engine,
        "substeps": cfg.plant.substeps,
        "plant_us_median": round(plant_us, 1),
        "lockstep_us_median": round(lock_us, 1),
        "realtime_factor": round(period * 1e6 / lock_us, 2),
    }


def run(quick: bool = False) -> dict:
    batches, batch = (5, 50) if quick else (15, 200)
    base = load_emulator(shipped_path("emulator.yaml"))
    engines: dict[str, dict] = {"native": measure(base, batches, batch)}
    try:  # the pinocchio engine is an optional extra: without it, say so and keep the native figure
        cases = {
            "pinocchio": dataclasses.replace(base, plant=dataclasses.replace(base.plant, engine="pinocchio")),
            "pinocchio_structural": load_emulator(shipped_path("emulator-structural.yaml")),
        }
        engines.update({name: measure(cfg, batches, batch) for name, cfg in cases.items()})
        factor = engines["pinocchio_structural"]["realtime_factor"]
    except ConfigError as err:
        engines["pinocchio"] = {"unavailable": str(err)}
        factor = None
    return {"engines": engines, "engine_pinocchio_lockstep_factor": factor, "engine_goal_factor": GOAL_FACTOR}
