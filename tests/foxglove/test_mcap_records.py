"""MCAP with the bridge's channels: records written by McapRecordWriter (the telemetry writer's
and the experiments' MCAP) read back with the independent `mcap` reader: channels, schema names
and encodings, message counts at the documented rates, the metadata record (version, configs),
mode changes and faults as foxglove.Log, and the wrist of /tf where h(q) puts it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
mcap_reader = pytest.importorskip("mcap.reader")
pytest.importorskip("google.protobuf")

import cpmctl  # noqa: E402
from cpmctl.config.control import load_control  # noqa: E402
from cpmctl.foxglove.channels import SCHEMAS  # noqa: E402
from cpmctl.foxglove.mcap_records import SCENE_RATE_HZ, VIEW_RATE_HZ, McapRecordWriter  # noqa: E402
from cpmctl.runtime import record as rec  # noqa: E402
from cpmctl.runtime.modes import Mode  # noqa: E402
from cpmctl.runtime.supervisor import FaultCode  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "controller.yaml")


def read_mcap(path):
    """(summary, metadata {name: dict}, {topic: [(log_time, schema, data)]})."""
    with open(path, "rb") as fh:
        reader = mcap_reader.make_reader(fh)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        msgs: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            msgs.setdefault(channel.topic, []).append((message.log_time, schema, message.data))
    return summary, metadata, msgs


def decode(schema, data):
    from foxglove_client import protobuf_decoder

    if schema.encoding == "protobuf":
        return protobuf_decoder(schema.name, schema.data)(data)
    return json.loads(data)


def records(n: int, q: np.ndarray) -> np.ndarray:
    rows = rec.new_records(n)
    for k in range(n):
        rows[k, rec.R_T] = 5.0 + k * 1e-3
        rows[k, rec.R_CYCLE] = k
        rows[k, rec.R_Q:rec.R_Q + 4] = q + 1e-4 * k
        rows[k, rec.R_XI] = 1e-3
        rows[k, rec.R_MODE] = Mode.HOLD if k < 500 else Mode.PATH if k < 800 else Mode.FAULT
        rows[k, rec.R_FAULT] = FaultCode.PATH_DEVIATION if k >= 800 else 0
    return rows


def test_mcap_has_the_bridge_channels_metadata_and_logs(tmp_path):
    q = np.array([0.2, 0.7, -1.2, 0.3])
    rows = records(1000, q)
    path = tmp_path / "run.mcap"
    with McapRecordWriter(path, CONFIG, source="test", metadata={"run": "r1"}, path_name="paper-fig3",
                          epoch_offset_s=1.7e9) as w:
        w.write(rows)
    summary, meta, msgs = read_mcap(path)
    topics = {ch.topic: (summary.schemas[ch.schema_id].name, summary.schemas[ch.schema_id].encoding,
                         ch.message_encoding) for ch in summary.channels.values()}
    for topic, name in SCHEMAS.items():
        enc = "protobuf" if name.startswith("foxglove.") else "json"
        assert topics[topic] == (name, "protobuf" if enc == "protobuf" else "jsonschema", enc), topic
    assert topics["/cpm/cycle"] == ("cpmctl.CycleRecord", "jsonschema", "json")
    counts = {t: len(v) for t, v in msgs.items()}
    assert counts["/cpm/cycle"] == 1000
    assert counts["/tf"] == pytest.approx(1.0 * VIEW_RATE_HZ, abs=1)  # 1 s of records
    assert counts["/cpm/scene"] == pytest.approx(1.0 * SCENE_RATE_HZ, abs=1)
    m = meta["cpmctl"]
    assert m["version"] == cpmctl.__version__ and m["source"] == "test" and m["run"] == "r1"
    assert m["config:controller.yaml"] == (REPO / "config" / "controller.yaml").read_text()
    assert m["config:cpm.yaml"] == (REPO / "config" / "cpm.yaml").read_text()
    logs = [decode(s, d) for _, s, d in msgs["/cpm/log"]]
    assert [x.message for x in logs] == ["mode HOLD at the first record", "mode HOLD -> PATH: at cycle 500",
                                         "mode PATH -> FAULT: at cycle 800", "fault PATH_DEVIATION (cycle 800)"]
    assert [x.level for x in logs] == [2, 2, 4, 4]  # foxglove LogLevel INFO, INFO, ERROR, ERROR
    # the frames put the wrist where h(q) does, in the file too
    from test_foxglove_bridge import wrist_from_transforms

    model = load_control(CONFIG).model
    t0, s, d = msgs["/tf"][-1]
    tf = decode(s, d)
    k = int(round((t0 - 1.7e9 * 1e9) / 1e6 - 5000))  # the record at that time
    y = model.wrist_output(rows[k, rec.R_Q:rec.R_Q + 4])
    assert np.max(np.abs(wrist_from_transforms(tf.transforms) - y[:3])) < 1e-9
    plane = decode(*msgs["/cpm/path_plane"][0][1:])
    assert plane["path"] == "paper-fig3"


@pytest.mark.slow
def test_experiment_mcap_reads_back(tmp_path):
    """`cpmctl experiment robust-vs-state-feedback --mcap F`, read back with the mcap package."""
    import subprocess
    import sys

    out = tmp_path / "exp.mcap"
    p = subprocess.run([sys.executable, "-m", "cpmctl", "experiment", "robust-vs-state-feedback", "--duration", "3",
                        "--mcap", str(out), "--json", "--quiet"], cwd=REPO, capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    result = json.loads(p.stdout)
    summary, meta, msgs = read_mcap(out)
    topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert topics == {**SCHEMAS, "/cpm/cycle": "cpmctl.CycleRecord"}
    counts = {t: len(v) for t, v in msgs.items()}
    n = sum(r["cycles"] for r in result["runs"].values())
    assert counts["/cpm/cycle"] == n == 2 * 3000
    m = meta["cpmctl"]
    assert m["experiment"] == "robust-vs-state-feedback" and m["version"] == cpmctl.__version__
    assert set(json.loads(m["runs"])) == {"robust", "state_feedback"}
    assert "config:emulator.yaml" in m and "config:cpm.yaml" in m and "config:controller.yaml" in m
    logs = [decode(s, d).message for _, s, d in msgs["/cpm/log"]]
    assert "run robust starts" in logs and "run state_feedback starts" in logs
    print("channels:", {t: (topics[t], counts.get(t)) for t in sorted(topics)})


def test_a_flight_recorder_dump_exports_to_mcap(tmp_path, capsys):
    from cpmctl.cli import main
    from cpmctl.runtime import recorder

    rows = records(300, np.array([0.1, 0.6, -1.0, 0.2]))
    recorder.write_dump(tmp_path, "20260101T000000Z-path_deviation", rows, {"reason": "test", "code": "x"}, 5)
    out = tmp_path / "dump.mcap"
    assert main(["recorder", "--state-dir", str(tmp_path), "export", "latest", "--mcap", str(out),
                 "--controller-config", CONFIG]) == 0
    assert "300 records" in capsys.readouterr().err
    summary, meta, msgs = read_mcap(out)
    assert len(msgs["/cpm/cycle"]) == 300 and set(SCHEMAS) - {"/cpm/path_plane"} <= set(msgs)  # no path named
    assert json.loads(meta["cpmctl"]["sidecar"])["reason"] == "test"
    assert main(["recorder", "--state-dir", str(tmp_path), "export", "latest", "--mcap",
                 str(tmp_path / "no" / "such" / "dir.mcap")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("cpmctl: error: ") and "Traceback" not in err
