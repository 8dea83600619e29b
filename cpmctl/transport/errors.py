"""Typed transport errors. All derive from :mod:`cpmctl.errors` (TransportError, TransportTimeout,
BusError), so callers may catch the general class; the subclasses carry what went wrong.

    TransportError(OSError)
     +-- LinkOpenError        the device or bus could not be opened (names the path / channel)
     +-- LinkClosedError      send / recv on a link that is not open
     +-- TransportTimeout     nothing arrived in time (Link.recv_or_raise)
     +-- BusError
          +-- LinkBusError    a counted bus event: CAN error frame, error-passive, bus-off,
                              full transmit queue (ENOBUFS), a failed read or write
"""

from __future__ import annotations

from cpmctl.errors import BusError, TransportError


class LinkOpenError(TransportError):
    """Opening the link failed. ``target`` is the device path, URL or interface:channel."""

    def __init__(self, target: str, reason: str):
        self.target = target
        self.reason = reason
        super().__init__(f"{target}: cannot open: {reason}")


class LinkClosedError(TransportError):
    """The link is not open."""

    def __init__(self, name: str, action: str):
        super().__init__(f"{name}: cannot {action}: the link is not open")


class LinkBusError(BusError):
    """A bus or line event the link counted under ``counter`` before raising this.

    ``kind`` is one of ``error_frame``, ``error_passive``, ``bus_off``, ``tx_buffer_full``,
    ``tx_error``, ``rx_error``. The link stays open; the caller decides whether to go on.
    """

    def __init__(self, name: str, kind: str, detail: str, count: int):
        self.link = name
        self.kind = kind
        self.detail = detail
        self.count = count
        super().__init__(f"{name}: {kind.replace('_', ' ')}: {detail} (#{count})")
