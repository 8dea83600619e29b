"""An in-memory link pair for in-process, single-thread lock-step runs (tests, experiments).

:class:`PumpedLink` is the controller's end: a real :class:`cpmctl.transport.Link`, so the
daemon's code runs against it unchanged; its ``recv`` first calls the emulator's ``service()``
(pump), so the emulator consumes the frames sent to it, advances the plant and replies, all in
the caller's thread. Waiting is pointless in one thread: ``recv`` never blocks.

A frame damaged on the wire reaches the controller as CanLink reports a damaged CAN frame: a
counted :class:`~cpmctl.transport.LinkBusError` (``error_frame``; ``bus_off`` for bus-off).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from cpmctl.emulator.outlets import Outlet
from cpmctl.transport import Link
from firmware_protocol import Frame

_ERROR = object()  # marks an error item in the host's queue


class MemoryDeviceEnd:
    """The emulator's end: ``recv`` frames the host sent, ``send`` frames to the host."""

    def __init__(self, to_host: deque, from_host: deque):
        self._to_host = to_host
        self._from_host = from_host
        self.name = "memory:device"

    def send(self, frame: Frame) -> None:
        self._to_host.append(frame)

    def signal(self, kind: str, detail: str) -> None:
        self._to_host.append((_ERROR, kind, detail))

    def recv(self, timeout: float | None = 0.0) -> Frame | None:
        return self._from_host.popleft() if self._from_host else None

    def close(self) -> None:
        pass


class PumpedLink(Link):
    """The controller's end of the memory pair. A receive that finds nothing waiting runs
    ``pump()`` first, if anything was sent since the last pump (or always, with
    ``pump_always``: for an emulator whose timers run on the wall clock)."""

    def __init__(self, to_host: deque, from_host: deque, pump: Callable[[], object] | None = None,
                 pump_always: bool = False):
        super().__init__("memory:emulator")
        self._to_host = to_host
        self._from_host = from_host
        self.pump = pump
        self.pump_always = pump_always
        self._sent = False

    def _open_impl(self) -> None:
        pass

    def _close_impl(self) -> None:
        pass

    def _send_impl(self, frame: Frame) -> None:
        self._from_host.append(frame)
        self._sent = True

    def _recv_impl(self, timeout: float | None) -> Frame | None:
        if not self._to_host and self.pump is not None and (self._sent or self.pump_always):
            self._sent = False
            self.pump()
        if not self._to_host:
            return None
        item = self._to_host.popleft()
        if type(item) is tuple and item[0] is _ERROR:
            raise self._bus_error(item[1], item[2])
        return item


def memory_pair(pump: Callable[[], object] | None = None, pump_always: bool = False
                ) -> tuple[PumpedLink, MemoryDeviceEnd]:
    """(host end, device end) sharing two queues."""
    to_host: deque = deque()
    from_host: deque = deque()
    return PumpedLink(to_host, from_host, pump, pump_always), MemoryDeviceEnd(to_host, from_host)


class MemoryOutlet(Outlet):
    link: MemoryDeviceEnd

    def corrupt(self, frame: Frame) -> None:
        self.link.signal("error_frame", "protocol violation (a damaged frame)")

    def bus_off(self) -> bool:
        self.link.signal("bus_off", "bus-off")
        return True
