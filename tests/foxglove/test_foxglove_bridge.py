"""`cpmctl foxglove`: the frames from q put the wrist where h(q) does; the bridge serves every
channel with its schema to a WebSocket client (in-process on fake status replies, and as a separate
process against a running daemon on the emulator); mode changes and faults arrive as foxglove.Log."""

from __future__ import annotations

import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("google.protobuf")

import foxglove  # noqa: E402
from foxglove_client import receive  # noqa: E402

from cpmctl.config.control import load_control  # noqa: E402
from cpmctl.foxglove import frames as F  # noqa: E402
from cpmctl.foxglove.bridge import StatusTranslator, load_scene_config  # noqa: E402
from cpmctl.foxglove.channels import SCHEMAS, TOPIC_LOG, TOPIC_TF, Publisher  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "controller.yaml")
ENCODINGS = {"foxglove.FrameTransforms": "protobuf", "foxglove.SceneUpdate": "protobuf",
             "foxglove.JointStates": "protobuf", "foxglove.Log": "protobuf"}


@pytest.fixture(scope="module")
def model():
    return load_control(CONFIG).model


def quat_matrix(x, y, z, w) -> np.ndarray:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def wrist_from_transforms(tfs) -> np.ndarray:
    """Compose base -> ... -> forearm from (translation, quaternion) as a Foxglove client does."""
    by_child = {t.child_frame_id: t for t in tfs}
    chain = []
    frame = F.WRIST_FRAME
    while frame != F.BASE_FRAME:
        t = by_child[frame]
        chain.append(t)
        frame = t.parent_frame_id
    T = np.eye(4)
    for t in reversed(chain):
        A = np.eye(4)
        A[:3, :3] = quat_matrix(t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w)
        A[:3, 3] = (t.translation.x, t.translation.y, t.translation.z)
        T = T @ A
    return T[:3, 3]


def test_frame_chain_puts_the_wrist_where_h_of_q_does(model):
    geometry, _ = load_scene_config(CONFIG)
    rng = np.random.default_rng(3)
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    for q in rng.uniform(lo, hi, size=(200, 4)):
        frames = F.chain(F.link_transforms(q, *geometry))
        y = model.wrist_output(q)
        assert np.max(np.abs(frames[2][:3, 3] - y[:3])) < 1e-9
        # frame 4's x axis is the end effector's direction: its pitch is y4 = q2 + q3 + q4
        x4 = frames[3][:3, 0]
        assert np.arctan2(x4[2], np.hypot(x4[0], x4[1])) == pytest.approx(y[3], abs=1e-9)
        # the quaternion represents the rotation exactly
        for T in F.link_transforms(q, *geometry):
            assert np.max(np.abs(quat_matrix(*F.quaternion(T[:3, :3])) - T[:3, :3])) < 1e-12


def fake_status(q, mode="PATH", transitions=(), faults=(), t=10.0):
    return {"mode": mode, "q": list(q), "qd": [0.01, 0.0, 0.0, 0.0], "u": [1.0, -2.0, 3.0, -4.0],
            "xi": [0.001, 0.0, -0.002, 0.0, 0.01, 0.0], "arc_m": 0.3, "speed_mm_s": 100.0,
            "transversal_error_mm": 2.2, "path": "paper-fig3", "time": t,
            "transitions": list(transitions), "faults": list(faults)}


def test_in_process_bridge_serves_every_channel_and_the_wrist_matches_h(model):
    geometry, paths = load_scene_config(CONFIG)
    ctx = foxglove.Context()
    server = foxglove.start_server(host="127.0.0.1", port=0, context=ctx)
    pub = Publisher(geometry, paths, context=ctx)
    tr = StatusTranslator(pub)
    q = np.array([0.3, 0.6, -1.1, 0.4])
    stop = threading.Event()

    def feed():
        while not pub.log_channel.has_sinks() and not stop.is_set():  # the client has subscribed
            stop.wait(0.01)
        n = 0
        while not stop.is_set():
            trans = [{"time": 9.0, "from": "HOLD", "to": "PATH", "reason": "start"}]
            faults = []
            if n >= 5:
                trans.append({"time": 9.5 + 0.001 * n, "from": "PATH", "to": "FAULT", "reason": "PATH_DEVIATION: x"})
                faults = [{"code": "PATH_DEVIATION", "reason": "x", "time": 9.5 + 0.001 * n, "stop": "controlled"}]
            tr.feed(fake_status(q, transitions=trans, faults=faults), 1_700_000_000_000_000_000 + n * 10**7)
            n += 1
            stop.wait(0.02)

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        channels, got = receive(f"ws://127.0.0.1:{server.port}", set(SCHEMAS), per_topic=3)
    finally:
        stop.set()
        th.join(5)
        pub.close()
        server.stop()
    for topic, name in SCHEMAS.items():
        assert channels[topic]["schemaName"] == name
        assert channels[topic]["encoding"] == ENCODINGS.get(name, "json")
    _, tf = got[TOPIC_TF][-1]
    assert np.max(np.abs(wrist_from_transforms(tf.transforms) - model.wrist_output(q)[:3])) < 1e-9
    logs = [m for _, m in got[TOPIC_LOG]]
    assert logs[0].message == "mode HOLD -> PATH: start" and logs[0].name == "cpmctl.modes"
    fault_logs = [m for m in logs if "FAULT" in m.message or "fault" in m.message]
    assert fault_logs and all(m.level == 4 for m in fault_logs)  # foxglove LogLevel.ERROR
    assert {m.name for m in fault_logs} == {"cpmctl.modes", "cpmctl.supervisor"}
    assert "fault PATH_DEVIATION: x (controlled stop)" in [m.message for m in fault_logs]
    _, tv = got["/cpm/transversal"][-1]
    assert tv["cylinder_error_mm"] == pytest.approx(1.0) and tv["plane_error_mm"] == pytest.approx(-2.0)
    _, js = got["/cpm/joints"][-1]
    assert [j.name for j in js.joints] == ["waist", "shoulder", "elbow", "wrist"]
    assert [j.position for j in js.joints] == pytest.approx(list(q))
    _, scene = got["/cpm/scene"][-1]
    ids = {e.id for e in scene.entities}
    assert {"arm", "path/paper-fig3"} <= ids


@pytest.mark.slow
def test_cpmctl_foxglove_against_a_running_daemon(tmp_path, model):
    from e2e_helpers import PY, Procs, start_daemon, start_emulator

    procs = Procs(tmp_path)
    try:
        _, link, _ = start_emulator(procs)
        _, sock = start_daemon(procs, link)
        bridge = subprocess.Popen([PY, "-m", "cpmctl", "foxglove", "--socket", sock, "--port", "0"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        procs.procs.append(bridge)
        line = bridge.stdout.readline().strip()
        assert line.startswith("foxglove: serving ws://127.0.0.1:"), (line, bridge.stderr.read() if
                                                                      bridge.poll() is not None else "")
        url = line.split(" ")[-1]
        def operator():  # hold then estop once subscribed: two mode changes that must arrive as Log
            for cmd in ("hold", "estop"):
                subprocess.run([PY, "-m", "cpmctl", "--socket", sock, cmd], check=True, timeout=60,
                               capture_output=True)

        # /cpm/path_plane needs a path run; the in-process test covers it
        channels, got = receive(url, set(SCHEMAS) - {"/cpm/path_plane"}, per_topic=2, timeout=120,
                                on_subscribed=operator)
        for topic, name in SCHEMAS.items():
            assert channels[topic]["schemaName"] == name
        joints = {t: m for t, m in got["/cpm/joints"]}
        matched = 0
        for t, tf in got[TOPIC_TF]:
            if t in joints:  # the same status poll
                q = np.array([j.position for j in joints[t].joints])
                assert np.max(np.abs(wrist_from_transforms(tf.transforms) - model.wrist_output(q)[:3])) < 1e-9
                matched += 1
        assert matched >= 1
        messages = [m.message for _, m in got[TOPIC_LOG]]
        assert messages[0].startswith("mode DISABLED -> HOLD: hold command"), messages
        assert messages[1].startswith("mode HOLD -> ESTOP"), messages
        bridge.terminate()
        assert bridge.wait(30) == 0
    finally:
        procs.close()
