"""Connected pairs of links, host end and device end, for software-in-the-loop runs and tests.

    virtual  two python-can ``virtual`` buses on one channel (one process)
    slcan    python-can ``slcan`` on a pty (host) <-> :class:`SlcanPtyAdapter` (device)
    serial   :class:`SerialLink` on a pty (host) <-> :class:`PtyLink` (device)
"""

from __future__ import annotations

import itertools
import os
import time

from .base import Link
from .can_link import CanLink
from .pty_link import PtyLink
from .serial_link import SerialLink
from .slcan_adapter import SlcanPtyAdapter

PAIR_KINDS = ("virtual", "slcan", "serial")
_channel_ids = itertools.count()


def open_link_pair(kind: str, *, handshake_timeout: float = 2.0) -> tuple[Link, Link]:
    """(host, device), both open. Close both when done."""
    if kind == "virtual":
        channel = f"cpm-pair-{os.getpid()}-{next(_channel_ids)}"
        device = CanLink("virtual", channel).open()
        try:
            return CanLink("virtual", channel).open(), device
        except BaseException:
            device.close()
            raise
    if kind == "slcan":
        adapter = SlcanPtyAdapter().open()
        try:
            host = CanLink("slcan", adapter.slave_path, sleep_after_open=0).open()
        except BaseException:
            adapter.close()
            raise
        # Let the adapter read the host's open command, so frames flow both ways at once.
        deadline = time.monotonic() + handshake_timeout
        while not adapter.core.is_open and time.monotonic() < deadline:
            adapter.recv(0.01)
        if not adapter.core.is_open:
            host.close()
            adapter.close()
            raise TimeoutError(f"slcan pair: the host did not open {adapter.slave_path}")
        return host, adapter
    if kind == "serial":
        device = PtyLink().open()
        try:
            return SerialLink(device.slave_path).open(), device
        except BaseException:
            device.close()
            raise
    raise ValueError(f"open_link_pair: kind must be one of {PAIR_KINDS}, got {kind!r}")
