"""The emulator inside Python, in ONE thread, lock-step: for fast tests and the experiments.

    emu = InProcessEmulator(load_emulator("config/emulator.yaml"))
    link = emu.host_link          # the controller's end: a CanLink, already open
    ctl = Controller(control, rt, link)
    ctl.handshake(sleep=emu.sleep)                # the host's waits are the device's turns
    for k in range(n):
        ctl.cycle(k * period)                     # receive, compute, send VOLTAGE_CMD
        emu.service()                             # the device takes it: one plant period, replies
    emu.q, emu.qd, emu.applied_voltage, emu.wrist_output()   # the TRUE state, for metrics

The two ends come from the transport table (:data:`cpmctl.transport.kinds.KINDS`): ``memory``
(default, the cheapest: CanLinks on a MemoryBus) or ``virtual`` (CanLinks on python-can's
virtual bus). Either way the controller receives through CanLink, as on the robot; a frame sent
is waiting at the other end when ``send`` returns, so nothing has to wait.

Only the lock-step driver steps the plant: whoever calls :meth:`service` (the experiment runner,
a test's loop). The host link never runs the emulator behind the caller's back.

Clock: the firmware's timers (watchdog, periodic STATUS) run on PLANT time, so a run is
deterministic and a stall of the test machine cannot trip the watchdog. In one thread the
controller cannot die apart from the emulator, which is what the wall-clock watchdog is for
(``cpmctl emulator`` always uses the wall clock).
"""

from __future__ import annotations

import numpy as np

from cpmctl.config.emulator import EmulatorConfig, FaultSpec
from cpmctl.emulator.device import LOCKSTEP, EmulatedDevice
from cpmctl.emulator.outlets import make_outlet
from cpmctl.transport.kinds import IN_PROCESS, kind_of

TRANSPORTS = IN_PROCESS


class InProcessEmulator:
    """Emulated CPM in the caller's thread; :meth:`service` is its one step, non-blocking."""

    def __init__(self, cfg: EmulatorConfig, transport: str = "memory"):
        kind = kind_of(transport, IN_PROCESS)
        self.device = EmulatedDevice(cfg, LOCKSTEP)
        self.transport = transport
        self._device_link = kind.open_device()
        try:
            self.host_link = kind.open_host(kind.address(self._device_link))
        except BaseException:
            self._device_link.close()
            raise
        self._outlet = make_outlet(kind.medium, self._device_link)

    def now(self) -> float:
        return self.device.plant_time

    def service(self) -> int:
        """The device's turn: consume every frame waiting for it (a VOLTAGE_CMD advances the plant
        one period and is answered), then run the firmware's timers. Returns the frames consumed."""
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

    def sleep(self, _seconds: float = 0.0) -> None:
        """What a host's wait is in lock-step: the device's turn (for ``Controller.handshake``)."""
        self.service()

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
