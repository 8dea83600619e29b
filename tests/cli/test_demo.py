"""`cpmctl demo` without processes: argument errors before any child starts, the one list of
controllers, the status view, the child-process helpers. The live runs are in test_demo_e2e.py."""

from __future__ import annotations

import io
import os
import subprocess
import sys

import pytest

from cpmctl import cli
from cpmctl.cli import children, client_cmd, demo_cmd, demo_view
from cpmctl.config.controller import load_controller
from cpmctl.errors import CommandError
from cpmctl.runtime.commands import CONTROLLERS


@pytest.fixture()
def no_children(monkeypatch):
    """Fail the test if the demo tries to start any child process."""

    def refuse(*a, **kw):
        raise AssertionError("the demo started a child before validating its arguments")

    monkeypatch.setattr(demo_cmd, "Child", refuse)


def _one_line_error(capsys, code: int, needle: str) -> str:
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("cpmctl: error:")]
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err
    return lines[0]


def test_unknown_path_is_one_line_naming_the_known_paths(capsys, no_children):
    line = _one_line_error(capsys, cli.main(["demo", "--path", "nowhere"]), "'nowhere'")
    known = load_controller(str(demo_cmd.shipped_config("controller.yaml"))).paths
    assert all(name in line for name in known)


def test_speed_beyond_the_configs_limit_is_refused(capsys, no_children):
    limit_mm_s = load_controller(str(demo_cmd.shipped_config("controller.yaml"))).safety.max_path_speed * 1e3
    line = _one_line_error(capsys, cli.main(["demo", "--speed", f"{limit_mm_s + 1:g}"]), "max_path_speed")
    assert f"{limit_mm_s:g} mm/s" in line
    # the limit itself is allowed by validation (reversed direction too)
    args = cli.build_parser().parse_args(["demo", "--speed", f"{-limit_mm_s:g}"])
    assert demo_cmd.plan_from_args(args).speed == pytest.approx(-limit_mm_s * 1e-3)


@pytest.mark.parametrize("argv, needle", [
    (["--speed", "0"], "non-zero"), (["--speed", "nan"], "finite"), (["--duration", "0"], "--duration"),
    (["--duration", "inf"], "--duration"),
])
def test_bad_numbers_are_one_line_errors(capsys, no_children, argv, needle):
    _one_line_error(capsys, cli.main(["demo", *argv]), needle)


def test_argparse_errors_are_one_line_too(capsys, no_children):
    with pytest.raises(SystemExit) as exc:
        cli.main(["demo", "--transport", "usb"])
    _one_line_error(capsys, exc.value.code, "--transport")


def test_foxglove_is_refused_when_this_build_has_no_such_command(capsys, monkeypatch, no_children):
    monkeypatch.delitem(cli.COMMANDS, "foxglove", raising=False)
    _one_line_error(capsys, cli.main(["demo", "--foxglove"]), "no 'cpmctl foxglove'")


def test_controllers_are_the_start_commands_list_and_the_daemon_knows_each():
    demo = next(a for a in _subparser("demo")._actions if "--controller" in a.option_strings)
    start = next(a for a in _subparser("start")._actions if "--controller" in a.option_strings)
    assert tuple(demo.choices) == tuple(start.choices) == client_cmd.CONTROLLER_CHOICES
    assert all(name in CONTROLLERS for name in demo.choices)  # the daemon's own table
    assert demo.default == start.default == "robust"


def _subparser(name: str):
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices[name]


def test_defaults_come_from_the_shipped_config():
    cfg = load_controller(str(demo_cmd.shipped_config("controller.yaml")))
    plan = demo_cmd.plan_from_args(cli.build_parser().parse_args(["demo"]))
    assert plan.path == next(iter(cfg.paths))
    assert plan.speed == cfg.controllers.tangential.speed_ref
    assert plan.deceleration == cfg.stop.deceleration and plan.transport == "serial"
    assert plan.emulator_config.endswith("config/emulator.yaml") and plan.duration is None


def test_shipped_config_names_a_missing_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CommandError, match="no shipped config named 'nothing.yaml'"):
        demo_cmd.shipped_config("nothing.yaml")


def test_outside_a_checkout_the_demo_takes_the_packaged_configs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no ./config here
    path = demo_cmd.shipped_config("controller.yaml")
    assert path.is_file() and path.parent.name == "shipped"
    assert load_controller(str(path)).paths  # a whole, loadable config


# --- the view -------------------------------------------------------------------------------------
STATUS = {
    "mode": "PATH", "path": "paper-fig3", "controller": "robust", "faults": [],
    "transversal_error_mm": 0.1234, "speed_mm_s": 99.87, "speed_ref_mm_s": 100.0, "path_check_armed": False,
    "loop": {"rate_hz": 1000.0, "period_error_us_p99": 3.0, "exec_us_p99": 61.0, "missed_cycles": 2},
}


def test_block_and_line_show_the_figures_in_mm():
    text = "\n".join(demo_view.block(STATUS, "header"))
    for part in ("PATH (robust on paper-fig3), approaching", "0.123 mm", "99.9 mm/s", "ref 100 mm/s", "1000 Hz",
                 "p99 3 us", "exec p99 61 us", "missed 2", "faults             none"):
        assert part in text, (part, text)
    ln = demo_view.line({**STATUS, "path_check_armed": True}, 12.3)
    assert ln.startswith("t=12s mode=PATH err=0.123mm speed=99.9mm/s") and "phase=on-the-path" in ln
    assert "\n" not in ln


def test_approach_phase_prefers_the_daemons_own_phase_and_is_none_off_the_path():
    assert demo_view.approach_phase({**STATUS, "phase": "approach", "approach": {"progress": 0.424}}) == "approach 42%"
    assert demo_view.approach_phase({**STATUS, "phase": "follow", "approach": None}) == "follow"
    assert demo_view.approach_phase({**STATUS, "mode": "HOLD"}) is None
    assert demo_view.approach_phase({"mode": "PATH", "path": "p"}) is None  # no such field: nothing invented


def test_fault_text_names_code_and_reason():
    st = {"faults": [{"code": "ENCODER_STALE", "reason": "no fresh encoder data for 5 cycles"}]}
    assert demo_view.fault_text(st) == "ENCODER_STALE: no fresh encoder data for 5 cycles"
    assert demo_view.fault_text({"faults": []}) == "none"


def test_tty_view_redraws_in_place_and_a_pipe_gets_one_line_per_interval():
    out = io.StringIO()
    v = demo_view.StatusView(out, tty=True)
    v.show(STATUS, 1.0, "h")
    n = len(demo_view.block(STATUS, "h"))
    assert "\x1b[" not in out.getvalue().split("\x1b[2K")[0]  # first draw: no cursor-up
    v.show(STATUS, 2.0, "h")
    assert out.getvalue().count(f"\x1b[{n}F") == 1  # the second draw moves up over the first
    out = io.StringIO()
    v = demo_view.StatusView(out, tty=False, every=3600.0)
    v.show(STATUS, 1.0, "h")
    v.show(STATUS, 1.5, "h")
    assert out.getvalue().count("\n") == 1 and "\x1b" not in out.getvalue()


# --- child-process helpers ------------------------------------------------------------------------
def test_describe_exit_and_pid_running():
    assert children.describe_exit(0) == "exit status 0"
    assert children.describe_exit(-9) == "killed by SIGKILL"
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    assert p.wait() == 0
    assert not children.pid_running(p.pid)  # reaped
    assert children.pid_running(os.getpid())


def test_the_foxglove_address_is_read_from_the_bridges_serving_line():
    class Log:  # the part of children.Child that _serving reads
        def __init__(self, lines):
            self._lines = lines

        def lines(self):
            return self._lines

    assert demo_cmd._serving(Log(["INFO starting", "foxglove: serving ws://127.0.0.1:8765"])) == "ws://127.0.0.1:8765"
    assert demo_cmd._serving(Log(["INFO starting"])) is None
