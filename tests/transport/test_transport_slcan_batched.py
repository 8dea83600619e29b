"""The slcan host link reads what the port holds in one read and hands the lines to python-can's
own parser; python-can's byte-at-a-time reading is the reference: the same bytes give the same
frames and the same counters, in the same order, however the bytes are split across reads."""

from __future__ import annotations

import time

import pytest

from cpmctl.transport import open_link_pair
from firmware_protocol import Frame

pytestmark = pytest.mark.usefixtures("no_leaked_links")

GOOD = b"t1108" + bytes(range(1, 9)).hex().upper().encode() + b"\r"
WIRE = [  # chunks the adapter end writes, one after another
    b"z\r" + GOOD + b"t3000\r",  # an ack, an 8-byte and an empty frame in one read
    b"t7FF1a",  # a line split across reads ...
    b"B\r\r",  # ... then an empty line
    b"t12\r",  # too short: python-can cannot parse it -> rx_malformed
    b"t1232AB\r",  # the DLC promises 2 bytes, 1 came -> rx_malformed
    b"T000001238" + b"00" * 8 + b"\r",  # extended id: not ours -> rx_foreign
    b"\a",  # the adapter's error bell for a refused command
    b"t0102BEEF\r" * 5,  # a burst
    GOOD,
]


def _play(batched: bool) -> tuple[list[Frame], dict]:
    host, device = open_link_pair("slcan")
    try:
        assert host.slcan_batched  # python-can in use offers the line queue the link feeds
        if not batched:
            host._slcan_queue = None  # python-can's own byte-at-a-time reading: the reference
        frames: list[Frame] = []
        for chunk in WIRE:
            device.inject_raw(chunk)
            time.sleep(0.02)  # let each chunk arrive alone, so a line really is split across reads
            while (f := host.recv(0.0)) is not None:
                frames.append(f)
        while (f := host.recv(0.2)) is not None:
            frames.append(f)
        return frames, {k: v for k, v in host.counters.items() if k.startswith("rx")}
    finally:
        host.close()
        device.close()


def test_batched_reading_gives_what_python_can_reads_byte_by_byte():
    fast, fast_counts = _play(batched=True)
    ref, ref_counts = _play(batched=False)
    assert fast == ref
    assert fast_counts == ref_counts
    # and what that is, independently of either reading:
    expect = [Frame(0x110, bytes(range(1, 9))), Frame(0x300, b""), Frame(0x7FF, b"\xab"),
              *[Frame(0x010, b"\xbe\xef")] * 5, Frame(0x110, bytes(range(1, 9)))]
    assert fast == expect
    assert fast_counts["rx_malformed"] == 2 and fast_counts["rx_foreign"] == 1
    assert fast_counts["rx_frames"] == len(expect)


def test_a_blocking_receive_waits_for_the_rest_of_a_split_line():
    host, device = open_link_pair("slcan")
    try:
        device.inject_raw(b"t2002CA")
        assert host.recv(0.05) is None  # half a line is no frame
        device.inject_raw(b"FE\r")
        assert host.recv(1.0) == Frame(0x200, b"\xca\xfe")
    finally:
        host.close()
        device.close()


def test_line_noise_that_is_not_ascii_is_counted_and_dropped_not_a_read_error():
    # python-can's byte-at-a-time reading raises "Could not read from serial device" for it
    # (an rx_error, which ends the session); the batched reading drops the line and goes on.
    host, device = open_link_pair("slcan")
    try:
        device.inject_raw(b"\xff\xfe\x80\r" + GOOD)
        assert host.recv(1.0) == Frame(0x110, bytes(range(1, 9)))
        assert host.counters["rx_malformed"] == 1 and "rx_error" not in host.counters
    finally:
        host.close()
        device.close()
