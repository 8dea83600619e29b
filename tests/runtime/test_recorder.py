"""Flight recorder: ring semantics, dumps that numpy/csv/json read back, `cpmctl recorder`."""

from __future__ import annotations

import csv
import datetime as dt
import io
import json

import numpy as np
import pytest

from cpmctl.cli import main
from cpmctl.runtime import record as rec
from cpmctl.runtime import recorder
from cpmctl.runtime.recorder import FlightRecorder, RecorderError

T0 = dt.datetime(2025, 12, 12, 18, 5, 12, 123456, tzinfo=dt.timezone.utc)


def _rec(k: int) -> np.ndarray:
    r = rec.new_record()
    r[rec.R_T] = k * 1e-3
    r[rec.R_CYCLE] = k
    r[rec.R_MODE] = 3
    r[rec.R_Q : rec.R_Q + 4] = [0.1 * k, -0.2, 0.3, 1e-7 * k]
    r[rec.R_U : rec.R_U + 4] = [12.0, -12.0, 0.5, 0.0]
    return r


def test_ring_keeps_the_last_capacity_records_oldest_first():
    fr = FlightRecorder(capacity=100)
    for k in range(250):
        fr.push(_rec(k))
    rows = fr.rows()
    assert len(fr) == 100 and rows.shape == (100, rec.REC_LEN)
    assert rows[:, rec.R_CYCLE].tolist() == list(range(150, 250))


def test_ring_before_it_wraps_and_capacity_from_seconds():
    fr = FlightRecorder(seconds=2.0, rate_hz=500.0)
    assert fr.capacity == 1000
    for k in range(7):
        fr.push(_rec(k))
    assert fr.rows()[:, rec.R_CYCLE].tolist() == list(range(7))


def test_dump_writes_npz_that_numpy_reads_and_a_json_sidecar(tmp_path):
    fr = FlightRecorder(capacity=50, state_dir=tmp_path)
    for k in range(80):
        fr.push(_rec(k))
    path = fr.dump("no encoder frame for 5 cycles", "STALE_ENCODER", extra={"mode": "PATH"}, now=T0)
    assert path == tmp_path / "flight" / "20251212T180512.123456Z-STALE_ENCODER.npz"
    records = np.load(path)["records"]  # plain numpy, no cpmctl needed
    assert records.shape == (50,)
    assert records["cycle"].tolist() == list(range(30, 80))
    assert records["q"][0].tolist() == [3.0, -0.2, 0.3, 30e-7]
    assert records["u"][-1].tolist() == [12.0, -12.0, 0.5, 0.0]
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["reason"] == "no encoder frame for 5 cycles" and meta["code"] == "STALE_ENCODER"
    assert meta["records"] == 50 and meta["t_first_s"] == 0.030 and meta["t_last_s"] == 0.079
    assert meta["extra"] == {"mode": "PATH"} and meta["utc"].startswith("2025-12-12T18:05:12.123456")
    assert "q1_rad" in meta["columns"] and meta["units"][meta["columns"].index("u1_V")] == "V"


def test_trigger_records_the_post_fault_window_then_writes_off_thread(tmp_path):
    fr = FlightRecorder(capacity=100, rate_hz=1000.0, post_seconds=0.010, state_dir=tmp_path)
    for k in range(60):
        fr.push(_rec(k))
    path = fr.trigger("stale encoder", "STALE_ENCODER", now=T0)
    assert path is not None and not path.exists()  # waits for 10 more cycles
    assert fr.trigger("second fault", "OVERRUN") is None and fr.dumps_skipped == 1  # the first fault matters
    for k in range(60, 75):
        fr.push(_rec(k))
    assert fr.flush(timeout=10.0)
    rows, meta = recorder.load_dump(path)
    assert rows[:, rec.R_CYCLE].tolist() == list(range(0, 70))  # 60 before + 10 after the trigger
    assert meta["post_rows"] == 10 and meta["trigger_index"] == 60
    assert fr.dumps_written == 1 and fr.last_dump == path
    assert fr.close() and fr.trigger("after close", "Z", now=T0) is not None and fr.flush()  # restarts its writer
    assert fr.dumps_written == 2


def test_flush_writes_a_pending_dump_at_once(tmp_path):
    fr = FlightRecorder(capacity=100, rate_hz=1000.0, post_seconds=0.5, state_dir=tmp_path)
    for k in range(20):
        fr.push(_rec(k))
    path = fr.trigger("shutdown during fault", "X", now=T0)
    fr.push(_rec(20))
    assert fr.flush()
    rows, meta = recorder.load_dump(path)
    assert rows.shape[0] == 21 and meta["post_rows"] == 1


def test_without_state_dir_trigger_is_a_no_op_and_dump_an_error():
    fr = FlightRecorder(capacity=10)
    fr.push(_rec(0))
    assert fr.trigger("x") is None
    with pytest.raises(RecorderError, match="no state directory"):
        fr.dump("x")


def test_old_dumps_are_pruned_and_listing_is_oldest_first(tmp_path):
    fr = FlightRecorder(capacity=5, state_dir=tmp_path, max_dumps=3)
    fr.push(_rec(1))
    for s in range(5):
        fr.dump(f"fault {s}", f"F{s}", now=T0 + dt.timedelta(seconds=s))
    names = [d.name for d in recorder.list_dumps(tmp_path)]
    assert names == [f"20251212T1805{12 + s}.123456Z-F{s}" for s in (2, 3, 4)]
    assert sorted(p.name for p in (tmp_path / "flight").iterdir()) == sorted(
        [f"{n}.npz" for n in names] + [f"{n}.json" for n in names]
    )


def test_codes_are_made_file_name_safe(tmp_path):
    fr = FlightRecorder(capacity=5, state_dir=tmp_path)
    fr.push(_rec(1))
    p = fr.dump("r", "../../etc/passwd bad code", now=T0)
    assert p.parent == tmp_path / "flight" and p.name == "20251212T180512.123456Z-etc_passwd_bad_code.npz"


def test_find_dump_by_name_prefix_and_path(tmp_path):
    fr = FlightRecorder(capacity=5, state_dir=tmp_path)
    fr.push(_rec(1))
    a = fr.dump("a", "AAA", now=T0)
    b = fr.dump("b", "BBB", now=T0 + dt.timedelta(minutes=1))
    assert recorder.find_dump(tmp_path, a.stem) == a
    assert recorder.find_dump(tmp_path, "20251212T1806") == b
    assert recorder.find_dump(None, str(b.with_suffix(".json"))) == b
    with pytest.raises(RecorderError, match="matches 2 dumps"):
        recorder.find_dump(tmp_path, "20251212T18")
    with pytest.raises(RecorderError, match="no flight-recorder dump 'nope'"):
        recorder.find_dump(tmp_path, "nope")


def test_export_csv_reads_back_with_the_csv_module(tmp_path):
    fr = FlightRecorder(capacity=10, state_dir=tmp_path)
    for k in range(3):
        fr.push(_rec(k))
    p = fr.dump("r", "C", now=T0)
    buf = io.StringIO()
    assert recorder.export_csv(p, buf) == 3
    table = list(csv.DictReader(io.StringIO(buf.getvalue())))
    assert [int(r["cycle"]) for r in table] == [0, 1, 2]
    assert float(table[2]["q1_rad"]) == pytest.approx(0.2) and float(table[2]["q4_rad"]) == pytest.approx(2e-7)
    assert table[1]["u2_V"] == "-12" and table[0]["seq"] == "-1" and table[0]["t_s"] == "0.000000"


def test_a_corrupt_dump_is_a_clear_error(tmp_path):
    (tmp_path / "flight").mkdir()
    bad = tmp_path / "flight" / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(RecorderError, match="not a readable flight-recorder dump"):
        recorder.load_dump(bad)


# --- the CLI --------------------------------------------------------------------------------------
@pytest.fixture()
def state_with_two_dumps(tmp_path):
    fr = FlightRecorder(capacity=10, state_dir=tmp_path)
    for k in range(4):
        fr.push(_rec(k))
    fr.dump("stale encoder data for 5 cycles", "STALE_ENCODER", now=T0)
    fr.push(_rec(4))
    fr.dump("transversal error 12 mm > 10 mm", "PATH_DEVIATION", now=T0 + dt.timedelta(seconds=30))
    return tmp_path


def test_cli_list(state_with_two_dumps, capsys):
    assert main(["recorder", "--state-dir", str(state_with_two_dumps), "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("20251212T180512.123456Z-STALE_ENCODER") and "stale encoder data" in lines[0]
    assert "PATH_DEVIATION" in lines[1] and "5 rec" in lines[1]


def test_cli_list_json_and_default_action(state_with_two_dumps, capsys, monkeypatch):
    monkeypatch.setenv("STATE_DIRECTORY", str(state_with_two_dumps))
    assert main(["recorder", "list", "--json"]) == 0
    objs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [o["code"] for o in objs] == ["STALE_ENCODER", "PATH_DEVIATION"] and objs[1]["records"] == 5
    assert main(["recorder"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2


def test_cli_export_and_show(state_with_two_dumps, tmp_path, capsys):
    out = tmp_path / "dump.csv"
    assert main(["recorder", "--state-dir", str(state_with_two_dumps), "export", "latest", "--csv", str(out)]) == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data["cycle"].tolist() == [0, 1, 2, 3, 4] and data["q2_rad"].tolist() == [-0.2] * 5
    assert main(["recorder", "--state-dir", str(state_with_two_dumps), "show", "20251212T180512"]) == 0
    assert json.loads(capsys.readouterr().out)["code"] == "STALE_ENCODER"


def test_cli_errors_are_one_line_with_exit_codes(state_with_two_dumps, tmp_path, capsys):
    assert main(["recorder", "--state-dir", str(state_with_two_dumps), "export", "nope", "--csv", "-"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no flight-recorder dump 'nope'" in err and "Traceback" not in err
    assert main(["recorder", "--state-dir", str(tmp_path / "empty"), "list"]) == 0
    assert "no flight-recorder dumps" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ei:
        main(["recorder", "export", "x"])  # --csv is required
    assert ei.value.code == 2


def test_cli_takes_the_state_dir_from_a_controller_config(state_with_two_dumps, repo, tmp_path, capsys):
    import re

    text = (repo / "config" / "controller.yaml").read_text()
    text = text.replace("model: cpm.yaml", f"model: {repo / 'config' / 'cpm.yaml'}")
    text, n = re.subn(r"(?m)^state_dir:.*$", f"state_dir: {state_with_two_dumps}", text)
    if n == 0:
        text += f"\nstate_dir: {state_with_two_dumps}\n"
    cfg = tmp_path / "controller.yaml"
    cfg.write_text(text)
    assert main(["recorder", "--config", str(cfg), "list", "--json"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2
