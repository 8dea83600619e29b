"""Link.recv_ready, the control cycle's read: every frame that has arrived, in order, counted and
tapped, without waiting; on a byte stream (serial) in one read(2). And FirmwareSession.receive
keeps the frames that came before an error."""

from __future__ import annotations

import os
import select
import time

import pytest

import firmware_protocol as fp
from cpmctl.runtime.firmware_session import FirmwareSession
from cpmctl.transport import LinkBusError, open_link_pair
from cpmctl.transport.kinds import KINDS

pytestmark = pytest.mark.usefixtures("no_leaked_links")


def _hb(n: int) -> fp.Frame:
    return fp.encode(fp.Heartbeat(n))


def _until_arrived(host, n: int, timeout: float = 2.0) -> list:
    """Wait until ``n`` frames can be taken (await_frames keeps them for the next receive)."""
    out: list = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        host.recv_ready(out, 64)
        time.sleep(0.002)
    return out


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_recv_ready_takes_what_arrived_in_order_counted_and_tapped(kind):
    host, device = open_link_pair(kind)
    with host, device:
        seen = []
        host.tap = lambda frame, sent: seen.append((frame, sent))
        for n in range(1, 6):
            device.send(_hb(n))
        out = _until_arrived(host, 5)
        assert out == [_hb(n) for n in range(1, 6)]
        assert seen == [(f, False) for f in out] and host.counters["rx_frames"] == 5
        more: list = []
        host.recv_ready(more, 64)  # nothing new: returns at once, empty
        assert more == []


@pytest.mark.parametrize("kind", ["serial", "slcan"])
def test_a_cycle_read_is_one_read_however_many_frames_wait(monkeypatch, kind):
    host, device = open_link_pair(kind)
    with host, device:
        fd = host._fd if kind == "serial" else host._wait_fd
        if kind == "slcan":
            assert host.slcan_batched
        for n in range(1, 4):
            device.send(_hb(n))
        assert select.select([fd], [], [], 2.0)[0]
        time.sleep(0.05)  # all three are in the tty
        reads, real_read = [], os.read
        monkeypatch.setattr(os, "read", lambda fd, k: reads.append(fd) or real_read(fd, k))
        out: list = []
        host.recv_ready(out, 64)
        monkeypatch.undo()
        assert out == [_hb(1), _hb(2), _hb(3)] and len(reads) == 1
        host.recv_ready(out, 64)  # the bound ends with the call: the next one reads again
        device.send(_hb(4))
        assert _until_arrived(host, 1) == [_hb(4)]


def test_recv_ready_stops_at_max_frames_and_the_rest_comes_next():
    host, device = open_link_pair("serial")
    with host, device:
        for n in range(1, 6):
            device.send(_hb(n))
        assert select.select([host._fd], [], [], 2.0)[0]
        time.sleep(0.05)
        first: list = []
        host.recv_ready(first, 2)
        rest = _until_arrived(host, 3)
        assert first == [_hb(1), _hb(2)] and rest == [_hb(3), _hb(4), _hb(5)]
        assert host.counters["rx_frames"] == 5


class _FramesThenError:
    """A link whose cycle read brings frames and then a bus event (a CAN error frame behind them)."""

    name = "fake"

    def __init__(self, frames, error):
        self.frames, self.error = frames, error

    def recv_ready(self, out, max_frames):
        out.extend(self.frames)
        raise self.error


def test_the_frames_before_an_error_are_still_taken():
    seq = 7
    a = fp.encode(fp.EncoderA(seq, fp.DeviceState.ENABLED, 0.5, 0.1))
    b = fp.encode(fp.EncoderB(seq, fp.DeviceState.ENABLED, 0.12, 0.13))
    fw = FirmwareSession(_FramesThenError([a, b], LinkBusError("fake", "bus_off", "bus-off", 1)))
    cyc = fw.receive(1.0)
    assert cyc is not None and cyc.seq == seq and cyc.position[0] == pytest.approx(0.5, abs=1e-4)  # the wire resolution
    assert fw.bus_error and "bus-off" in fw.bus_error and fw.link_error is None
    fw = FirmwareSession(_FramesThenError([a, b], LinkBusError("fake", "rx_error", "read failed", 1)))
    assert fw.receive(1.0) is not None and fw.link_error and fw.bus_error is None


def test_the_slcan_line_the_link_writes_is_the_one_python_can_writes():
    """The batched slcan send formats the line itself (one write(2), no drain): it must be byte for
    byte what python-can's own slcan send puts on the port, for every data length."""
    import can

    from cpmctl.transport.slcan_adapter import data_frame_line

    bus = can.Bus(interface="slcan", channel="loop://", sleep_after_open=0)
    try:
        port = bus.serialPortOrig
        port.read(port.in_waiting)  # the open command
        for can_id, data in ((0x000, b""), (0x123, b"\x00"), (0x310, bytes(range(8))), (0x7FF, b"\xff\xa5\x0f")):
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            written = port.read(port.in_waiting)
            assert written == data_frame_line(fp.Frame(can_id, data)), (hex(can_id), written)
    finally:
        bus.shutdown()


def test_the_slcan_send_is_one_write(monkeypatch):
    host, adapter = open_link_pair("slcan")
    with host, adapter:
        import termios

        writes, others, real_write = [], [], os.write
        monkeypatch.setattr(os, "write", lambda fd, b: writes.append(bytes(b)) or real_write(fd, b))
        monkeypatch.setattr(select, "select", lambda *a: others.append("select") or ([], [], []))
        monkeypatch.setattr(termios, "tcdrain", lambda fd: others.append("tcdrain"))
        host.send(_hb(5))
        monkeypatch.undo()
        assert writes == [b"t%03X1%02X\r" % (_hb(5).can_id, 5)] and others == []
        assert _until_arrived(adapter, 1) == [_hb(5)]
