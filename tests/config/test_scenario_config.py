"""Bad emulator scenario files: each gives one clear ConfigError naming the file, the key path
and the rule, and `cpmctl config check` reports it in one line with exit 2."""

from __future__ import annotations

import copy
import subprocess
import sys

import pytest
import yaml

from cpmctl.cli import main
from cpmctl.config.emulator import load_emulator
from cpmctl.config.kinds import check_file
from cpmctl.errors import ConfigError

DELETE = object()


@pytest.fixture(scope="module")
def good(repo):
    return yaml.safe_load((repo / "config" / "emulator.yaml").read_text())


def write(tmp_path, repo, data, name="scenario.yaml"):
    data = copy.deepcopy(data)
    if isinstance(data, dict) and isinstance(data.get("plant"), dict) and data["plant"].get("model") == "cpm.yaml":
        data["plant"]["model"] = str(repo / "config" / "cpm.yaml")
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def edit(data, key_path, value):
    data = copy.deepcopy(data)
    *head, last = key_path.split(".")
    node = data
    for k in head:
        node = node.setdefault(k, {})
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return data


CASES = [
    ("negative scale", "plant.link_mass_scale", -1.25, "plant.link_mass_scale: must be > 0, got -1.25"),
    ("typo in a key", "plant.link_mas_scale", 1.25, "plant.link_mas_scale: unknown key 'link_mas_scale'"),
    ("missing initial pose", "plant.initial_q", DELETE, "plant.initial_q: missing required key"),
    ("unknown inertia mode", "plant.actuator_inertia", "wobbly", "plant.actuator_inertia: must be one of varying, "
     "averaged; got 'wobbly'"),
    ("string for a number", "plant.end_stop_stiffness", "5.0e7", "plant.end_stop_stiffness: must be a number, got a "
     "string '5.0e7'"),
    ("wrong list length", "friction.coulomb", [1.0, 2.0], "friction.coulomb: must have shape 4, got 2 entries"),
    ("negative friction", "friction.viscous", [0.5, -2.0, 1.5, 0.5], "friction.viscous: element 1: must be >= 0"),
    ("breakaway below sliding", "friction.static", [1.8, 3.0, 1.8, 0.36], "friction.static[1]: must be >= "
     "coulomb[1] = 4 N m"),
    ("too stiff a friction law", "friction.stick_velocity", [1e-6, 5e-4, 5e-4, 1e-3],
     "friction.stick_velocity[0]: waist: the friction slope"),
    ("too few substeps", "plant.substeps", 2, "plant.substeps: 2 substeps per 0.001 s period is 2000 Hz; the "
     "integrator needs at least 5000 Hz"),
    ("start outside the joint limits", "plant.initial_q", [0.0, 2.0, -1.6, 1.0], "plant.initial_q[1]: shoulder "
     "angle 2 rad is outside the joint limits"),
    ("latency too long", "latency_periods", 1000, "latency_periods: must be in [0, 100], got 1000"),
    ("watchdog out of range", "firmware.watchdog_timeout", 5.0, "firmware.watchdog_timeout: must be in [0.002, 1]"),
    ("unknown fault kind", "faults", {"x": {"kind": "teleport", "at_cycle": 3}}, "faults.x.kind: must be one of "
     "drop, delay, corrupt"),
    ("fault without a start", "faults", {"x": {"kind": "drop"}}, "faults.x: give exactly one of at_cycle"),
    ("fault with two starts", "faults", {"x": {"kind": "drop", "at_cycle": 1, "at_time": 0.5}},
     "faults.x: give exactly one of at_cycle"),
    ("bad encoder axis", "faults", {"x": {"kind": "freeze_encoder", "at_cycle": 1, "axis": 4}},
     "faults.x.axis: must be in [0, 3], got 4"),
]


@pytest.mark.parametrize(("what", "key", "value", "message"), CASES, ids=[c[0] for c in CASES])
def test_bad_scenario(tmp_path, repo, good, what, key, value, message):
    path = write(tmp_path, repo, edit(good, key, value))
    with pytest.raises(ConfigError) as err:
        check_file(str(path), "emulator")  # what `cpmctl config check` runs: the schema and the physics
    assert str(err.value).startswith(f"{path}: ")
    assert message in str(err.value)


def test_missing_model_file_names_the_key(tmp_path, good):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(edit(good, "plant.model", "nowhere/cpm.yaml")))
    with pytest.raises(ConfigError) as err:
        load_emulator(str(path))
    assert str(err.value) == f"{path}: plant.model: no such file: {tmp_path / 'nowhere' / 'cpm.yaml'}"


def test_a_bad_model_file_is_reported_as_itself(tmp_path, repo, good):
    model = yaml.safe_load((repo / "config" / "cpm.yaml").read_text())
    model["geometry"]["a2"] = -0.4
    (tmp_path / "cpm.yaml").write_text(yaml.safe_dump(model))
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(good))  # plant.model: cpm.yaml, next to it
    with pytest.raises(ConfigError) as err:
        load_emulator(str(path))
    assert "cpm.yaml: geometry.a2: must be > 0" in str(err.value)


def test_internal_fields_cannot_be_set_from_yaml(tmp_path, repo, good):
    path = write(tmp_path, repo, edit(good, "robot", {"a": 1}))
    with pytest.raises(ConfigError, match="robot: unknown key"):
        load_emulator(str(path))


def test_a_minimal_scenario_defaults_to_the_nominal_plant(tmp_path, repo):
    path = write(tmp_path, repo, {"plant": {"model": "cpm.yaml", "initial_q": [0.0, 0.6, -1.6, 1.0]}})
    cfg = load_emulator(str(path))
    assert cfg.plant.link_mass_scale == 1.0 and cfg.latency_periods == 0 and dict(cfg.faults) == {}
    assert max(cfg.friction.coulomb) == 0.0 and cfg.firmware.watchdog_timeout == 0.05


def test_config_check_recognises_both_shipped_scenarios(repo):
    for name in ("emulator.yaml", "emulator-nominal.yaml"):
        kind, cfg = check_file(str(repo / "config" / name))
        assert kind == "emulator" and cfg.robot is not None


def test_config_check_cli(tmp_path, repo, good, capsys):
    assert main(["config", "check", str(repo / "config" / "emulator.yaml")]) == 0
    assert capsys.readouterr().out.strip().endswith("ok (emulator)")
    bad = write(tmp_path, repo, edit(good, "friction.coulomb", [1.0]))
    r = subprocess.run([sys.executable, "-m", "cpmctl", "config", "check", str(bad)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "friction.coulomb: must have shape 4, got 1 entries" in lines[0]
