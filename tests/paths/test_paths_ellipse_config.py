"""The ellipse from controller.yaml: the shipped vertical-ellipse, a paths: entry picked by its kind, and
bad ellipse entries refused naming file, key path and rule; `start --path` and `experiment --path`."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import pytest
import yaml

from cpmctl.config.control import load_control
from cpmctl.config.controller import load_controller
from cpmctl.errors import ConfigError
from cpmctl.paths import EllipsePath
from cpmctl.paths.registry import KINDS, kind_of
from cpmctl.runtime.commands import CommandParser


@pytest.fixture()
def write(tmp_path, repo):
    base = yaml.safe_load(open(repo / "config" / "controller.yaml", encoding="utf-8"))
    base["model"] = str(repo / "config" / "cpm.yaml")

    def _write(edit):
        data = copy.deepcopy(base)
        edit(data["paths"])
        p = tmp_path / "controller.yaml"
        p.write_text(yaml.safe_dump(data), encoding="utf-8")
        return str(p)

    return _write


def test_the_shipped_ellipse_is_an_ellipse_in_the_fig3_plane(repo):
    control = load_control(str(repo / "config" / "controller.yaml"))
    e, c = control.path("vertical-ellipse"), control.path("paper-fig3")
    assert isinstance(e, EllipsePath) and kind_of(e) is KINDS["ellipse"] and kind_of(c) is KINDS["circle"]
    assert e.semi_axes == (0.13, 0.1) and e.centre == c.centre and e.frame == c.frame
    assert len(e.params()) == KINDS["ellipse"].params_len and len(c.params()) == KINDS["circle"].params_len
    # start --path takes it like any other path
    run = CommandParser(control, lambda *a: a, max_speed=0.2).parse({"cmd": "start", "path": "vertical-ellipse"}).run
    assert run.path == "vertical-ellipse" and run.holder.path is e


ELLIPSE = {"kind": "ellipse", "centre": [0.5, 0.0, 0.0], "semi_axes": [0.12, 0.1],
           "frame": {"Y_c1": [1.0, 0.0, 0.0], "Y_c2": [0.0, 0.0, 1.0], "Y_c3": [0.0, -1.0, 0.0]}}


@pytest.mark.parametrize(
    "entry, where, match",
    [
        ({**ELLIPSE, "kind": "spline"}, "paths.e.kind", "must be one of circle, ellipse; got 'spline'"),
        ({**ELLIPSE, "radius": 0.1}, "paths.e.radius", "unknown key 'radius'"),
        ({k: v for k, v in ELLIPSE.items() if k != "semi_axes"}, "paths.e.semi_axes", "missing required key"),
        ({**ELLIPSE, "semi_axes": [0.12, 0.0]}, "paths.e.semi_axes", "element 1: must be > 0"),
        ({**ELLIPSE, "semi_axes": [0.12, 0.02]}, "paths.e.semi_axes", "aspect ratio 6 exceeds 4"),
        ({**ELLIPSE, "frame": {**ELLIPSE["frame"], "Y_c3": [0.0, 1.0, 0.0]}}, "paths.e.frame", "left-handed"),
        ({k: v for k, v in ELLIPSE.items() if k != "kind"}, "paths.e.semi_axes", "unknown key 'semi_axes'"),
    ],
)
def test_bad_ellipse_entries_name_file_key_and_rule(write, entry, where, match):
    path = write(lambda paths: paths.__setitem__("e", entry))  # without `kind:` an entry is a circle
    with pytest.raises(ConfigError, match=match) as info:
        load_controller(path)
    assert str(info.value).startswith(path + ": ") and info.value.key_path == where


def test_a_configured_ellipse_is_loaded_by_its_kind(write):
    control = load_control(write(lambda paths: paths.__setitem__("e", ELLIPSE)))
    assert isinstance(control.path("e"), EllipsePath) and control.path("e").b == 0.1


def test_experiment_path_runs_on_the_ellipse_and_refuses_an_unknown_path(repo):
    cmd = [sys.executable, "-m", "cpmctl", "experiment", "robust-vs-state-feedback", "--duration", "3.0",
           "--json", "--quiet", "--transport", "memory"]
    res = subprocess.run([*cmd, "--path", "vertical-ellipse"], capture_output=True, text=True, cwd=repo, timeout=600)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["path"] == "vertical-ellipse"
    assert out["runs"]["robust"]["faults"] == 0 and out["runs"]["robust"]["transversal_max_mm"] < 1.0
    bad = subprocess.run([*cmd, "--path", "nowhere"], capture_output=True, text=True, cwd=repo, timeout=600)
    assert bad.returncode != 0 and "--path 'nowhere': not a path" in bad.stderr and "Traceback" not in bad.stderr
