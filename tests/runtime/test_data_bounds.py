"""Issue 11 item 7, data: a failed dump's partial .tmp files are removed and counted, the state
directory is checked for writing at daemon start, telemetry files rotate at a size bound. Each
test says what it reproduces; each failed on the code before the fix."""

from __future__ import annotations

import errno
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from cpmctl.config.runtime import TelemetryConfig
from cpmctl.config.schema import build
from cpmctl.errors import ConfigError
from cpmctl.runtime import record as rec
from cpmctl.runtime import recorder
from cpmctl.runtime.recorder import FlightRecorder, RecorderError, check_writable, flight_dir
from cpmctl.runtime.telemetry import _Sinks, previous_path


def _rows(n):
    rows = np.zeros((n, rec.REC_LEN))
    rows[:, rec.R_T] = np.arange(n) * 1e-3
    rows[:, rec.R_CYCLE] = np.arange(n)
    return rows


def test_a_dump_that_fails_half_way_leaves_no_tmp_file_and_is_counted(tmp_path, monkeypatch):
    """Reproduces item 7 (disk full): the partial .npz.tmp stayed in flight/ and nothing pruned it."""
    def savez_disk_full(fh, **_):
        fh.write(b"PK\x03\x04 partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    fr = FlightRecorder(capacity=50, rate_hz=1000.0, post_seconds=0.0, state_dir=tmp_path)
    for _ in range(20):
        fr.push(_rows(1)[0])
    monkeypatch.setattr(recorder.np, "savez", savez_disk_full)
    fr.trigger("stale encoder", "STALE")
    assert fr.flush(timeout=10.0)
    assert "No space left" in fr.last_error and fr.dumps_written == 0
    assert list(flight_dir(tmp_path).iterdir()) == []
    assert fr.leftovers_removed == 1 and fr.status()["leftovers_removed"] == 1
    fr.close()


def test_leftovers_of_a_crash_are_removed_at_start_and_dumps_are_kept(tmp_path):
    folder = flight_dir(tmp_path)
    folder.mkdir(parents=True)
    (folder / ".20251212T000000Z-X.npz.tmp").write_bytes(b"partial")
    (folder / ".20251212T000000Z-X.json.tmp").write_text("{")
    recorder.write_dump(tmp_path, "20251212T000001Z-Y", _rows(3), {"reason": "r", "code": "Y"})
    fr = FlightRecorder(capacity=10, rate_hz=1000.0, state_dir=tmp_path)
    assert fr.leftovers_removed == 2
    assert sorted(p.name for p in folder.iterdir()) == ["20251212T000001Z-Y.json", "20251212T000001Z-Y.npz"]
    fr.close()


def test_check_writable_names_the_directory_and_the_reason(tmp_path):
    assert check_writable(tmp_path / "state") == flight_dir(tmp_path / "state")
    assert list(flight_dir(tmp_path / "state").iterdir()) == []  # the probe is gone
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(RecorderError, match=rf"state_dir {blocker}: cannot write flight-recorder dumps in "
                                            rf"{blocker}/flight: Not a directory"):
        check_writable(blocker)


@pytest.mark.slow
def test_daemon_with_an_unwritable_state_dir_exits_1_at_start_with_one_line(tmp_path, repo):
    """Reproduces item 7: an unwritable --state-dir was found only at the first fault, when the dump
    that mattered failed. Now the daemon refuses to start (before the firmware handshake)."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with open(repo / "config" / "controller.yaml") as fh:
        data = yaml.safe_load(fh)
    data["model"] = str(repo / "config" / "cpm.yaml")
    cfg = tmp_path / "controller.yaml"
    cfg.write_text(yaml.safe_dump(data))
    env = {k: v for k, v in os.environ.items() if k != "NOTIFY_SOCKET"}
    r = subprocess.run([sys.executable, "-m", "cpmctl", "daemon", "--config", str(cfg), "--state-dir", str(blocker),
                        "--port", str(tmp_path / "ttyNONE"), "--socket", str(tmp_path / "c.sock")],
                       capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("cpmctl: ")]
    assert len(lines) == 1 and f"state_dir {blocker}: cannot write" in lines[0], r.stderr


def test_telemetry_csv_rotates_at_the_size_bound_keeping_one_older_file(tmp_path):
    """Reproduces item 7: the telemetry CSV grew without bound (389 bytes a row at 1 kHz)."""
    path = str(tmp_path / "run.csv")
    bound = 64 * 1024
    sinks = _Sinks(path, None, 0.0, "t", max_bytes=bound)
    batch = _rows(50)  # one poll's worth at 1 kHz
    row_bytes = len(rec.csv_rows(batch)) / 50
    for _ in range(int(8 * bound / (50 * row_bytes)) + 1):  # 8 bounds' worth of rows
        sinks.write(batch)
        assert sinks.size() < bound  # a file that reached the bound was rotated at once
    sinks.close()
    assert sinks.rotations >= 6
    older = previous_path(path)
    assert older == str(tmp_path / "run.1.csv")
    assert sorted(os.listdir(tmp_path)) == ["run.1.csv", "run.csv"]
    for p in (path, older):
        assert os.path.getsize(p) <= bound + 50 * row_bytes + 1
        with open(p) as fh:
            assert fh.readline() == rec.csv_header()  # each file is a complete CSV


def test_telemetry_max_file_bytes_has_a_default_and_a_bound():
    assert TelemetryConfig().max_file_bytes == 1 << 30
    with pytest.raises(ConfigError, match="max_file_bytes"):
        build(TelemetryConfig, {"max_file_bytes": 10}, "controller.yaml")
