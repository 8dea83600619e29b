"""The status reply is built in steps with the cycle gate checked between them (docs/realtime.md,
"The GIL"): a request that arrives just before a deadline finishes the step it is in and waits
out the cycle, instead of holding the GIL through the whole build (~150 us) into the cycle."""

from __future__ import annotations

import json

from cpmctl.runtime.control_server import ControlServer


class Log(list):
    pass


class ClosedGate:
    """A gate the loop has closed (a cycle runs): every wait is recorded, and returns."""

    def __init__(self, log: Log):
        self.log = log

    def is_set(self) -> bool:
        return False

    def wait(self, timeout=None) -> bool:
        self.log.append("wait")
        return False


class FakeController:
    def __init__(self, log: Log):
        self.log = log
        self.publication = object()  # Controller.publication: replaced each time the loop publishes

    @property
    def snapshot(self) -> dict:
        self.log.append("snapshot")
        return {"mode": "PATH"}


class FakeLoopStats:
    def __init__(self, log: Log):
        self.log = log

    def status(self) -> dict:
        self.log.append("loop")
        return {"exec_us_p99": 180.0}


def _server(tmp_path, gate, log):
    def extra():
        log.append("extra")
        return {"daemon": {"pid": 1}}

    return ControlServer(FakeController(log), str(tmp_path / "s.sock"), FakeLoopStats(log), extra, gate=gate)


def test_each_step_of_a_status_build_waits_for_the_gate_first(tmp_path):
    log = Log()
    server = _server(tmp_path, ClosedGate(log), log)
    reply = json.loads(server.handle({"cmd": "status"}))
    assert reply["ok"] and reply["mode"] == "PATH" and reply["loop"] == {"exec_us_p99": 180.0}
    assert reply["daemon"] == {"pid": 1}
    # the capture copy, then a gate wait before the loop statistics, the extras and the JSON
    assert log == ["snapshot", "wait", "loop", "wait", "extra", "wait"]


def test_without_a_gate_the_status_is_the_same_and_nothing_waits(tmp_path):
    log = Log()
    server = _server(tmp_path, None, log)
    reply = json.loads(server.handle({"cmd": "status"}))
    assert reply["ok"] and reply["loop"] == {"exec_us_p99": 180.0} and reply["daemon"] == {"pid": 1}
    assert log == ["snapshot", "loop", "extra"]


def test_the_status_is_built_once_per_publication_of_the_loop(tmp_path):
    # any number of polls between two publications (10 Hz) cost one build, and the poll right
    # after a publication shows it
    log = Log()
    server = _server(tmp_path, None, log)
    ctl = server.controller
    first = server.handle({"cmd": "status"})
    assert [server.handle({"cmd": "status"}) for _ in range(5)] == [first] * 5
    assert log.count("snapshot") == 1
    ctl.publication = object()  # the loop published again
    server.handle({"cmd": "status"})
    assert log.count("snapshot") == 2 and log.count("loop") == 2
