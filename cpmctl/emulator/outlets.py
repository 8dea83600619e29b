"""How each transport carries the device's outgoing items, including the injected damage.

    transport      SEND          CORRUPT                                  BUS_OFF
    serial (pty)   the frame     one bit flipped inside the COBS payload  (no bus: nothing)
                                 -> the host's decoder counts a CRC error
    slcan (pty)    the frame     a 't' line with a non-hex data digit      (slcan has no error
                                 -> the host's CanLink counts rx_malformed  frames: nothing)
    CAN (virtual,  the frame     a protocol-violation error frame instead  a bus-off error frame
    memory)                      (a real bus destroys a frame whose CRC fails and signals it)

The bytes of damaged frames start from the protocol's own encoding (serial framing, the slcan
adapter's line); only the damage is added here. The outlet is chosen by the transport kind's
``medium`` (:data:`cpmctl.transport.kinds.KINDS`), never by the type of the link.
"""

from __future__ import annotations

from cpmctl.emulator.faults import BUS_OFF, CORRUPT, SEND, Outgoing
from cpmctl.transport import CanLink, PtyLink, SlcanPtyAdapter
from cpmctl.transport.can_errors import CAN_ERR_BUSOFF, CAN_ERR_PROT
from firmware_protocol import Frame, encode_serial_frame


def corrupt_serial_bytes(encoded: bytes) -> bytes:
    """Flip one bit of the last COBS data byte of an encoded serial frame (delimiters kept), so
    that the frame still parses as COBS but fails its CRC."""
    buf = bytearray(encoded)
    last_data = -1
    pos = 1  # after the leading delimiter
    end = len(buf) - 1  # the trailing delimiter
    while pos < end:
        code = buf[pos]
        if code == 0:
            break
        for k in range(pos + 1, min(pos + code, end)):
            last_data = k
        pos += code
    if last_data < 0:
        raise ValueError("corrupt_serial_bytes: no data byte to damage")
    flip = 0x01 if buf[last_data] != 0x01 else 0x02  # never create a 0x00 (a delimiter)
    buf[last_data] ^= flip
    return bytes(buf)


def corrupt_slcan_line(line: bytes) -> bytes:
    """Replace the last data digit of an slcan 't' line by a non-hex character."""
    if len(line) < 7 or not line.endswith(b"\r"):
        raise ValueError("corrupt_slcan_line: not a data-frame line")
    return line[:-2] + b"G\r"


class Outlet:
    """Send the device's items over ``link``; subclasses say how damage looks on that medium."""

    def __init__(self, link):
        self.link = link
        self.counters = {"sent": 0, "corrupted": 0, "bus_off_signals": 0, "unsignalled": 0}

    def send(self, items: list[Outgoing]) -> None:
        for kind, frame in items:
            if kind == SEND:
                self.link.send(frame)
                self.counters["sent"] += 1
            elif kind == CORRUPT:
                self.counters["corrupted"] += 1
                self.corrupt(frame)
            elif kind == BUS_OFF:
                if self.bus_off():
                    self.counters["bus_off_signals"] += 1
                else:
                    self.counters["unsignalled"] += 1

    def corrupt(self, frame: Frame) -> None:
        raise NotImplementedError

    def bus_off(self) -> bool:
        """Signal bus-off if the medium can; False if it cannot (the host only sees silence)."""
        return False


class SerialOutlet(Outlet):
    link: PtyLink

    def corrupt(self, frame: Frame) -> None:
        self.link.inject_raw(corrupt_serial_bytes(encode_serial_frame(frame)))


class SlcanOutlet(Outlet):
    link: SlcanPtyAdapter

    def corrupt(self, frame: Frame) -> None:
        line = self.link.core.deliver(frame)
        if line:
            self.link.inject_raw(corrupt_slcan_line(line))


class CanOutlet(Outlet):
    link: CanLink

    def corrupt(self, frame: Frame) -> None:
        self.link.send_error_frame(CAN_ERR_PROT)

    def bus_off(self) -> bool:
        self.link.send_error_frame(CAN_ERR_BUSOFF)
        return True


OUTLETS: dict[str, type[Outlet]] = {"can": CanOutlet, "slcan": SlcanOutlet, "serial": SerialOutlet}


def make_outlet(medium: str, link) -> Outlet:
    """The outlet for the device end ``link`` of a transport whose medium is ``medium``."""
    try:
        return OUTLETS[medium](link)
    except KeyError:
        raise ValueError(f"no outlet for medium {medium!r} (known: {', '.join(OUTLETS)})") from None
