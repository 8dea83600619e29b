"""The daemon's config sections in controller.yaml: they load, and bad values are refused with the
file, the key path and the rule (also through `cpmctl config check`, exit 2, one line)."""

from __future__ import annotations

import dataclasses

import pytest
import yaml

from cpmctl.cli import main
from cpmctl.config.controller import ControllerConfig, load_controller
from cpmctl.config.runtime import RuntimeSections, runtime_sections
from cpmctl.errors import ConfigError


@pytest.fixture()
def base(repo):
    with open(repo / "config" / "controller.yaml") as fh:
        data = yaml.safe_load(fh)
    data["model"] = str(repo / "config" / "cpm.yaml")
    return data


def write(tmp_path, data):
    p = tmp_path / "controller.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


def test_the_shipped_config_has_every_runtime_section(repo):
    with open(repo / "config" / "controller.yaml") as fh:
        data = yaml.safe_load(fh)
    for f in dataclasses.fields(RuntimeSections):
        assert f.name in data, f.name  # documented in the shipped file
    rt = runtime_sections(load_controller(str(repo / "config" / "controller.yaml")))
    assert rt.loop.period == pytest.approx(1e-3)
    assert rt.jog.lease == pytest.approx(0.2)
    assert rt.socket.path == "/run/cpmctl/control.sock"


def test_controller_config_carries_the_same_sections_as_runtime_sections():
    names = {f.name: f.type for f in dataclasses.fields(ControllerConfig)}
    for f in dataclasses.fields(RuntimeSections):
        assert names.get(f.name) == f.type, f.name


def test_sections_are_optional(tmp_path, base):
    for key in [f.name for f in dataclasses.fields(RuntimeSections)]:
        base.pop(key, None)
    rt = runtime_sections(load_controller(write(tmp_path, base)))
    assert rt == RuntimeSections()


@pytest.mark.parametrize(
    "section, key, value, text",
    [
        ("loop", "spin_us", 1500.0, "loop.spin_us: must be shorter than the period (1000 us), got 1500"),
        ("loop", "rate_hz", 0.0, "loop.rate_hz: must be in [10, 10000], got 0"),
        ("jog", "lease", 0.5, "jog.lease: must be in [0.01, 0.2], got 0.5"),
        ("transport", "kind", "usb", "transport.kind: must be one of serial, can; got 'usb'"),
        ("safety", "stale_timeout", 0.0, "safety.stale_timeout: must be > 0, got 0"),
        ("safety", "deviaton_limit", 0.01, "safety.deviaton_limit: unknown key 'deviaton_limit'"),
        ("socket", "path", "relative.sock", "socket.path: must be a filesystem path"),
        ("hold", "natural_frequency", [15.0, 15.0, 15.0], "hold.natural_frequency: must have shape 4"),
        ("estimator", "velocity_cutoff_hz", -1.0, "estimator.velocity_cutoff_hz: must be > 0, got -1"),
        ("approach", "max_joint_speed", 0.5, "approach.max_joint_speed: unknown key 'max_joint_speed'"),
        ("approach", "max_joint_velocity", [0.5, 0.5, 2.0, 0.5], "max_joint_velocity: element 2: must be in [0.01, 1]"),
        ("approach", "handover_distance", 0.01, "approach.handover_distance: must be below capture_distance"),
    ],
)
def test_bad_values_name_the_key_path_and_the_rule(tmp_path, base, section, key, value, text):
    base.setdefault(section, {})[key] = value
    path = write(tmp_path, base)
    with pytest.raises(ConfigError) as e:
        load_controller(path)
    assert str(e.value).startswith(path + ": ")
    assert text in str(e.value)


def test_cpus_must_be_a_cpu_list(tmp_path, base):
    base["loop"]["realtime"]["cpus"] = "one"
    with pytest.raises(ConfigError, match=r"loop\.realtime\.cpus: must be CPU numbers like '1', '2,3' or '0-3', "
                                          r"or 'first' or 'last', got 'one'"):
        load_controller(write(tmp_path, base))


def test_config_check_exits_2_with_one_line(tmp_path, base, capsys):
    base["stop"]["deceleration"] = -1.0
    path = write(tmp_path, base)
    assert main(["config", "check", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "stop.deceleration: must be > 0, got -1" in err
