"""Transports to the firmware: links that send and receive ``firmware_protocol.Frame``.

The rest of the code never touches ``can.Message`` or raw serial bytes.

    Link             the base class (open, send, recv, close, counters, context manager)
    CanLink          any python-can interface (socketcan, slcan, virtual, ...)
    SerialLink       COBS + CRC frames over pyserial (device path, pty path, loop://)
    PtyLink          the device end of a serial link on a new pty (emulator side)
    SlcanPtyAdapter  the device end of an slcan adapter on a new pty (emulator side)
    make_link        a link from the transport config
    open_link_pair   a connected (host, device) pair: virtual, slcan or serial
"""

from .base import Link
from .can_link import CanLink
from .errors import LinkBusError, LinkClosedError, LinkOpenError
from .factory import make_link
from .pairs import PAIR_KINDS, open_link_pair
from .pty_link import PtyLink
from .serial_link import SerialLink
from .slcan_adapter import SlcanAdapterCore, SlcanPtyAdapter

__all__ = [
    "CanLink", "Link", "LinkBusError", "LinkClosedError", "LinkOpenError", "PAIR_KINDS",
    "PtyLink", "SerialLink", "SlcanAdapterCore", "SlcanPtyAdapter", "make_link", "open_link_pair",
]
