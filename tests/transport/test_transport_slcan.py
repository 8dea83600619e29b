"""The slcan adapter core against hand-written LAWICEL command strings."""

from __future__ import annotations

import pytest

from cpmctl.transport import SlcanAdapterCore
from firmware_protocol import Frame


@pytest.fixture
def core():
    c = SlcanAdapterCore()
    reply, frames = c.feed(b"O\r")
    assert (reply, frames) == (b"\r", [])
    return c


def test_python_can_open_sequence_with_a_bitrate():
    # python-can's slcanBus(bitrate=1_000_000) writes C, S8, an empty line (no FD rate), O
    c = SlcanAdapterCore()
    reply, frames = c.feed(b"C\rS8\r\rO\r")
    assert reply == b"\r\r\r\r" and frames == []
    assert c.is_open and c.bitrate_code == 8 and not c.listen_only


def test_transmit_standard_frames(core):
    reply, frames = core.feed(b"t1108" + b"0102030405060708" + b"\r" + b"t3000\r" + b"t7FF1aB\r")
    assert reply == b"z\rz\rz\r"
    assert frames == [Frame(0x110, bytes(range(1, 9))), Frame(0x300, b""), Frame(0x7FF, b"\xab")]
    assert core.counters["host_frames"] == 3


def test_commands_split_across_reads(core):
    got = []
    replies = b""
    for chunk in (b"t11", b"02", b"AB", b"CD\rt0", b"100\r"):
        reply, frames = core.feed(chunk)
        replies += reply
        got += frames
    assert replies == b"z\rz\r"
    assert got == [Frame(0x110, b"\xab\xcd"), Frame(0x010, b"")]


@pytest.mark.parametrize("line", [
    b"t12\r",  # too short
    b"t1239\r",  # length 9
    b"t1232010\r",  # odd number of hex digits for 2 bytes
    b"t12320102FF\r",  # more data than the length says
    b"tGGG0\r",  # id not hex
    b"t8000\r",  # id 0x800 does not fit 11 bits
    b"t1231ZZ\r",  # data not hex
    b"S9\r",  # no such bitrate code (python-can's 83.3k code is S9; we accept 0..8)
    b"Q\r",
    b"?\r",
])
def test_malformed_commands_get_a_bell_and_are_counted(core, line):
    reply, frames = core.feed(line)
    assert (reply, frames) == (b"\a", [])
    assert core.counters["bad_command"] == 1


@pytest.mark.parametrize("line", [b"T0000011110\r", b"r1230\r", b"R000001230\r", b"Y2\r",
                                  b"d1230\r"])
def test_extended_remote_and_fd_are_refused_as_unsupported(core, line):
    assert core.feed(line) == (b"\a", [])
    assert core.counters["unsupported"] == 1


def test_transmit_refused_while_closed_or_listen_only():
    c = SlcanAdapterCore()
    assert c.feed(b"t0101AA\r") == (b"\a", [])
    assert c.feed(b"L\rt0101AA\r") == (b"\r\a", [])
    assert c.listen_only
    assert c.counters["bad_command"] == 2


def test_bitrate_change_refused_while_open(core):
    assert core.feed(b"S6\r") == (b"\a", [])
    assert core.feed(b"C\rS6\rO\r") == (b"\r\r\r", [])
    assert core.bitrate_code == 6


def test_queries(core):
    assert core.feed(b"V\r") == (b"V1013\r", [])
    assert core.feed(b"N\r") == (b"NCPM1\r", [])
    assert core.feed(b"F\r") == (b"F00\r", [])
    assert core.feed(b"Z0\rX1\rM00000000\rm00000000\rs031C\r")[0] == b"\r\r\r\r\a"  # s: open


def test_deliver_formats_frames_and_drops_while_closed():
    c = SlcanAdapterCore()
    assert c.deliver(Frame(0x110, b"\x01\xab")) == b""
    assert c.counters["dropped_closed"] == 1
    assert c.feed(b"F\r") == (b"F08\r", [])  # data overrun reported once
    assert c.feed(b"F\r") == (b"F00\r", [])
    c.feed(b"O\r")
    assert c.deliver(Frame(0x110, b"\x01\xab")) == b"t110201AB\r"
    assert c.deliver(Frame(0x00F, b"")) == b"t00F0\r"
    assert c.deliver(Frame(0x7FF, b"\xff" * 8)) == b"t7FF8" + b"FF" * 8 + b"\r"
    assert c.counters["delivered"] == 3


def test_overlong_garbage_is_discarded_up_to_the_next_cr(core):
    reply, frames = core.feed(b"x" * 1000)
    assert (reply, frames) == (b"", [])
    reply, frames = core.feed(b"y" * 1000 + b"\rt0101AA\r")
    assert reply == b"\az\r" and frames == [Frame(0x010, b"\xaa")]
    assert core.counters["overlong"] == 1
