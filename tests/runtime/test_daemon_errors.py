"""`cpmctl daemon` start-up failures, as separate processes: one clear line on stderr, no traceback,
exit 2 for a bad config, exit 1 for a missing device or firmware that never answers."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import yaml

pytestmark = pytest.mark.slow


def daemon(*args, timeout=60):
    env = dict(os.environ)
    env.pop("NOTIFY_SOCKET", None)
    return subprocess.run([sys.executable, "-m", "cpmctl", "daemon", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def error_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("cpmctl: ")]


def config(tmp_path, repo, **sections):
    with open(repo / "config" / "controller.yaml") as fh:
        data = yaml.safe_load(fh)
    data["model"] = str(repo / "config" / "cpm.yaml")
    data["state_dir"] = str(tmp_path / "state")
    for key, value in sections.items():
        data[key] = {**data.get(key, {}), **value}
    p = tmp_path / "controller.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


def test_a_bad_config_exits_2_naming_file_key_and_rule(tmp_path, repo):
    path = config(tmp_path, repo, loop={"rate_hz": 5.0})
    r = daemon("--config", path, "--socket", str(tmp_path / "c.sock"))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert error_lines(r.stderr) == [f"cpmctl: config error: {path}: loop.rate_hz: must be in [10, 10000], got 5"]


def test_a_missing_config_file_exits_2(tmp_path):
    r = daemon("--config", str(tmp_path / "nope.yaml"))
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr


def test_a_missing_device_exits_1_naming_it(tmp_path, repo):
    path = config(tmp_path, repo)
    r = daemon("--config", path, "--port", str(tmp_path / "ttyNOPE"), "--socket", str(tmp_path / "c.sock"))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    (line,) = error_lines(r.stderr)
    assert "ttyNOPE" in line and "cannot open" in line


def test_firmware_that_never_answers_exits_1(tmp_path, repo):
    master, slave = os.openpty()  # a line with nobody on the other end
    try:
        path = config(tmp_path, repo, transport={"handshake_timeout": 0.3})
        r = daemon("--config", path, "--port", os.ttyname(slave), "--socket", str(tmp_path / "c.sock"))
    finally:
        os.close(master)
        os.close(slave)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    (line,) = error_lines(r.stderr)
    assert "no VERSION_ANSWER from the firmware within 0.3 s" in line
    assert not (tmp_path / "c.sock").exists()  # nothing left behind


def test_a_usage_error_exits_2():
    r = daemon("--transport", "usb", "--config", "x.yaml")
    assert r.returncode == 2 and "invalid choice: 'usb'" in r.stderr
