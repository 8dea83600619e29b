"""How much faster than real time the lock-step emulator runs (a benchmark helper, not a test).

    python -m cpmctl.emulator.speed [--config config/emulator.yaml] [--cycles 5000] [--json]

Three figures, each as real-time factor = simulated time / wall time at the scenario's control
period (1 kHz by default):

* ``plant``: the true plant alone (TruePlant.step: one numba call per period; or the scenario's engine);
* ``emulator``: one whole lock-step cycle of the emulated device, from a VOLTAGE_CMD frame in to
  the encoder frames out (firmware twin, encoders, faults, codec on the emulator's side);
* ``round_trip``: also the host's side through the protocol codec and the ``memory`` transport
  (CanLinks on a MemoryBus: encode the command, decode and join the reply), and
  ``round_trip_virtual`` the same over a python-can virtual bus.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from cpmctl.config.emulator import EmulatorConfig, load_emulator
from cpmctl.emulator.device import LOCKSTEP, EmulatedDevice
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.emulator.plant import make_plant
from firmware_protocol import (
    CommandCode,
    CountingDecoder,
    CycleAssembler,
    DeviceCommand,
    VersionRequest,
    VoltageCommand,
    encode,
)

_U = (0.5, 6.0, -4.0, 2.0)


def _best(fn, repeats: int = 3) -> float:
    return min(fn() for _ in range(repeats))


def plant_seconds_per_cycle(cfg: EmulatorConfig, cycles: int) -> float:
    plant = make_plant(cfg)
    u = np.array(_U)
    plant.step(u)

    def run() -> float:
        t = time.perf_counter()
        for _ in range(cycles):
            plant.step(u)
        return (time.perf_counter() - t) / cycles

    return _best(run)


def emulator_seconds_per_cycle(cfg: EmulatorConfig, cycles: int) -> float:
    dev = EmulatedDevice(cfg, LOCKSTEP)
    dev.receive(encode(VersionRequest()), 0.0)
    dev.receive(encode(DeviceCommand(CommandCode.ENABLE)), 0.0)
    frames = [encode(VoltageCommand(k & 0xFF, _U)) for k in range(1, 257)]
    now = 0.0

    def run() -> float:
        nonlocal now
        t = time.perf_counter()
        for k in range(cycles):
            now += cfg.firmware.control_period  # the device never looks at the real clock here
            dev.receive(frames[k & 0xFF], now)
            dev.update(now)
        return (time.perf_counter() - t) / cycles

    return _best(run)


def round_trip_seconds_per_cycle(cfg: EmulatorConfig, cycles: int, transport: str = "memory") -> float:
    with InProcessEmulator(cfg, transport=transport) as emu:
        link = emu.host_link
        dec, asm = CountingDecoder(), CycleAssembler()
        link.send(encode(VersionRequest()))
        link.send(encode(DeviceCommand(CommandCode.ENABLE)))
        emu.service()
        seq = 0

        def run() -> float:
            nonlocal seq
            t = time.perf_counter()
            for _ in range(cycles):
                link.send(encode(VoltageCommand(seq, _U)))
                seq = (seq + 1) & 0xFF
                emu.service()  # the device's turn: one plant period, the reply
                while (frame := link.recv(0.0)) is not None:
                    msg = dec.decode(frame)
                    if msg is not None and hasattr(msg, "seq"):
                        asm.feed(msg)
            return (time.perf_counter() - t) / cycles

        return _best(run)


def measure(cfg: EmulatorConfig, cycles: int = 5000) -> dict:
    period = cfg.firmware.control_period
    out = {"control_rate_hz": 1.0 / period, "substeps": cfg.plant.substeps, "scenario": cfg.source}
    for name, sec in (
        ("plant", plant_seconds_per_cycle(cfg, cycles)),
        ("emulator", emulator_seconds_per_cycle(cfg, cycles)),
        ("round_trip", round_trip_seconds_per_cycle(cfg, cycles)),
        ("round_trip_virtual", round_trip_seconds_per_cycle(cfg, max(1, cycles // 5), "virtual")),
    ):
        out[name] = {"us_per_cycle": sec * 1e6, "realtime_factor": period / sec}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cpmctl.emulator.speed", description=__doc__.splitlines()[0])
    p.add_argument("--config", default="config/emulator.yaml")
    p.add_argument("--cycles", type=int, default=5000)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    result = measure(load_emulator(args.config), args.cycles)
    if args.json:
        print(json.dumps(result))
    else:
        for key in ("plant", "emulator", "round_trip", "round_trip_virtual"):
            r = result[key]
            print(f"{key:20s} {r['us_per_cycle']:8.1f} us/cycle  {r['realtime_factor']:6.1f}x real time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
