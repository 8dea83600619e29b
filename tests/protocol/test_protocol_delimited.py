"""The bounded delimiter splitter shared by the serial framing and the slcan adapter."""

from __future__ import annotations

import random

import pytest

from firmware_protocol.delimited import DROPPED, END_OVERLONG, OVERLONG, RECORD, DelimitedSplitter


def _feed(splitter, data, chunk):
    events = []
    for i in range(0, len(data), chunk):
        events += list(splitter.split(data[i : i + chunk]))
    return events


@pytest.mark.parametrize("chunk", [1, 2, 7, 1000])
def test_records_are_what_bytes_split_gives_whatever_the_chunking(chunk):
    rng = random.Random(chunk)
    data = bytes(rng.choice(b"ab\r") for _ in range(2000)) + b"\r"
    s = DelimitedSplitter(ord("\r"), 2000)
    events = _feed(s, data, chunk)
    assert [v for e, v in events] == data.split(b"\r")[:-1]  # the last piece follows the final CR
    assert {e for e, _ in events} == {RECORD}
    assert s.pending == 0


def test_an_undelimited_tail_is_held_until_its_delimiter():
    s = DelimitedSplitter(0, 8)
    assert list(s.split(b"abc")) == []
    assert s.pending == 3
    assert list(s.split(b"de\x00f")) == [(RECORD, b"abcde")]
    assert s.pending == 1


def test_an_overlong_record_is_dropped_whole_and_the_next_starts_clean():
    s = DelimitedSplitter(0, 4)
    assert list(s.split(b"abc")) == []
    # 3 held + 3 new > 4: dropped with all 6 bytes, the rest of it counted, then the delimiter
    assert list(s.split(b"def")) == [(OVERLONG, 6)]
    assert s.pending == 0
    assert list(s.split(b"gh\x00wxyz\x00")) == [(DROPPED, 2), (END_OVERLONG, None), (RECORD, b"wxyz")]


def test_a_record_of_exactly_max_len_is_kept():
    s = DelimitedSplitter(ord("\r"), 4)
    assert list(s.split(b"abcd\rabcde\r")) == [(RECORD, b"abcd"), (OVERLONG, 5), (END_OVERLONG, None)]


def test_the_delimiter_must_be_one_byte():
    with pytest.raises(ValueError, match="delimiter"):
        DelimitedSplitter(256, 4)
