"""Every command of README's "Try it against the emulator" (and the Foxglove one) runs from a fresh
temporary directory with the installed package alone: no checkout, no config files but the ones
`cpmctl init config` writes. /tmp paths are moved into the test's directory."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"


def readme_block(heading: str) -> list[str]:
    text = README.read_text()
    start = text.index(heading)
    block = re.search(r"```\n(.*?)```", text[start:], re.S).group(1)
    return [re.sub(r"\s+#.*$", "", ln).strip() for ln in block.splitlines() if ln.startswith("cpmctl ")]


def test_the_readme_blocks_are_found():
    cmds = readme_block("## Try it against the emulator")
    assert cmds[0] == "cpmctl init config" and any(c.endswith("&") for c in cmds)
    assert readme_block("### Watch it live in Foxglove") == ["cpmctl foxglove --socket /tmp/cpm.sock"]


@pytest.mark.slow
def test_readme_commands_run_from_a_fresh_directory(tmp_path):
    from e2e_helpers import START_TIMEOUT, sigint_default, status, wait_for

    work = tmp_path / "fresh"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "CPMCTL_SOCKET")}
    background: list[subprocess.Popen] = []
    cmds = readme_block("## Try it against the emulator") + readme_block("### Watch it live in Foxglove")

    def argv(cmd: str) -> list[str]:
        args = shlex.split(cmd.rstrip("&").replace("/tmp/", f"{tmp_path}/"))
        assert args[0] == "cpmctl"
        return [sys.executable, "-m", "cpmctl", *args[1:]]

    try:
        for cmd in cmds:
            if cmd.endswith("&") or " foxglove " in cmd:
                log = open(tmp_path / f"bg{len(background)}.log", "w")  # noqa: SIM115
                p = subprocess.Popen(argv(cmd), cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT)
                background.append(p)
                sock = re.search(r"--socket (\S+)", cmd).group(1).replace("/tmp/", f"{tmp_path}/")
                if " daemon " in cmd or " emulator " in cmd:
                    wait_for(lambda s=sock: os.path.exists(s) and status(s)["ok"], START_TIMEOUT, cmd, p)
                else:
                    wait_for(lambda p=p: "foxglove: serving ws://" in (tmp_path / f"bg{len(background) - 1}.log")
                             .read_text(), 60, cmd, p)
                continue
            if "--watch" in cmd:
                p = subprocess.Popen(argv(cmd), cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, preexec_fn=sigint_default)
                try:
                    p.wait(3)
                except subprocess.TimeoutExpired:
                    p.send_signal(signal.SIGINT)
                out, err = p.communicate(timeout=30)
                assert p.returncode == 0 and "mode" in out, (cmd, err)
                continue
            r = subprocess.run(argv(cmd), cwd=work, env=env, capture_output=True, text=True, timeout=300)
            # 0, or 1 when the daemon refuses (e.g. a shared machine stalled it into FAULT): never a
            # usage or config error, a missing file, or a traceback
            assert r.returncode in (0, 1), (cmd, r.returncode, r.stderr)
            assert "Traceback" not in r.stderr and "no such file" not in r.stderr.lower(), (cmd, r.stderr)
            if r.returncode == 1:
                assert r.stderr.startswith("cpmctl: error: ") and "socket" not in r.stderr, (cmd, r.stderr)
        assert sorted(p.name for p in (work / "config").iterdir()) == sorted(
            p.name for p in (Path(__file__).parents[2] / "config").glob("*.yaml"))  # every shipped file
    finally:
        for p in reversed(background):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:
                    p.kill()
