"""The transport kinds of software-in-the-loop runs, and their two ends: the one table.

    kind     medium  reach    host end (the controller's)             device end (the emulator's)
    serial   serial  machine  SerialLink(pty)                          PtyLink (a new pty)
    slcan    slcan   machine  CanLink("slcan", pty) (python-can's)     SlcanPtyAdapter (a new pty)
    virtual  can     process  CanLink("virtual", channel)              CanLink("virtual", channel)
    memory   can     thread   CanLink on a MemoryBus                   CanLink on a MemoryBus

On the robot the host end is the same CanLink or SerialLink, on socketcan or a UART
(:func:`cpmctl.transport.make_link`): the controller's receive path is the one it ships with.

``medium`` says what carries a frame, so how a damaged one looks (:mod:`cpmctl.emulator.outlets`).
``reach`` says who may hold the host end: the same thread (delivery happens inside ``send``, so
a lock-step run needs no waiting), another thread of the process, or another process (the pty's
path). This module imports no python-can or pyserial until a link is opened (the CLI reads it).
See docs/transports.md.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

REACHES = ("thread", "process", "machine")
SLCAN_BITRATE = 1_000_000  # bit/s: the CPM's CAN rate, as the host's slcan adapter is opened
_channel_ids = itertools.count()


def _memory_end(channel: str):
    from .can_link import CanLink
    from .memory_bus import MemoryBus

    return CanLink("memory", channel, bus=MemoryBus(channel))


def _virtual_end(channel: str):
    from .can_link import CanLink

    return CanLink("virtual", channel)


def _slcan_device(_channel: str):
    from .slcan_adapter import SlcanPtyAdapter

    return SlcanPtyAdapter()


def _slcan_host(path: str):
    from .can_link import CanLink

    return CanLink("slcan", path, bitrate=SLCAN_BITRATE, sleep_after_open=0)


def _serial_device(_channel: str):
    from .pty_link import PtyLink

    return PtyLink()


def _serial_host(path: str):
    from .serial_link import SerialLink

    return SerialLink(path)


@dataclass(frozen=True)
class TransportKind:
    """One row of the table: what the kind is and how to open each of its ends."""

    name: str
    medium: str  # "can" (frames and error frames), "slcan" (ASCII lines on a pty), "serial" (COBS + CRC on a pty)
    reach: str  # one of REACHES: who may hold the host end
    host_end: str
    device_end: str
    _device: Callable[[str], object]
    _host: Callable[[str], object]

    @property
    def pty(self) -> bool:
        """The device end is a new pty; the host opens its slave path."""
        return self.reach == "machine"

    def new_channel(self) -> str:
        """A channel name no other pair in this process uses (bus kinds)."""
        return f"cpm-pair-{os.getpid()}-{next(_channel_ids)}"

    def open_device(self, channel: str | None = None):
        """The device end, open. Bus kinds: on ``channel`` (a new one if None); pty kinds: on a
        new pty (its ``slave_path`` is the address the host opens)."""
        return self._device(channel or self.new_channel()).open()

    def address(self, device) -> str:
        """What the host opens to reach ``device``: the pty's slave path, or the bus channel."""
        return device.slave_path if self.pty else device.channel

    def open_host(self, address: str):
        """The host end, open, reaching the device end at ``address``."""
        return self._host(address).open()


KINDS: dict[str, TransportKind] = {k.name: k for k in (
    TransportKind("serial", "serial", "machine", "SerialLink on the pty's slave path",
                  "PtyLink on a new pty (COBS + CRC frames)", _serial_device, _serial_host),
    TransportKind("slcan", "slcan", "machine", "CanLink on python-can's slcan interface, on the pty",
                  "SlcanPtyAdapter on a new pty (an slcan USB-CAN adapter)", _slcan_device, _slcan_host),
    TransportKind("virtual", "can", "process", "CanLink on python-can's virtual bus",
                  "CanLink on the same virtual channel", _virtual_end, _virtual_end),
    TransportKind("memory", "can", "thread", "CanLink on a MemoryBus", "CanLink on the same MemoryBus channel",
                  _memory_end, _memory_end),
)}
IN_PROCESS = tuple(n for n, k in KINDS.items() if k.reach != "machine")  # one thread, lock-step
SERVED = tuple(n for n, k in KINDS.items() if k.reach != "thread")  # `cpmctl emulator` (its own thread)
CROSS_PROCESS = tuple(n for n, k in KINDS.items() if k.reach == "machine")
PAIR_KINDS = SERVED  # the pairs the shared link tests run over (a MemoryBus has no second thread)


def kind_of(name: str, among: tuple[str, ...] | None = None, what: str = "transport") -> TransportKind:
    """The row called ``name``; ValueError naming the choices (of ``among``, else all)."""
    choices = tuple(KINDS) if among is None else among
    if name not in choices:
        raise ValueError(f"{what} must be one of {', '.join(choices)}, got {name!r}")
    return KINDS[name]


def open_link_pair(kind: str, *, handshake_timeout: float = 2.0) -> tuple:
    """(host, device) of ``kind``, both open and connected. Close both when done."""
    k = kind_of(kind, what="open_link_pair: kind")
    device = k.open_device()
    try:
        host = k.open_host(k.address(device))
    except BaseException:
        device.close()
        raise
    if k.medium == "slcan":
        # Let the adapter read the host's open command, so frames flow both ways at once.
        deadline = time.monotonic() + handshake_timeout
        while not device.core.is_open and time.monotonic() < deadline:
            device.recv(0.01)
        if not device.core.is_open:
            host.close()
            device.close()
            raise TimeoutError(f"slcan pair: the host did not open {device.slave_path}")
    return host, device
