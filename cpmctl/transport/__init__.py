"""Transports to the firmware: links that send and receive ``firmware_protocol.Frame``.

The rest of the code never touches ``can.Message`` or raw serial bytes.

    Link             the base class (open, send, recv, close, counters, context manager)
    CanLink          any python-can interface (socketcan, slcan, virtual, a MemoryBus, ...)
    SerialLink       COBS + CRC frames over pyserial (device path, pty path, loop://)
    PtyLink          the device end of a serial link on a new pty (emulator side)
    SlcanPtyAdapter  the device end of an slcan adapter on a new pty (emulator side)
    make_link        a link from the transport config
    KINDS            the transport kinds of SIL runs and their two ends (kinds.py)
    open_link_pair   a connected (host, device) pair of a kind

The names are imported on first use, so that ``cpmctl.transport.kinds`` (read by the CLI's
argument parsers) does not pull in python-can and pyserial.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names of _EXPORTS, for type checkers and tools/import_graph.py
    from .base import Link as Link
    from .can_link import CanLink as CanLink
    from .errors import LinkBusError as LinkBusError
    from .errors import LinkClosedError as LinkClosedError
    from .errors import LinkOpenError as LinkOpenError
    from .factory import make_link as make_link
    from .kinds import KINDS as KINDS
    from .kinds import PAIR_KINDS as PAIR_KINDS
    from .kinds import open_link_pair as open_link_pair
    from .pty_link import PtyLink as PtyLink
    from .serial_link import SerialLink as SerialLink
    from .slcan_adapter import SlcanAdapterCore as SlcanAdapterCore
    from .slcan_adapter import SlcanPtyAdapter as SlcanPtyAdapter

_EXPORTS = {
    "Link": "base", "CanLink": "can_link", "LinkBusError": "errors", "LinkClosedError": "errors",
    "LinkOpenError": "errors", "make_link": "factory", "KINDS": "kinds", "PAIR_KINDS": "kinds",
    "open_link_pair": "kinds", "PtyLink": "pty_link", "SerialLink": "serial_link",
    "SlcanAdapterCore": "slcan_adapter", "SlcanPtyAdapter": "slcan_adapter",
}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
