"""The loop publishes copies, the socket thread formats them (Controller._capture / snapshot):
the status built from a capture equals the status of that moment, later cycles do not change a
capture already published, and a cycle publishes only every publish_every cycles."""

from __future__ import annotations

import pytest
from test_runtime_controller import make, run

from cpmctl.config.control import load_control


@pytest.fixture(scope="module")
def control(repo):
    return load_control(str(repo / "config" / "controller.yaml"))


LIVE = ("firmware", "link")  # read when the dict is built, not captured (the session's counters and states)


def captured_part(status):
    return {k: v for k, v in status.items() if k not in LIVE}


def test_the_snapshot_is_the_status_of_the_cycle_that_published_it(control):
    ctl, fw = make(control)
    run(ctl, fw, ctl.publish_every)  # the last of these cycles publishes
    published, now = ctl.snapshot, ctl.status()
    assert captured_part(published) == captured_part(now)  # nothing changed since the publishing cycle
    assert set(LIVE) <= set(published)
    run(ctl, fw, 1)  # one more cycle: not a publishing one
    later = ctl.snapshot
    assert captured_part(later) == captured_part(published)  # a copy: later cycles do not reach it
    assert ctl.status()["cycles"] == published["cycles"] + 1


def test_a_capture_holds_copies_not_the_loop_s_arrays(control):
    ctl, fw = make(control)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, ctl.publish_every)
    cap = ctl._captured
    for key in ("q", "qd", "u", "wrist", "diag"):
        assert not any(cap[key] is a for a in (ctl.est.q, ctl.est.qd, ctl.u, ctl.rec, ctl.zero_diag)), key
    before = cap["u"].copy()
    ctl.u[:] += 1.0  # the loop writes its command array in place every cycle
    assert (cap["u"] == before).all()
