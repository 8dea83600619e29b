"""Telemetry: bounded queue with a drop counter, files that csv/numpy/mcap read back."""

from __future__ import annotations

import csv
import json
import os
import signal

import numpy as np
import pytest

from cpmctl.runtime import record as rec
from cpmctl.runtime.telemetry import TelemetryError, TelemetryWriter, parse_formats, session_paths


def _rec(k: int) -> np.ndarray:
    r = rec.new_record()
    r[rec.R_T] = 100.0 + k * 1e-3
    r[rec.R_CYCLE] = k
    r[rec.R_SEQ] = k % 256
    r[rec.R_Q : rec.R_Q + 4] = [np.sin(k * 1e-2), 0.5, -0.25, k * 1e-6]
    r[rec.R_XI : rec.R_XI + 6] = [1e-3, -2e-3, 0, 0, 0.01, 0]
    r[rec.R_U : rec.R_U + 4] = [1.5, -24.0, 0.0, 3.25]
    return r


def test_csv_reads_back_with_numpy_and_csv(tmp_path):
    path = tmp_path / "run.csv"
    with TelemetryWriter(csv_path=path, queue_size=4096, lossless=True) as w:
        for k in range(500):
            assert w.offer(_rec(k))
    assert w.exit_code == 0 and w.dropped == 0 and w.queued == 500
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == rec.COLUMNS
    data = np.genfromtxt(path, delimiter=",", names=True)
    assert data.shape == (500,)
    assert data["cycle"].tolist() == list(range(500))
    assert data["seq"][300] == 300 % 256
    assert np.allclose(data["q1_rad"], np.sin(np.arange(500) * 1e-2), atol=1e-9)
    assert data["u2_V"].tolist() == [-24.0] * 500 and data["t_s"][-1] == pytest.approx(100.499, abs=1e-6)


def test_drop_counter_counts_while_the_writer_is_stalled(tmp_path):
    path = tmp_path / "slow.csv"
    w = TelemetryWriter(csv_path=path, queue_size=16).start()
    pid = w._proc.pid
    os.kill(pid, signal.SIGSTOP)  # the writer makes no progress: the bounded queue must fill
    try:
        accepted = [k for k in range(2000) if w.offer(_rec(k))]
    finally:
        os.kill(pid, signal.SIGCONT)
    assert w.offered == 2000
    assert w.dropped > 0 and w.queued + w.dropped == w.offered
    assert len(accepted) == w.queued <= w.capacity_records
    assert w.close() == 0
    data = np.genfromtxt(path, delimiter=",", names=True, ndmin=1)
    assert data["cycle"].astype(int).tolist() == accepted  # what was queued is written, in order


def test_a_dead_writer_only_costs_drops(tmp_path):
    w = TelemetryWriter(csv_path=tmp_path / "x.csv").start()
    w._proc.kill()
    w._proc.wait()
    for k in range(10):
        w.offer(_rec(k))  # must not raise into the loop
    assert not w.alive and w.dropped >= 9
    w.close()


def test_decimation_writes_every_nth_record(tmp_path):
    path = tmp_path / "dec.csv"
    with TelemetryWriter(csv_path=path, decimation=3, lossless=True) as w:
        for k in range(10):
            w.offer(_rec(k))
    assert (w.offered, w.queued, w.dropped) == (10, 4, 0)
    assert np.genfromtxt(path, delimiter=",", names=True)["cycle"].tolist() == [0, 3, 6, 9]


def test_mcap_reads_back_with_the_mcap_reader(tmp_path):
    pytest.importorskip("mcap")
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    offset = 1_765_562_400.0  # a wall-clock epoch offset for the monotonic t
    with TelemetryWriter(mcap_path=path, csv_path=tmp_path / "run.csv", lossless=True, epoch_offset_s=offset) as w:
        for k in range(300):
            w.offer(_rec(k))
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        msgs = list(reader.iter_messages(topics=["/cpm/cycle"]))
    assert summary is not None  # the file was finished
    assert _counts(summary)["/cpm/cycle"] == 300
    schema, channel, first = msgs[0]
    assert channel.topic == "/cpm/cycle" and channel.message_encoding == "json"
    assert schema.encoding == "jsonschema" and "q" in json.loads(schema.data)["properties"]
    last = json.loads(msgs[-1][2].data)
    assert last["cycle"] == 299 and last["q"][1] == 0.5 and last["u"] == [1.5, -24.0, 0.0, 3.25]
    assert first.log_time == round((100.0 + offset) * 1e9)
    assert msgs[-1][2].log_time - first.log_time == 299_000_000  # 1 ms apart


def test_killing_the_daemon_still_leaves_complete_files(tmp_path):
    """The writer reads to EOF when its producer dies, so the MCAP summary is written."""
    pytest.importorskip("mcap")
    from mcap.reader import make_reader

    w = TelemetryWriter(mcap_path=tmp_path / "k.mcap", lossless=True).start()
    for k in range(50):
        w.offer(_rec(k))
    os.close(w._fd)  # as if the daemon's process had ended: the pipe's write end is gone
    w._fd = None
    assert w._proc.wait(timeout=30) == 0
    with open(tmp_path / "k.mcap", "rb") as fh:
        assert _counts(make_reader(fh).get_summary())["/cpm/cycle"] == 50


def _counts(summary) -> dict[str, int]:
    return {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}


def test_writer_that_cannot_open_its_file_fails_start_clearly(tmp_path):
    (tmp_path / "a_directory.csv").mkdir()
    with pytest.raises(TelemetryError, match="writer failed to start: cannot open output"):
        TelemetryWriter(csv_path=tmp_path / "a_directory.csv").start()


def test_a_non_contiguous_record_is_counted_not_raised(tmp_path):
    path = tmp_path / "bad.csv"
    rows = np.stack([_rec(0), _rec(1)], axis=1)  # columns of this are strided views
    with TelemetryWriter(csv_path=path, lossless=True) as w:
        assert w.offer(rows[:, 0]) is False
        assert w.offer(_rec(2)) is True
    assert (w.bad_records, w.dropped, w.queued) == (1, 1, 1)
    assert np.genfromtxt(path, delimiter=",", names=True, ndmin=1)["cycle"].tolist() == [2]


def test_offer_before_start_is_a_drop():
    w = TelemetryWriter(csv_path="/nonexistent/never.csv")
    assert w.offer(_rec(0)) is False and w.dropped == 1


def test_format_and_argument_validation(tmp_path):
    assert parse_formats("csv, mcap,csv") == ("csv", "mcap") or not pytest.importorskip("mcap")
    with pytest.raises(TelemetryError, match="must be some of csv, mcap, got 'parquet'"):
        parse_formats("parquet")
    with pytest.raises(TelemetryError, match="csv_path and/or mcap_path"):
        TelemetryWriter()
    with pytest.raises(TelemetryError, match="queue_size"):
        TelemetryWriter(csv_path=tmp_path / "a.csv", queue_size=0)
    p = session_paths(tmp_path, "csv")
    assert list(p) == ["csv"] and p["csv"].parent == tmp_path and p["csv"].name.startswith("cpmctl-")
