"""Against real processes (`cpmctl emulator --clock realtime` + `cpmctl daemon`, the shipped configs
with the e2e settings of e2e_helpers): a frozen shoulder encoder (``freeze_encoder``, undetected by
the firmware) during a jog and during path following ends in a latched fault at 0 V within 1 s,
naming the shoulder, with the TRUE shoulder (the emulator's status) inside its joint limits.
The same in HOLD is tested lock-step (tests/runtime/test_motion_faults.py): in real time the hold has to
be entered within the few ms between the freeze and the jog's own detection."""

from __future__ import annotations

import time

import pytest
from e2e_helpers import (
    CONFIG,
    Procs,
    cli,
    cli_popen,
    daemon_config,
    emulator_inject,
    start_daemon,
    start_emulator,
    status,
    wait_for,
)

from cpmctl import ipc
from cpmctl.config.control import load_control

pytestmark = pytest.mark.slow

SHOULDER = 1


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("e2e-motion")
    procs = Procs(tmp)
    try:
        emu, link, emu_sock = start_emulator(procs, "serial")
        d, sock = start_daemon(procs, link, "serial", config=daemon_config(tmp))
        yield dict(procs=procs, emu_sock=emu_sock, sock=sock, daemon=d)
    finally:
        procs.close()


def _watch_until_fault(rig, seconds):
    """Poll both processes until the daemon is in FAULT: (daemon status, worst true shoulder)."""
    lo_hi = load_control(str(CONFIG / "controller.yaml")).model.joint_limits[SHOULDER]
    worst = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        worst.append(status(rig["emu_sock"])["q"][SHOULDER])
        s = status(rig["sock"])
        if s["mode"] == "FAULT":
            seen = time.monotonic()
            time.sleep(0.05)
            worst.append(status(rig["emu_sock"])["q"][SHOULDER])
            return s, worst, lo_hi, seen
        time.sleep(0.01)
    raise AssertionError(f"no fault within {seconds} s of the freeze: {status(rig['sock'])['mode']}")


def _expect_shoulder_fault(rig, s, worst, lo_hi, seen, t_inject, mode):
    f = s["faults"][0]
    assert f["code"] in ("STALL", "FOLLOWING_ERROR") and "shoulder" in f["reason"] and mode in f["reason"], f
    assert s["u"] == [0.0, 0.0, 0.0, 0.0]
    # the daemon's clock is CLOCK_MONOTONIC (its loop deadlines), the same as this process's
    # time.monotonic(): the fault's own time, not when this test's polling happened to see it
    print(f"{mode}: {f['code']} at {f['time'] - t_inject:.3f} s after the freeze was sent (seen after "
          f"{seen - t_inject:.3f} s): {f['reason']}")
    assert 0.0 < f["time"] - t_inject <= 1.0
    assert lo_hi[0] <= min(worst) and max(worst) <= lo_hi[1], (worst, lo_hi)
    wait_for(lambda: status(rig["emu_sock"])["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0], 2.0, "0 V at the plant")


def test_a_frozen_shoulder_encoder_during_a_real_jog_faults_within_1_s(rig):
    sock = rig["sock"]
    p = cli_popen("--socket", sock, "jog", "--joint", "2", "--velocity", "0.3", "--for", "5")
    try:
        wait_for(lambda: status(sock)["mode"] == "JOG", 20.0, "JOG", rig["daemon"])
        time.sleep(0.3)
        t0 = time.monotonic()
        assert emulator_inject(rig["emu_sock"], kind="freeze_encoder", axis=SHOULDER, count=10**6,
                               detected=False)["ok"]
        s, worst, lo_hi, seen = _watch_until_fault(rig, 10.0)
    finally:
        p.kill()
        p.wait(5)
    _expect_shoulder_fault(rig, s, worst, lo_hi, seen, t0, "JOG")


def test_a_frozen_shoulder_encoder_while_following_a_real_path_faults_within_1_s(rig):
    sock, emu_sock = rig["sock"], rig["emu_sock"]
    assert ipc.request(emu_sock, {"cmd": "clear_injections"}, timeout=5.0)["ok"]  # the jog's freeze ends
    assert cli("--socket", sock, "reset").returncode == 0
    wait_for(lambda: status(sock)["mode"] == "DISABLED" and status(sock)["ready"], 5.0, "ready after reset")
    assert cli("--socket", sock, "hold").returncode == 0  # before the back-drivable plant sags further
    r = cli("--socket", sock, "start", "--path", "paper-fig3")
    assert r.returncode == 0, r.stderr
    wait_for(lambda: status(sock)["path_check_armed"], 30.0, "convergence onto the path", rig["daemon"])
    time.sleep(1.0)
    t0 = time.monotonic()
    assert emulator_inject(emu_sock, kind="freeze_encoder", axis=SHOULDER, count=10**6, detected=False)["ok"]
    s, worst, lo_hi, seen = _watch_until_fault(rig, 10.0)
    _expect_shoulder_fault(rig, s, worst, lo_hi, seen, t0, "PATH")
