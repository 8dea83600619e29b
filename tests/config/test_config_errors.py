"""Bad cpm.yaml files: each gives one clear, typed error naming file, key path and rule."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cpmctl.config import load_robot
from cpmctl.errors import ConfigError

GOOD = Path(__file__).resolve().parents[2] / "config" / "cpm.yaml"


def good_data():
    return yaml.safe_load(GOOD.read_text())


def set_key(data, path, value):
    *head, last = path.split(".")
    node = data
    for k in head:
        node = node[k]
    if value is DELETE:
        del node[last]
    else:
        node[last] = value


DELETE = object()

# (description, key path, new value, expected message fragment)
CASES = [
    ("negative length", "actuators.elbow.h", -0.02, "cpm.yaml: actuators.elbow.h: must be > 0, got -0.02"),
    ("unknown key (typo)", "links.forearm.mas", 1.0, "links.forearm.mas: unknown key 'mas'"),
    ("missing key", "links.forearm.mass", DELETE, "links.forearm.mass: missing required key"),
    ("wrong type", "geometry.a2", "long", "geometry.a2: must be a number, got a string 'long'"),
    ("boolean for a number", "voltage_limit", True, "voltage_limit: must be a number"),
    ("non-finite value", "motors.wrist.K", float("nan"), "motors.wrist.K: must be finite"),
    ("infinite value", "geometry.d1", float("inf"), "geometry.d1: must be finite"),
    ("wrong vector length", "links.turret.com", [0.0, 0.1], "links.turret.com: must have shape 3, got 2 entries"),
    (
        "inertia not positive definite",
        "links.upper_arm.inertia",
        [[0.1, 0, 0], [0, -0.1, 0], [0, 0, 0.1]],
        "links.upper_arm.inertia: must be positive definite",
    ),
    (
        "inertia not symmetric",
        "links.upper_arm.inertia",
        [[0.1, 0.01, 0], [0, 0.1, 0], [0, 0, 0.1]],
        "links.upper_arm.inertia: must be symmetric",
    ),
    (
        "triangle inequality of principal moments",
        "links.upper_arm.inertia",
        [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.1]],
        "triangle inequality",
    ),
    (
        "actuator triangle cannot close",
        "actuators.wrist.L",
        0.5,
        "actuators.wrist.stroke: actuator triangle cannot close",
    ),
    ("stroke reversed", "actuators.shoulder.stroke", [0.1, 0.05], "actuators.shoulder.stroke: must be [d_min, d_max]"),
    (
        "joint range outside the stroke",
        "joint_limits.shoulder",
        [0.0, 1.5],
        "joint_limits.shoulder: joint max 1.5 rad needs extension",
    ),
    ("actuator loses authority", "actuators.wrist.beta", 1.5, "actuators.wrist.beta: joint range"),
    ("joint limits reversed", "joint_limits.wrist", [1.9, 0.5], "joint_limits.wrist: must be [min, max]"),
    ("section is not a mapping", "encoders", 5, "encoders: must be a mapping, got int"),
]


@pytest.mark.parametrize("what,key,value,expected", CASES, ids=[c[0] for c in CASES])
def test_bad_robot_file(tmp_path, what, key, value, expected):
    data = good_data()
    set_key(data, key, value)
    bad = tmp_path / "cpm.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_robot(str(bad))
    msg = str(info.value)
    assert expected in msg.replace(str(tmp_path) + "/", "")
    assert info.value.file == str(bad)


def test_unsigned_exponent_gets_a_hint(tmp_path):
    bad = tmp_path / "cpm.yaml"
    bad.write_text(GOOD.read_text().replace("voltage_limit: 24.0", "voltage_limit: 2.4e1"))
    with pytest.raises(ConfigError, match=r"voltage_limit: must be a number, got a string '2.4e1' \(YAML 1.1"):
        load_robot(str(bad))


def test_yaml_syntax_error_names_line(tmp_path):
    bad = tmp_path / "cpm.yaml"
    bad.write_text("geometry:\n  d1: [0.2\n")
    with pytest.raises(ConfigError, match=r"invalid YAML: line \d+"):
        load_robot(str(bad))


def test_duplicate_key_is_an_error(tmp_path):
    bad = tmp_path / "cpm.yaml"
    bad.write_text(GOOD.read_text() + "\nvoltage_limit: 12.0\n")
    with pytest.raises(ConfigError, match="duplicate key 'voltage_limit'"):
        load_robot(str(bad))


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_robot(str(tmp_path / "absent.yaml"))
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError, match="is empty"):
        load_robot(str(empty))


def test_good_file_loads_frozen():
    params = load_robot(str(GOOD))
    with pytest.raises(AttributeError):
        params.voltage_limit = 1.0  # type: ignore[misc]


def test_cli_config_check_exit_codes(tmp_path):
    data = good_data()
    set_key(data, "actuators.elbow.h", -0.02)
    bad = tmp_path / "cpm.yaml"
    bad.write_text(yaml.safe_dump(data))
    run = lambda *a: subprocess.run(
        [sys.executable, "-m", "cpmctl", "config", "check", *a], capture_output=True, text=True
    )
    ok = run(str(GOOD))
    assert ok.returncode == 0, ok.stderr
    res = run(str(bad))
    assert res.returncode == 2
    assert "actuators.elbow.h: must be > 0, got -0.02" in res.stderr
    assert "Traceback" not in res.stderr
    assert run(str(tmp_path / "nope.yaml")).returncode == 2
