"""Shared transport tests, run over every transport: a python-can virtual bus, python-can's slcan
interface on a pty with our adapter at the far end, and a serial pty pair. Every message type
round-trips both ways, bytes unchanged; unknown ids pass the link and are counted by the
decoder; timeouts, closed links and leaks behave."""

from __future__ import annotations

import math
import threading

import pytest

import firmware_protocol as fp
from cpmctl.errors import TransportError, TransportTimeout
from cpmctl.transport import PAIR_KINDS, Link, LinkClosedError, open_link_pair
from firmware_protocol import CommandCode, CommandResult, DeviceState, Fault, Frame

pytestmark = pytest.mark.usefixtures("no_leaked_links")


@pytest.fixture(params=PAIR_KINDS)
def pair(request):
    host, device = open_link_pair(request.param)
    yield host, device
    host.close()
    device.close()


ALL_MESSAGES = [
    fp.VoltageCommand(0, (0.0, 0.0, 0.0, 0.0)),
    fp.VoltageCommand(77, (12.0, -12.0, 0.5, -3.3)),
    fp.EncoderA(77, DeviceState.ENABLED, 3.0, 0.12, False, True, False, False),
    fp.EncoderB(77, DeviceState.ENABLED, 0.13, -0.01, False, False, True, False),
    fp.Status(DeviceState.FAULT, Fault.WATCHDOG, True, 76, CommandResult.OK, 2, 0, 0, 5),
    fp.DeviceCommand(CommandCode.ENABLE),
    fp.DeviceCommand(CommandCode.DISABLE),
    fp.DeviceCommand(CommandCode.CLEAR_FAULT),
    fp.DeviceCommand(CommandCode.ESTOP),
    fp.WatchdogConfig(0.05),
    fp.StatusRequest(),
    fp.Heartbeat(200),
    fp.VersionRequest(),
    fp.VersionAnswer(1, 0, 42),
]


def _receive(link, n, timeout=2.0):
    out = []
    while len(out) < n:
        frame = link.recv(timeout)
        assert frame is not None, f"{link.name}: got {len(out)} of {n} frames"
        out.append(frame)
    return out


def test_every_message_type_round_trips_host_to_device(pair):
    host, device = pair
    frames = [fp.encode(m) for m in ALL_MESSAGES]
    for f in frames:
        host.send(f)
    got = _receive(device, len(frames))
    assert got == frames
    assert [type(fp.decode(f)) for f in got] == [type(m) for m in ALL_MESSAGES]
    assert host.counters["tx_frames"] == len(frames)
    assert device.counters["rx_frames"] == len(frames)
    assert device.recv(0.05) is None  # nothing else arrived


def test_every_message_type_round_trips_device_to_host(pair):
    host, device = pair
    frames = [fp.encode(m) for m in ALL_MESSAGES]
    for f in frames:
        device.send(f)
    assert _receive(host, len(frames)) == frames
    assert host.recv(0.05) is None


def test_frames_of_every_length_and_extreme_ids(pair):
    host, device = pair
    frames = [Frame(0x000, b""), Frame(0x7FF, b"\xff" * 8), Frame(0x001, b"\x00" * 8),
              Frame(0x123, bytes(range(1, 6)))]
    for f in frames:
        host.send(f)
    assert _receive(device, len(frames)) == frames


def test_unknown_ids_pass_the_link_and_are_counted_by_the_decoder(pair):
    host, device = pair
    dec = fp.CountingDecoder()
    sent = [Frame(0x7A3, b"\x01\x02"), fp.encode(fp.Heartbeat(1)), Frame(0x055, b""),
            fp.encode(fp.Heartbeat(2))]
    for f in sent:
        device.send(f)
    msgs = [dec.decode(f) for f in _receive(host, len(sent))]
    assert msgs == [None, fp.Heartbeat(1), None, fp.Heartbeat(2)]
    assert dec.counters == {"decoded": 2, "unknown_id": 2, "bad_length": 0, "bad_value": 0}


def test_decoded_values_survive_the_link(pair):
    host, device = pair
    cmd = fp.VoltageCommand(9, (1.2341, -5.6771, 0.0, 32.0))
    host.send(fp.encode(cmd))
    got = fp.decode(device.recv(2.0))
    assert got.seq == 9
    assert all(math.isclose(a, b, abs_tol=fp.VOLTAGE_LSB / 2) for a, b in zip(got.u, cmd.u,
                                                                               strict=True))


def test_recv_timeout_returns_none_and_recv_or_raise_raises(pair):
    host, _ = pair
    assert host.recv(0.0) is None
    assert host.recv(0.02) is None
    with pytest.raises(TransportTimeout, match=r"no frame within 0\.02 s"):
        host.recv_or_raise(0.02)
    with pytest.raises(ValueError, match="timeout"):
        host.recv(-1.0)


def test_blocking_recv_wakes_when_a_frame_arrives(pair):
    host, device = pair
    got = []
    t = threading.Thread(target=lambda: got.append(device.recv(None)))
    t.start()
    host.send(fp.encode(fp.Heartbeat(3)))
    t.join(5.0)
    assert not t.is_alive() and got == [fp.encode(fp.Heartbeat(3))]


def test_closed_link_refuses_use_and_close_is_idempotent(pair):
    host, _ = pair
    host.close()
    host.close()
    assert not host.is_open
    with pytest.raises(LinkClosedError, match="not open"):
        host.send(fp.encode(fp.Heartbeat(1)))
    with pytest.raises(TransportError):
        host.recv(0.0)


def test_send_takes_only_frames(pair):
    host, _ = pair
    with pytest.raises(TypeError, match="Frame"):
        host.send(b"\x01\x02")


@pytest.mark.parametrize("kind", PAIR_KINDS)
def test_context_manager_closes_and_leaves_no_open_link(kind):
    host, device = open_link_pair(kind)
    with host, device:
        assert host.is_open and device.is_open
        assert host in Link.open_links()
    assert not host.is_open and not device.is_open
    assert host not in Link.open_links() and device not in Link.open_links()
