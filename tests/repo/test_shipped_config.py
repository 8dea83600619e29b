"""Configs as package data: the shipped copies are the repository's config files, commands find
them when the working directory has none, and `cpmctl init DIR` writes editable copies that the
config checker accepts."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cpmctl.cli import main
from cpmctl.config.control import load_control
from cpmctl.config.shipped import NAMES, default_config, shipped_path, write_copies
from cpmctl.errors import CommandError

REPO = Path(__file__).resolve().parents[2]


def test_shipped_copies_are_the_repository_configs():
    for name in NAMES:
        assert Path(shipped_path(name)).read_bytes() == (REPO / "config" / name).read_bytes()
    assert sorted(NAMES) == sorted(p.name for p in (REPO / "config").glob("*.yaml"))


def test_default_is_local_config_if_present_else_shipped(tmp_path):
    assert default_config("controller.yaml", cwd=tmp_path) == shipped_path("controller.yaml")
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "controller.yaml").write_text("x: 1\n")
    assert default_config("controller.yaml", cwd=tmp_path) == str(tmp_path / "config" / "controller.yaml")
    # the shipped controller.yaml finds its model (cpm.yaml) next to itself
    assert load_control(shipped_path("controller.yaml")).model is not None
    with pytest.raises(CommandError, match="no shipped config named 'robot.yaml'"):
        shipped_path("robot.yaml")


def test_init_writes_copies_the_checker_accepts(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["init", "config"]) == 0
    out = capsys.readouterr().out
    assert out.count("wrote ") == len(NAMES)
    for name in NAMES:
        p = tmp_path / "config" / name
        assert p.is_file() and not p.is_symlink()
    assert main(["config", "check", *(f"config/{n}" for n in NAMES)]) == 0
    assert capsys.readouterr().out.count(": ok (") == len(NAMES)
    assert default_config("emulator.yaml") == os.path.join("config", "emulator.yaml")
    # a second init refuses to overwrite edits, naming the files; --force overwrites
    (tmp_path / "config" / "cpm.yaml").write_text("# edited\n")
    assert main(["init", "config"]) == 2
    err = capsys.readouterr().err
    assert "already has controller.yaml, cpm.yaml" in err and "--force" in err and "Traceback" not in err
    assert main(["init", "config", "--force"]) == 0
    assert (tmp_path / "config" / "cpm.yaml").read_bytes() == (REPO / "config" / "cpm.yaml").read_bytes()


def test_init_onto_a_file_is_a_clear_error(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(CommandError, match="exists and is not a directory"):
        write_copies(tmp_path / "f")


@pytest.mark.slow
def test_experiment_runs_from_a_directory_without_configs(tmp_path):
    """README: `cpmctl experiment ...` from anywhere uses the shipped configs."""
    p = subprocess.run([sys.executable, "-m", "cpmctl", "experiment", "robust-vs-state-feedback",
                        "--duration", "2.5", "--json", "--quiet"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert '"experiment": "robust-vs-state-feedback"' in p.stdout


@pytest.mark.slow
def test_the_wheel_carries_the_configs_as_real_files(tmp_path):
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(REPO)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    (wheel,) = tmp_path.glob("cpmctl-*.whl")
    with zipfile.ZipFile(wheel) as z:
        for name in NAMES:
            assert z.read(f"cpmctl/config/shipped/{name}") == (REPO / "config" / name).read_bytes()
        assert "cpmctl/py.typed" in z.namelist()
