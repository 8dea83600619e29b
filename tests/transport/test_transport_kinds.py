"""The table of transport kinds and their two ends (cpmctl/transport/kinds.py, docs/transports.md),
the MemoryBus under the ``memory`` kind, a CanLink on a bus it is given, and Link.await_frames
(the lock-step pacing of the cross-process experiments)."""

from __future__ import annotations

import subprocess
import sys

import can
import pytest

from cpmctl.errors import TransportTimeout
from cpmctl.transport import CanLink, LinkBusError, LinkOpenError, SerialLink, open_link_pair
from cpmctl.transport.can_errors import CAN_ERR_BUSOFF, CAN_ERR_PROT
from cpmctl.transport.kinds import CROSS_PROCESS, IN_PROCESS, KINDS, SERVED, kind_of
from cpmctl.transport.memory_bus import MemoryBus
from firmware_protocol import Frame

pytestmark = pytest.mark.usefixtures("no_leaked_links")


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_opens_a_connected_pair_whose_host_end_is_a_robot_link(kind):
    """The host end of every SIL kind is CanLink or SerialLink: the classes the daemon opens on
    the robot (make_link), so tests and experiments receive through the shipped code."""
    host, device = open_link_pair(kind)
    try:
        assert type(host) in (CanLink, SerialLink)
        host.send(Frame(0x120, b"\x01\x02"))
        device.send(Frame(0x181, bytes(range(8))))
        assert device.recv(2.0) == Frame(0x120, b"\x01\x02")
        assert host.recv(2.0) == Frame(0x181, bytes(range(8)))
    finally:
        host.close()
        device.close()


def test_the_choices_derive_from_the_reach_of_each_kind():
    assert set(IN_PROCESS) == {"memory", "virtual"}  # delivery inside send(): one thread, lock-step
    assert set(CROSS_PROCESS) == {"serial", "slcan"}  # a pty path another process opens
    assert set(SERVED) == {"serial", "slcan", "virtual"}  # the emulator serves from its own thread
    assert {k.medium for k in KINDS.values()} == {"can", "serial", "slcan"}
    with pytest.raises(ValueError, match="transport must be one of virtual, memory, got 'serial'"):
        kind_of("serial", IN_PROCESS)


def test_the_cli_reads_the_table_without_importing_python_can():
    code = ("import sys, cpmctl.transport.kinds, cpmctl.emulator.choices; "
            "print('can' in sys.modules, 'serial' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_a_memory_bus_delivers_in_order_at_send_to_every_other_node_only():
    a, b, c = (MemoryBus("hp-test-fanout") for _ in range(3))
    other = MemoryBus("hp-test-other-channel")
    try:
        for i in range(3):
            a.send(can.Message(arbitration_id=0x100 + i, data=[i], is_extended_id=False))
        for node in (b, c):  # there at once, in order, without any wait
            assert [node.recv(0.0).arbitration_id for _ in range(3)] == [0x100, 0x101, 0x102]
            assert node.recv(0.0) is None
        assert a.recv(0.0) is None  # not its own messages
        assert other.recv(0.0) is None  # not another channel's
    finally:
        for bus in (a, b, c, other):
            bus.shutdown()


def test_a_memory_bus_refuses_to_wait_forever_and_to_send_after_shutdown():
    a, b = MemoryBus("hp-test-wait"), MemoryBus("hp-test-wait")
    with pytest.raises(can.CanOperationError, match="would wait forever"):
        b.recv(None)  # one thread: nothing can arrive while it waits
    b.shutdown()
    a.send(can.Message(arbitration_id=1, is_extended_id=False))  # nobody left on the channel: dropped
    a.shutdown()
    with pytest.raises(can.CanOperationError, match="shut down"):
        a.send(can.Message(arbitration_id=1, is_extended_id=False))


@pytest.mark.parametrize("kind", IN_PROCESS)
def test_error_frames_reach_the_host_as_counted_bus_errors_on_both_can_kinds(kind):
    """The emulator's CanOutlet damages frames with CanLink.send_error_frame (the one definition);
    the host's CanLink raises and counts them as on a real bus."""
    host, device = open_link_pair(kind)
    try:
        device.send_error_frame(CAN_ERR_PROT)
        device.send_error_frame(CAN_ERR_BUSOFF)
        with pytest.raises(LinkBusError) as first:
            host.recv(0.0)
        with pytest.raises(LinkBusError) as second:
            host.recv(0.0)
        assert (first.value.kind, second.value.kind) == ("error_frame", "bus_off")
        assert host.counters["error_frame"] == 1 and host.counters["bus_off"] == 1
        assert device.counters["tx_error_frames"] == 2
        assert host.recv(0.0) is None
    finally:
        host.close()
        device.close()


def test_a_canlink_on_a_given_bus_owns_it_and_cannot_reopen_it():
    bus = MemoryBus("hp-test-given")
    link = CanLink("memory", "hp-test-given", bus=bus).open()
    assert link.is_open and link.name == "can:memory:hp-test-given"
    link.close()
    assert bus._is_shutdown  # close() shut the bus down
    with pytest.raises(LinkOpenError, match="has been shut down"):
        link.open()


def test_await_frames_keeps_what_it_read_for_the_next_receives_in_order():
    host, device = open_link_pair("serial")
    try:
        sent = [Frame(0x300, b"\x00"), Frame(0x181, b"\x01"), Frame(0x301, b"\x02"), Frame(0x182, b"\x03")]
        for f in sent:
            device.send(f)
        host.await_frames((0x181, 0x182), timeout=2.0)
        assert host.counters["rx_frames"] == 0  # counted when received, not when awaited
        assert [host.recv(0.0) for _ in range(4)] == sent
        assert host.counters["rx_frames"] == 4
        with pytest.raises(TransportTimeout, match="no frame 0x181 within 0.05 s"):
            host.await_frames((0x181,), timeout=0.05)
    finally:
        host.close()
        device.close()


def test_the_lazy_package_exports_what_its_type_checking_block_names():
    """cpmctl.transport imports its names on first use; its TYPE_CHECKING block names the same
    ones (so type checkers and the import-graph check see the package's real dependencies)."""
    import ast
    import importlib

    import cpmctl.transport as pkg

    tree = ast.parse(open(pkg.__file__).read())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    named = {(node.module, alias.name) for node in block.body for alias in node.names}
    assert named == {(module, name) for name, module in pkg._EXPORTS.items()}
    for name, module in pkg._EXPORTS.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(f"cpmctl.transport.{module}"), name)
