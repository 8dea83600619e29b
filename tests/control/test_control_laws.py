"""The control-law registry: every consumer reads it, each entry's facts hold against the kernels and
the packing, and no law name is written as a literal in cpmctl/runtime, cpmctl/cli, cpmctl/config."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from cpmctl import client
from cpmctl.cli import client_cmd
from cpmctl.config.control import MODES, load_control
from cpmctl.control import laws
from cpmctl.control import layout as CL
from cpmctl.errors import CommandError, GainError
from cpmctl.runtime.commands import CONTROLLERS, CommandParser
from cpmctl.runtime.modes import Mode

PKG = Path(laws.__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def control(repo):
    return load_control(str(repo / "config" / "controller.yaml"))


def test_the_cli_the_client_and_start_offer_exactly_the_registry():
    assert client_cmd.CONTROLLER_CHOICES == client.CONTROLLERS == laws.CLI_CHOICES
    assert laws.CLI_CHOICES[0] == laws.DEFAULT.cli_name
    assert set(CONTROLLERS) == set(laws.BY_CLI_NAME)
    assert all(CONTROLLERS[n] == laws.BY_CLI_NAME[n].name for n in CONTROLLERS)
    assert MODES == tuple(n for n, law in laws.LAWS.items() if law.follows_path)
    for law in laws.LAWS.values():
        assert law.name in laws.BY_CLI_NAME and law.help in client_cmd.CONTROLLER_HELP


@pytest.mark.parametrize("name", list(laws.LAWS))
def test_each_entry_agrees_with_its_kernel_packing_and_mode(control, name):
    law = laws.LAWS[name]
    gains = law.pack(control, 0.0375)
    assert gains[law.speed_index] == 0.0375  # the speed index is where the packer put the speed
    holder = law.build(control, control.path("paper-fig3"), 0.0375)
    assert holder.gains[law.speed_index] == 0.0375
    assert type(holder)._kernel is law.kernel
    assert Mode[law.mode] == (Mode.PATH if law.follows_path else Mode.TRAJECTORY)
    assert hasattr(control.controllers, law.config_section)
    if law.follows_path:  # the TFL kernel reads its variant from the packed mode
        assert gains[CL.G_MODE] == (CL.MODE_ROBUST if name == laws.DEFAULT.name else CL.MODE_STATE_FEEDBACK)
        assert np.array_equal(gains, control.tfl_gains(name, 0.0375))
    else:
        assert np.array_equal(gains, control.pid_gains(0.0375))
    for path in control.paths.values():  # every law steps on every shipped path kind
        h = law.build(control, path)
        q = np.array([0.0, 0.5, -1.5, 1.0])
        h.step(q, np.zeros(4), 1e-3)
        assert np.all(np.isfinite(h.u))


def test_start_resolves_every_cli_name_and_checks_trajectory_start_by_the_entry(control):
    parser = CommandParser(control, lambda *a: a, max_speed=0.2)
    for cli_name, law in laws.BY_CLI_NAME.items():
        run = parser.parse({"cmd": "start", "controller": cli_name}).run
        assert run.law is law and run.controller == law.name
        req = {"cmd": "start", "controller": cli_name, "trajectory_start": 0.0}
        if law.follows_path:
            with pytest.raises(CommandError, match="applies to trajectory tracking only"):
                parser.parse(req)
        else:
            assert parser.parse(req).run.holder.state[CL.PS_REF_STARTED] == 1.0
    assert parser.parse({"cmd": "start"}).run.law is laws.DEFAULT
    with pytest.raises(GainError, match="unknown control law 'lqr'"):
        laws.law("lqr")


def _law_literals(path: Path) -> list[tuple[int, str]]:
    """String constants equal to a law's name; a dict key "pid" is a process id (the daemon's status,
    the demo's children), not the PID law, and is not counted."""
    names = set(laws.BY_CLI_NAME)
    tree = ast.parse(path.read_text())
    pid_keys = {id(k) for node in ast.walk(tree) if isinstance(node, ast.Dict) for k in node.keys
                if isinstance(k, ast.Constant) and k.value == "pid"}
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in names and id(n) not in pid_keys]


def test_law_names_are_literals_in_at_most_one_file_of_runtime_cli_config():
    hits = {str(f.relative_to(PKG)): lits for d in ("runtime", "cli", "config")
            for f in sorted((PKG / d).rglob("*.py")) if (lits := _law_literals(f))}
    assert len(hits) <= 1, hits
