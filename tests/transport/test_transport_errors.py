"""Error injection per transport, with recovery and exact counters: corrupt bytes, truncated
frames, unknown ids and garbage bursts on the serial and slcan lines; error frames, bus-off,
error-passive, foreign frames and transmit failures on CAN; devices that are missing or vanish.
"""

from __future__ import annotations

import errno
import os
import socket

import can
import pytest

import firmware_protocol as fp
from cpmctl.errors import BusError, TransportError
from cpmctl.transport import CanLink, Link, LinkBusError, LinkOpenError, SerialLink, open_link_pair
from cpmctl.transport.can_errors import CAN_ERR_BUSOFF, CAN_ERR_CRTL, CAN_ERR_PROT
from firmware_protocol import Frame
from firmware_protocol.framing import encode_serial_frame

pytestmark = pytest.mark.usefixtures("no_leaked_links")


def _hb(n: int) -> Frame:
    return fp.encode(fp.Heartbeat(n))


def _receive_all(link, timeout=0.3):
    out = []
    while (frame := link.recv(timeout)) is not None:
        out.append(frame)
    return out


UNKNOWN = Frame(0x7A3, b"\x01\x02")


# --- serial -----------------------------------------------------------------------------------
def test_serial_line_noise_is_dropped_counted_and_recovered_from():
    host, device = open_link_pair("serial")
    with host, device:
        wire = encode_serial_frame(fp.encode(fp.VoltageCommand(5, (1.0, -2.0, 0.004, -32.768))))
        assert len(wire) == 15
        flipped = bytearray(wire)
        flipped[4] ^= 0x10  # a data byte: the CRC catches it
        device.inject_raw(bytes(flipped))
        device.send(_hb(1))
        device.inject_raw(wire[:-4])  # truncated: the next frame's delimiter ends it
        device.send(_hb(2))
        device.inject_raw(b"\xaa" * 500)  # a garbage burst without delimiters
        device.send(_hb(3))
        device.inject_raw(b"\x00\x05\x11\x00")  # a COBS code running past the end
        device.send(UNKNOWN)
        device.send(_hb(4))
        got = _receive_all(host)
        assert got == [_hb(1), _hb(2), _hb(3), UNKNOWN, _hb(4)]
        c = host.counters
        assert (c["crc_error"], c["cobs_error"], c["oversize"], c["short_frame"],
                c["bad_header"]) == (1, 2, 1, 0, 0)
        assert c["bytes_dropped"] == 13 + 10 + 500 + 2
        assert c["rx_frames"] == 5
        dec = fp.CountingDecoder()
        assert [dec.decode(f) for f in got] == [fp.Heartbeat(1), fp.Heartbeat(2),
                                                fp.Heartbeat(3), None, fp.Heartbeat(4)]
        assert dec.counters["unknown_id"] == 1


def test_serial_device_that_vanishes_raises_a_counted_bus_error():
    host, device = open_link_pair("serial")
    with host:
        device.close()
        with pytest.raises(LinkBusError) as err:
            for _ in range(10):
                host.recv(0.2)
        assert err.value.kind == "rx_error" and host.counters["rx_error"] == 1
        assert isinstance(err.value, BusError)



def test_a_serial_poll_of_an_empty_pty_is_one_read_and_a_hang_up_is_seen_by_a_poll(monkeypatch):
    """The control loop polls (timeout 0) every cycle. On a tty with VMIN = 1 a non-blocking read(2)
    says "nothing yet" (EAGAIN) and "hung up" (0 bytes) apart, so a poll needs no select(2)."""
    import select as select_module

    host, device = open_link_pair("serial")
    with host:
        try:
            selects, reads, real_select, real_read = [], [], select_module.select, os.read
            monkeypatch.setattr(select_module, "select", lambda *a: selects.append(a) or real_select(*a))
            monkeypatch.setattr(os, "read", lambda fd, n: reads.append(fd) or real_read(fd, n))
            for _ in range(20):
                assert host.recv(0.0) is None
            monkeypatch.undo()
            assert len(reads) == 20 and selects == []
            device.send(_hb(3))
            assert host.recv(1.0) == _hb(3)  # a wait still waits for bytes
        finally:
            device.close()
        with pytest.raises(LinkBusError) as err:
            host.recv(0.0)
        assert err.value.kind == "rx_error" and host.counters["rx_error"] == 1

def test_serial_loop_url_works():
    with SerialLink("loop://") as link:
        link.send(_hb(9))
        assert link.recv(1.0) == _hb(9)
        assert link.recv(0.01) is None


# --- slcan ------------------------------------------------------------------------------------
def test_slcan_poll_does_not_stop_at_an_acknowledgement_line():
    """A poll (timeout 0) that meets the adapter's 'z' transmit acknowledgements must go on to the
    frames waiting behind them: python-can returns None for such a line as for no data, and a
    control loop that drains until None once fell 50 cycles behind over slcan that way."""
    host, adapter = open_link_pair("slcan")
    with host, adapter:
        for n in range(1, 6):
            adapter.inject_raw(b"z\r")
            adapter.send(_hb(n))
        assert host.recv(1.0) == _hb(1)  # all of it has arrived
        got = []
        while (frame := host.recv(0.0)) is not None:
            got.append(frame)
        assert got == [_hb(n) for n in range(2, 6)]


def test_slcan_line_noise_is_dropped_counted_and_recovered_from():
    host, adapter = open_link_pair("slcan")
    with host, adapter:
        adapter.inject_raw(b"t11G8" + b"01" * 8 + b"\r")  # not hex: python-can cannot parse
        adapter.send(_hb(1))
        adapter.inject_raw(b"t1108" + b"0102" + b"\r")  # truncated: DLC 8, 2 data bytes
        adapter.send(_hb(2))
        adapter.inject_raw(b"qwerty" * 50 + b"\r")  # garbage python-can ignores (uncounted)
        adapter.send(_hb(3))
        adapter.inject_raw(b"t7A3" + b"2" + b"0102\r")  # an unknown id, well formed
        adapter.inject_raw(b"T0000011110\r")  # extended frame with a bad data field
        adapter.inject_raw(b"r1230\r")  # a remote frame: not ours
        adapter.send(_hb(4))
        got = _receive_all(host)
        assert got == [_hb(1), _hb(2), _hb(3), UNKNOWN, _hb(4)]
        c = host.counters
        assert (c["rx_malformed"], c["rx_foreign"], c["rx_frames"]) == (3, 1, 5)


def test_slcan_adapter_drops_frames_while_the_host_channel_is_closed():
    host, adapter = open_link_pair("slcan")
    with adapter:
        host.close()  # python-can sends "C"
        while adapter.core.is_open:
            adapter.recv(0.05)
        adapter.send(_hb(1))
        assert adapter.counters["dropped_closed"] == 1
        assert adapter.counters["delivered"] == 0


def test_slcan_version_query_is_answered_by_the_adapter():
    adapter = SlcanAdapterOnThread()
    with adapter:
        bus = can.Bus(interface="slcan", channel=adapter.link.slave_path, sleep_after_open=0)
        try:
            assert bus.get_version(2.0) == (10, 13)
            assert bus.get_serial_number(2.0) == "CPM1"
        finally:
            bus.shutdown()


class SlcanAdapterOnThread:
    """An adapter whose recv loop runs in a thread, so blocking host queries get answers."""

    def __init__(self):
        import threading

        from cpmctl.transport import SlcanPtyAdapter

        self.link = SlcanPtyAdapter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.link.recv(0.01)

    def __enter__(self):
        self.link.open()
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(2.0)
        self.link.close()


# --- a peer that stops reading: typed errors, no hang, no silent loss --------------------------
def _flood(link, limit=200_000):
    """Send heartbeats until the link refuses one; return (frames sent, the error)."""
    for n in range(limit):
        try:
            link.send(_hb(n % 256))
        except LinkBusError as err:
            return n, err
    raise AssertionError(f"{link.name}: {limit} frames went into a peer that does not read")


@pytest.mark.parametrize("kind", ["serial", "slcan"])
def test_device_to_a_host_that_stops_reading(kind):
    host, device = open_link_pair(kind)
    with host, device:
        device.write_timeout = 0.02
        sent, err = _flood(device)
        assert err.kind == "tx_buffer_full" and device.counters["tx_buffer_full"] == 1
        got = _receive_all(host, 0.3)
        expected = [_hb(n % 256) for n in range(sent)]
        # Everything accepted arrived in order. The refused frame may be half on the wire: it is
        # then dropped by the receiver, or (slcan, cut just before its CR) arrives complete.
        assert got in (expected, expected + [_hb(sent % 256)])
        device.send(_hb(1))
        assert host.recv(1.0) == _hb(1)  # the line recovered
        assert host.recv(0.1) is None


@pytest.mark.parametrize("kind", ["serial", "slcan"])
def test_host_to_a_device_that_stops_reading(kind):
    host, device = open_link_pair(kind)
    with host, device:
        if kind == "serial":
            host.write_timeout = 0.02
        else:
            host.send_timeout = 0.02
        sent, err = _flood(host)
        assert err.kind == "tx_buffer_full" and host.counters["tx_buffer_full"] == 1
        got = _receive_all(device, 0.3)
        expected = [_hb(n % 256) for n in range(sent)]
        assert got[:sent] == expected and len(got) <= sent + 1
        host.send(_hb(7))  # the line recovered: a stub the refused frame left is dropped, not glued on
        assert _receive_all(device, 0.3) == [_hb(7)]


# --- CAN: error frames, foreign frames (virtual bus) ------------------------------------------
def _inject(channel, *messages):
    """Put ``messages`` on a virtual bus channel from a third node (python-can's own Bus)."""
    injector = can.Bus(interface="virtual", channel=channel)
    try:
        for msg in messages:
            injector.send(msg)
    finally:
        injector.shutdown()


def test_can_error_frames_raise_typed_counted_errors_and_the_link_recovers():
    host, device = open_link_pair("virtual")
    with host, device:
        _inject(host.channel,
                can.Message(is_error_frame=True, arbitration_id=CAN_ERR_BUSOFF, dlc=8, data=bytes(8)),
                can.Message(is_error_frame=True, arbitration_id=CAN_ERR_CRTL, dlc=8,
                            data=bytes([0, 0x20, 0, 0, 0, 0, 0, 0])),  # tx passive
                can.Message(is_error_frame=True, arbitration_id=CAN_ERR_PROT, dlc=8, data=bytes(8)),
                can.Message(arbitration_id=0x110, is_extended_id=True, data=b"\x01"),
                can.Message(arbitration_id=0x110, is_extended_id=False, is_remote_frame=True, dlc=8),
                can.Message(arbitration_id=0x110, is_extended_id=False, is_fd=True, data=bytes(12)))
        device.send(_hb(1))
        kinds = []
        for _ in range(3):
            with pytest.raises(LinkBusError) as err:
                host.recv(1.0)
            kinds.append(err.value.kind)
        assert kinds == ["bus_off", "error_passive", "error_frame"]
        assert err.value.detail == "protocol violation"
        assert host.recv(1.0) == _hb(1)  # still open and receiving
        c = host.counters
        assert (c["bus_off"], c["error_passive"], c["error_frame"], c["rx_foreign"],
                c["rx_frames"]) == (1, 1, 1, 3, 1)


def test_can_bus_error_messages_name_link_kind_and_detail():
    host, device = open_link_pair("virtual")
    with host, device:
        _inject(host.channel, can.Message(is_error_frame=True, arbitration_id=CAN_ERR_BUSOFF, dlc=8, data=bytes(8)))
        with pytest.raises(BusError, match=r"^can:virtual:cpm-pair-.*: bus off: bus-off \(#1\)$"):
            host.recv(1.0)


def test_send_error_frame_injects_bus_events_for_the_peer():
    host, device = open_link_pair("virtual")
    with host, device:
        device.send_error_frame(CAN_ERR_BUSOFF)
        device.send_error_frame(CAN_ERR_CRTL, bytes([0, 0x10, 0, 0, 0, 0, 0, 0]))
        with pytest.raises(LinkBusError, match="bus off"):
            host.recv(1.0)
        with pytest.raises(LinkBusError, match="error passive: controller, rx error-passive"):
            host.recv(1.0)
        assert device.counters["tx_error_frames"] == 2 and device.counters["tx_frames"] == 0
        assert (host.counters["bus_off"], host.counters["error_passive"]) == (1, 1)


class _FakeBus:
    """Stands in for a python-can bus whose driver fails the way real ones do."""

    def __init__(self, send_error=None, recv_error=None, **_):
        self.send_error = send_error
        self.recv_error = recv_error

    def send(self, msg, timeout=None):
        if self.send_error:
            raise self.send_error

    def recv(self, timeout=None):
        if self.recv_error:
            raise self.recv_error
        return None

    def shutdown(self):
        pass


@pytest.mark.parametrize("error,kind", [
    (can.CanOperationError("Failed to transmit: No buffer space available", errno.ENOBUFS),
     "tx_buffer_full"),
    (can.CanOperationError("Transmit buffer full"), "tx_buffer_full"),  # socketcan, timed out
    (can.CanOperationError("Could not send message to one or more recipients"), "tx_error"),
    (OSError(errno.ENOBUFS, "No buffer space available"), "tx_buffer_full"),
])
def test_can_transmit_failures_raise_typed_counted_errors(monkeypatch, error, kind):
    monkeypatch.setattr(can, "Bus", lambda **kw: _FakeBus(send_error=error))
    with CanLink("socketcan", "can9") as link:
        for n in (1, 2):
            with pytest.raises(LinkBusError) as err:
                link.send(_hb(1))
            assert err.value.kind == kind and err.value.count == n
        assert link.counters[kind] == 2 and link.counters["tx_frames"] == 0
        assert isinstance(err.value, BusError) and isinstance(err.value, TransportError)


def test_can_receive_failure_raises_a_typed_counted_error(monkeypatch):
    monkeypatch.setattr(can, "Bus", lambda **kw: _FakeBus(
        recv_error=can.CanOperationError("Error receiving: Network is down", errno.ENETDOWN)))
    with CanLink("socketcan", "can9") as link:
        with pytest.raises(LinkBusError, match="rx error: receive failed: .*Network is down"):
            link.recv(0.01)
        assert link.counters["rx_error"] == 1


def test_can_full_receiver_queue_on_the_virtual_bus_is_a_tx_error():
    channel = "cpm-full-queue"
    with CanLink("virtual", channel, rx_queue_size=1) as device, \
            CanLink("virtual", channel, send_timeout=0.01) as host:
        host.send(_hb(1))
        with pytest.raises(LinkBusError) as err:
            host.send(_hb(2))  # the device has not read the first one
        assert err.value.kind == "tx_error"
        assert device.recv(0.5) == _hb(1)
        host.send(_hb(3))
        assert device.recv(0.5) == _hb(3)
        assert host.counters["tx_error"] == 1 and host.counters["tx_frames"] == 2


# --- missing devices --------------------------------------------------------------------------
@pytest.mark.parametrize("make,needle", [
    (lambda: SerialLink("/dev/ttyNOPE-cpm0"), "/dev/ttyNOPE-cpm0"),
    (lambda: CanLink("slcan", "/dev/ttyNOPE-cpm1", sleep_after_open=0), "/dev/ttyNOPE-cpm1"),
    (lambda: CanLink("socketcan", "cpmnope0"), "cpmnope0"),
    (lambda: CanLink("no-such-interface", "x"), "no-such-interface"),
])
def test_opening_a_missing_device_names_it(make, needle):
    link = make()
    with pytest.raises(LinkOpenError) as err:
        link.open()
    assert needle in str(err.value) and "cannot open" in str(err.value)
    assert needle in err.value.target
    assert isinstance(err.value, TransportError) and isinstance(err.value, OSError)
    assert not link.is_open and link not in Link.open_links()


@pytest.mark.parametrize("error_class,data,kind,detail", [
    (0x040, bytes(8), "bus_off", "bus-off"),
    (0x004, bytes([0, 0x10, 0, 0, 0, 0, 0, 0]), "error_passive", "controller, rx error-passive"),
    (0x004, bytes([0, 0x08, 0, 0, 0, 0, 0, 0]), "error_frame", "controller, tx warning"),
    (0x004 | 0x040, bytes([0, 0x20, 0, 0, 0, 0, 0, 0]), "bus_off",
     "controller, bus-off, tx error-passive"),
    (0x020, bytes(8), "error_frame", "no ack"),
    (0x008 | 0x080, bytes(8), "error_frame", "protocol violation, bus error"),
    (0x100, bytes(8), "error_frame", "controller restarted"),
    (0x000, b"", "error_frame", "error class 0x0"),
])
def test_error_frame_classification_follows_linux_can_error_h(error_class, data, kind, detail):
    from cpmctl.transport.can_errors import classify_error_frame

    assert classify_error_frame(error_class, data) == (kind, detail)


def test_serial_socket_url_waits_instead_of_spinning(monkeypatch):
    """pyserial's socket:// descriptor is a non-blocking socket (no data is EAGAIN): a receive
    with a timeout must wait in select(2), not call read(2) in a loop until it expires."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    reads = []
    real_read = os.read
    try:
        with SerialLink(f"socket://127.0.0.1:{srv.getsockname()[1]}") as link:
            monkeypatch.setattr(os, "read", lambda fd, n: reads.append(fd) or real_read(fd, n))
            assert link.recv(0.1) is None
            monkeypatch.undo()
    finally:
        srv.close()
    assert 1 <= len(reads) <= 4, len(reads)  # a spin made ~10^5 reads in 0.1 s
