"""The emulator inside Python, in ONE thread, lock-step: for fast tests and the experiments.

    emu = InProcessEmulator(load_emulator("config/emulator.yaml"))
    link = emu.host_link            # a cpmctl.transport.Link for the controller, already open
    ...controller loop: link.send(...), link.recv(0.0)...   # recv pumps the emulator
    emu.q, emu.qd, emu.applied_voltage, emu.wrist_output()   # the TRUE state, for metrics

``transport="memory"`` (default) passes frames through two in-memory queues (cheapest);
``transport="virtual"`` goes through a python-can ``virtual`` bus with the protocol engineer's
CanLink on both ends (the same path as cross-process CAN, minus the wire).

Clock: the firmware's timers (watchdog, periodic STATUS) run on PLANT time by default, so a run
is deterministic and a stall of the test machine cannot trip the watchdog. In one thread the
controller cannot die apart from the emulator, which is what the wall-clock watchdog is for
(``cpmctl emulator`` always uses the wall clock). ``wall_clock=True`` restores it.
"""

from __future__ import annotations

import itertools
import os
import time

import numpy as np

from cpmctl.config.emulator import EmulatorConfig, FaultSpec
from cpmctl.emulator.device import LOCKSTEP, EmulatedDevice
from cpmctl.emulator.memory_link import memory_pair
from cpmctl.emulator.outlets import ErrorFrameCanLink, make_outlet
from cpmctl.transport import CanLink

TRANSPORTS = ("memory", "virtual")
_channels = itertools.count()


class PumpedCanLink(CanLink):
    """A CanLink whose receive first runs ``pump`` (the emulator's service)."""

    def __init__(self, interface: str, channel: str, pump, **kwargs):
        super().__init__(interface, channel, **kwargs)
        self.pump = pump

    def _recv_impl(self, timeout: float | None):
        self.pump()
        return super()._recv_impl(0.0)


class InProcessEmulator:
    """Emulated CPM in the caller's thread; ``service()`` is non-blocking."""

    def __init__(self, cfg: EmulatorConfig, transport: str = "memory", wall_clock: bool = False):
        if transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, got {transport!r}")
        self.device = EmulatedDevice(cfg, LOCKSTEP)
        self.transport = transport
        self._wall = wall_clock
        if transport == "memory":
            self.host_link, self._device_link = memory_pair(self.service, pump_always=wall_clock)
            self.host_link.open()
        else:
            channel = f"cpm-emulator-{os.getpid()}-{next(_channels)}"
            self._device_link = ErrorFrameCanLink("virtual", channel).open()
            self.host_link = PumpedCanLink("virtual", channel, self.service).open()
        self._outlet = make_outlet(self._device_link)
        self._servicing = False

    def now(self) -> float:
        return time.monotonic() if self._wall else self.device.plant_time

    def service(self) -> int:
        """Consume every frame waiting for the emulator, advance the plant in lock-step, send the
        replies; then run the firmware's timers. Returns the number of frames consumed."""
        if self._servicing:  # a pump from inside the pump (cannot happen in one thread)
            return 0
        self._servicing = True
        try:
            n = 0
            dev = self.device
            outlet = self._outlet
            link = self._device_link
            while True:
                frame = link.recv(0.0)
                if frame is None:
                    break
                n += 1
                outlet.send(dev.receive(frame, self.now()))
            outlet.send(dev.update(self.now()))
            return n
        finally:
            self._servicing = False

    # --- fault injection ---------------------------------------------------------------------
    def inject(self, spec: FaultSpec, name: str | None = None) -> dict:
        return self.device.inject(spec, name)

    def clear_injections(self) -> None:
        self._outlet.send(self.device.clear_injections())

    # --- the truth ---------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self.device.plant.q

    @property
    def qd(self) -> np.ndarray:
        return self.device.plant.qd

    @property
    def applied_voltage(self) -> np.ndarray:
        return self.device.applied_voltage

    def wrist_output(self) -> np.ndarray:
        return self.device.plant.wrist_output()

    def status(self) -> dict:
        return self.device.status(self.now())

    def close(self) -> None:
        self.host_link.close()
        self._device_link.close()

    def __enter__(self) -> InProcessEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
