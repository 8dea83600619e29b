"""cpmctl.client.Client against a scripted control socket: the requests it sends (SI units, the
wire's field names), jog lease renewal on a fake clock, refusals mapped to typed errors, and a
reply it does not understand treated as an error, never as success. Also `cpmctl --version` and
`--json` on every operator command."""

from __future__ import annotations

import itertools
import json
import socket
import subprocess
import sys
import threading

import pytest

import cpmctl
from cpmctl.cli import main
from cpmctl.client import BadReply, Client, CommandInvalid, CommandRefused
from cpmctl.errors import CommandError


class ScriptedSocket:
    """A Unix socket server that records each request line and answers with ``answer(req)``
    (raw bytes, so that malformed replies can be sent)."""

    def __init__(self, path: str, answer):
        self.path = path
        self.answer = answer
        self.requests: list[dict] = []
        self._srv = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._srv.bind(path)
        self._srv.listen(4)
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self._srv.accept()
            except OSError:
                return
            with conn:
                buf = b""
                while True:
                    chunk = conn.recv(65536)
                    if not chunk:
                        break
                    buf += chunk
                    while b"\n" in buf:
                        line, _, buf = buf.partition(b"\n")
                        req = json.loads(line)
                        self.requests.append(req)
                        conn.sendall(self.answer(req))

    def close(self) -> None:
        self._srv.close()


def ok_mode(mode: str):
    return lambda req: (json.dumps({"ok": True, "mode": mode}) + "\n").encode()


@pytest.fixture
def scripted(tmp_path):
    made = []

    def make(answer):
        s = ScriptedSocket(str(tmp_path / f"s{len(made)}.sock"), answer)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


def test_commands_send_the_wire_requests(scripted):
    s = scripted(ok_mode("HOLD"))
    with Client(s.path) as c:
        assert c.start(path="paper-fig3", controller="pid", speed=0.1)["mode"] == "HOLD"
        c.start()
        c.stop()
        c.hold()
        c.estop()
        c.reset()
        c.jog(axis="z", velocity=-0.002)
    assert s.requests == [
        {"cmd": "start", "controller": "pid", "path": "paper-fig3", "speed": 0.1},
        {"cmd": "start", "controller": "robust"},
        {"cmd": "stop"}, {"cmd": "hold"}, {"cmd": "estop"}, {"cmd": "reset"},
        {"cmd": "jog", "velocity": -0.002, "axis": "z"},
    ]


def test_jog_renews_its_lease_then_ends_the_jog(scripted):
    s = scripted(ok_mode("JOG"))
    now = [0.0]

    def sleep(dt):
        now[0] += dt

    with Client(s.path) as c:
        c.jog(joint=2, velocity=0.1, duration=1.0, renew_every=0.05, sleep=sleep, clock=lambda: now[0])
    jog = {"cmd": "jog", "velocity": 0.1, "joint": 2}
    # the first request, a renewal at 0.05, 0.10, ... 0.95 s (19), then the end of the jog
    assert s.requests[0] == jog and s.requests[-1] == {"cmd": "jog", "stop": True}
    assert s.requests[1:-1] == [jog] * 19
    assert now[0] == pytest.approx(1.0)


def test_jog_ends_the_jog_even_when_a_renewal_is_refused(scripted):
    n = [0]

    def answer(req):
        n[0] += 1
        if n[0] == 3:  # the second renewal
            return b'{"ok": false, "kind": "refused", "error": "fault latched"}\n'
        return b'{"ok": true, "mode": "JOG"}\n'

    s = scripted(answer)
    now = [0.0]
    with Client(s.path) as c, pytest.raises(CommandRefused, match="fault latched"):
        c.jog(joint=1, velocity=0.1, duration=1.0, sleep=lambda dt: now.__setitem__(0, now[0] + dt),
              clock=lambda: now[0])
    assert len(s.requests) == 4 and s.requests[-1] == {"cmd": "jog", "stop": True}


@pytest.mark.parametrize("reply", [
    b"not json\n",
    b"[1, 2]\n",
    b'{"mode": "HOLD"}\n',  # no ok at all
    b'{"ok": "yes"}\n',  # ok not a boolean
])
def test_a_reply_it_does_not_understand_is_an_error(scripted, reply):
    s = scripted(lambda req: reply)
    with Client(s.path) as c, pytest.raises(BadReply, match="reply"):
        c.stop()


def test_refusals_are_typed(scripted):
    s = scripted(lambda req: b'{"ok": false, "kind": "invalid", "error": "unknown path \'x\'"}\n')
    with Client(s.path) as c, pytest.raises(CommandInvalid) as err:
        c.start(path="x")
    assert isinstance(err.value, CommandError) and err.value.reply["kind"] == "invalid"
    s = scripted(lambda req: b'{"ok": false, "kind": "refused", "error": "in FAULT"}\n')
    with Client(s.path) as c, pytest.raises(CommandRefused) as err:
        c.start()
    assert not isinstance(err.value, CommandInvalid) and str(err.value) == "in FAULT"


def test_bad_arguments_never_reach_the_socket(scripted):
    s = scripted(ok_mode("JOG"))
    with Client(s.path) as c:
        for call in (lambda: c.jog(velocity=0.1), lambda: c.jog(velocity=0.1, joint=1, axis="x"),
                     lambda: c.start(controller="lqr"), lambda: c.jog(velocity=0.1, joint=1, renew_every=0.5)):
            with pytest.raises(CommandError):
                call()
    assert s.requests == []


def test_watch_yields_status_without_ok(scripted):
    s = scripted(lambda req: b'{"ok": true, "mode": "DISABLED", "faults": []}\n')
    with Client(s.path) as c:
        got = list(itertools.islice(c.watch(0.5, sleep=lambda dt: None), 3))
    assert got == [{"mode": "DISABLED", "faults": []}] * 3 and len(s.requests) == 3


@pytest.mark.parametrize("argv,request_sent", [
    (["start", "--path", "paper-fig3", "--speed", "100"], {"cmd": "start", "controller": "robust",
                                                           "path": "paper-fig3", "speed": 0.1}),
    (["stop"], {"cmd": "stop"}), (["hold"], {"cmd": "hold"}), (["estop"], {"cmd": "estop"}),
    (["reset"], {"cmd": "reset"}),
    (["jog", "--axis", "x", "--velocity", "5"], {"cmd": "jog", "velocity": 0.005, "axis": "x"}),
    (["status"], {"cmd": "status"}),
])
def test_every_operator_command_has_json(scripted, capsys, argv, request_sent):
    s = scripted(ok_mode("HOLD"))
    code = main(["--socket", s.path, *argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    body = json.loads(out)
    assert body["mode"] == "HOLD"
    assert s.requests == [request_sent]


def test_json_refusal_prints_the_reply_and_exits_1(scripted, capsys):
    refusal = "hold: in ESTOP (estop command at 12.000 s); reset first"  # an estop latches (issue 10)
    s = scripted(lambda req: (json.dumps({"ok": False, "kind": "refused", "error": refusal}) + "\n").encode())
    code = main(["--socket", s.path, "hold", "--json"])
    out, err = capsys.readouterr()
    assert code == 1 and json.loads(out)["error"] == refusal
    assert err.strip() == f"cpmctl: error: {refusal}"


def test_cli_reports_a_bad_reply_in_one_line(scripted, capsys):
    s = scripted(lambda req: b"garbage\n")
    code = main(["--socket", s.path, "stop"])
    _, err = capsys.readouterr()
    assert code == 1 and err.count("\n") == 1 and "reply is not JSON" in err and "Traceback" not in err


def test_version():
    p = subprocess.run([sys.executable, "-m", "cpmctl", "--version"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == f"cpmctl {cpmctl.__version__}"
    from importlib.metadata import version

    assert version("cpmctl") == cpmctl.__version__  # the installed metadata reads the same attribute


def test_the_readme_example_script_runs(scripted, capsys, monkeypatch):
    import runpy
    from pathlib import Path

    s = scripted(lambda req: (json.dumps({"ok": True, "mode": "PATH", "transversal_error_mm": 0.1}) + "\n").encode())
    script = Path(__file__).resolve().parent.parent / "examples" / "client_demo.py"
    monkeypatch.setattr(sys, "argv", [str(script), "--socket", s.path, "--seconds", "1"])
    monkeypatch.setattr("time.sleep", lambda dt: None)
    with pytest.raises(SystemExit) as done:
        runpy.run_path(str(script), run_name="__main__")
    assert done.value.code == 0
    assert [r["cmd"] for r in s.requests] == ["start", "status", "status", "stop"]
    assert "transversal error 0.1 mm" in capsys.readouterr().out
