"""Sequence numbers mod 256 (newest wins, stale dropped and counted), the cycle assembler, and
the bus-load arithmetic of SPEC.md."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import (
    CycleAssembler,
    DeviceState,
    EncoderA,
    EncoderB,
    SequenceTracker,
    encoder_messages,
    is_newer,
    next_seq,
)
from firmware_protocol.busload import can_bus_load, can_frame_bits, serial_frame_bytes


def test_mod_256_order():
    assert is_newer(1, 0) and not is_newer(0, 1)
    assert is_newer(0, 255) and is_newer(5, 250)  # across the wrap
    assert is_newer(127, 0) and not is_newer(128, 0)  # 128 ahead is ambiguous: not newer
    assert not is_newer(7, 7)
    assert next_seq(255) == 0 and next_seq(3) == 4


def test_tracker_newest_wins_and_counts():
    t = SequenceTracker()
    accepted = [s for s in (10, 11, 13, 12, 13, 14, 9, 20) if t.accept(s)]
    assert accepted == [10, 11, 13, 14, 20]
    # lost: 12 skipped (11 -> 13), 15..19 skipped (14 -> 20); 12 arrived late: stale, not lost
    assert t.counters == {"accepted": 5, "duplicate": 1, "stale": 2, "lost": 1 + 5, "resync": 0}
    assert t.last == 20


def test_tracker_across_the_wrap():
    t = SequenceTracker()
    assert [t.accept(s) for s in (254, 255, 0, 1, 255, 2)] == [True, True, True, True, False, True]
    assert t.counters["stale"] == 1 and t.counters["lost"] == 0


def test_tracker_resyncs_to_a_restarted_sender_but_not_to_a_replay():
    t = SequenceTracker(resync_after=4)
    for s in range(100, 121):
        assert t.accept(s)
    # the sender restarts at 0: 0, 1, 2 look old (0 is 136 behind 120), the 4th adopts the stream
    assert [t.accept(s) for s in (0, 1, 2, 3, 4)] == [False, False, False, True, True]
    assert t.counters["resync"] == 1 and t.counters["stale"] == 3
    # one old frame replayed over and over is never adopted
    t2 = SequenceTracker(resync_after=4)
    t2.accept(120)
    assert not any(t2.accept(0) for _ in range(50))
    assert t2.counters["duplicate"] == 0 and t2.counters["stale"] == 50


def test_tracker_reset_accepts_anything_next():
    t = SequenceTracker()
    t.accept(50)
    assert not t.accept(40)
    t.reset()
    assert t.accept(40)


def test_tracker_rejects_bad_arguments():
    with pytest.raises(ValueError, match=r"seq must be in 0\.\.255 \(256\)"):
        SequenceTracker().accept(256)
    with pytest.raises(ValueError, match="bits"):
        SequenceTracker(bits=1)


@given(st.lists(st.integers(0, 255), max_size=200))
@settings(max_examples=200, deadline=None)
def test_tracker_accepts_only_strictly_newer(seqs):
    t = SequenceTracker(resync_after=10**6)  # no resync: pure newest-wins
    last = None
    for s in seqs:
        ok = t.accept(s)
        expect = last is None or 0 < (s - last) % 256 < 128
        assert ok == expect
        if ok:
            last = s
    c = t.counters
    assert c["accepted"] + c["duplicate"] + c["stale"] == len(seqs)


def _halves(seq: int, state=DeviceState.ENABLED):
    return encoder_messages(seq, state, (1.0 + seq, 0.1, 0.2, 0.3), (False, True, False, False),
                            (False, False, False, True))


def test_assembler_joins_halves_in_either_order():
    asm = CycleAssembler()
    a, b = _halves(3)
    assert asm.feed(b) is None
    cyc = asm.feed(a)
    assert cyc.seq == 3 and cyc.state == DeviceState.ENABLED
    assert cyc.position == (4.0, 0.1, 0.2, 0.3)
    assert cyc.encoder_fault == (False, True, False, False)
    assert cyc.voltage_limited == (False, False, False, True)
    assert asm.counters["complete"] == 1


def test_assembler_detects_half_cycles_duplicates_stale_and_lost():
    asm = CycleAssembler()
    a1, b1 = _halves(1)
    a2, b2 = _halves(2)
    a3, b3 = _halves(3)
    a6, b6 = _halves(6)
    out = [asm.feed(m) for m in (a1, a2, b1, b2, b2, a3, a6, b3, b6)]
    assert [c.seq for c in out if c] == [2, 6]
    # a1 never completed (superseded by 2); b1 stale; second b2 duplicate; 3 half (a3 only),
    # b3 after 6 started: stale; 4 and 5 never seen: lost
    assert asm.counters == {"complete": 2, "incomplete": 2, "lost": 2, "duplicate": 1,
                            "stale": 2, "state_mismatch": 0}


def test_assembler_reports_the_safer_state_on_mismatch():
    asm = CycleAssembler()
    asm.feed(EncoderA(9, DeviceState.ENABLED, 0.0, 0.0))
    cyc = asm.feed(EncoderB(9, DeviceState.FAULT, 0.0, 0.0))
    assert cyc.state == DeviceState.FAULT and asm.counters["state_mismatch"] == 1


def test_worst_case_can_frame_length():
    # 8 data bytes: 47 + 64 = 111 bits, plus floor((34 + 64 - 1) / 4) = 24 stuff bits
    assert can_frame_bits(8, worst_case_stuffing=False) == 111
    assert can_frame_bits(8) == 135
    assert can_frame_bits(0) == 47 + 8  # floor(33 / 4) = 8
    assert can_frame_bits(1) == 55 + 10


def test_bus_load_at_1khz_is_the_spec_figure():
    # 3 frames of 8 bytes per cycle at 1 kHz + STATUS (8 B) and HEARTBEAT (1 B) at 10 Hz
    worst = (3 * 135 * 1000 + 135 * 10 + 65 * 10) / 1e6
    assert can_bus_load(1000.0, 1e6) == pytest.approx(worst) == pytest.approx(0.407)
    assert can_bus_load(1000.0, 1e6, worst_case_stuffing=False) == pytest.approx(
        (3 * 111 * 1000 + 111 * 10 + 55 * 10) / 1e6)
    assert serial_frame_bytes(8) == 15 and serial_frame_bytes(0) == 7


def test_spec_states_the_computed_bus_load():
    from pathlib import Path

    spec = (Path(fp_path()) / "SPEC.md").read_text()
    assert f"= {can_bus_load() * 100:.1f} %" in spec  # 40.7 %
    assert f"{can_bus_load(worst_case_stuffing=False) * 100:.1f} % without stuffing" in spec


def fp_path():
    import firmware_protocol

    return firmware_protocol.__path__[0]
