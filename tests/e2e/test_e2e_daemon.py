"""End to end, separate processes over a pty (serial): ``cpmctl emulator --clock realtime`` (the
uncertain plant), ``cpmctl daemon`` started the way systemd starts it (this test binds the
NOTIFY_SOCKET and sets WATCHDOG_USEC), and the ``cpmctl`` CLI. One emulator + daemon pair is
shared by the checks, in order: READY / WATCHDOG, start -> converge and traverse, stop -> hold,
jog leases, estop, bad commands, cable pull -> FAULT + dump -> reset -> start, SIGTERM.
SIGKILL of a second daemon then trips the emulator's watchdog.

Timeouts are generous (a shared 2-core machine); the only time bounds asserted are the issue's
(lease + 1 period, measured by the daemon's own clock).
"""

from __future__ import annotations

import json
import signal
import subprocess
import time

import numpy as np
import pytest
from e2e_helpers import (
    NotifyListener,
    Procs,
    cli,
    cli_popen,
    daemon_config,
    emulator_inject,
    log_of,
    start_daemon,
    start_emulator,
    status,
    terminate,
    wait_for,
)

pytestmark = pytest.mark.slow

WATCHDOG_USEC = 400_000  # 0.4 s: pings due every 0.2 s
PERIOD = 1e-3
FIG3 = dict(centre=np.array([0.5, 0.0, 0.0]), normal=np.array([0.0, -1.0, 0.0]), radius=0.1)


def circle_distance(p, centre, normal, radius):
    d = np.asarray(p) - centre
    axial = d @ normal
    return float(np.hypot(axial, np.linalg.norm(d - axial * normal) - radius))


def true_wrist(emu_sock):
    return np.array(status(emu_sock)["wrist_m"])  # the emulator's TRUE wrist position


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("e2e")
    procs = Procs(tmp)
    notify = NotifyListener(str(tmp / "notify.sock"))
    try:
        emu, link, emu_sock = start_emulator(procs, "serial")
        cfg = daemon_config(tmp, telemetry={"enabled": True, "directory": str(tmp / "telemetry"), "decimation": 10})
        t_spawn = time.monotonic()
        d, sock = start_daemon(procs, link, "serial", config=cfg, wait=False,
                               env={"NOTIFY_SOCKET": notify.path, "WATCHDOG_USEC": str(WATCHDOG_USEC)})
        ready = wait_for(lambda: notify.times("READY=1"), 120.0, "READY=1", d)[0]
        yield dict(procs=procs, notify=notify, emu=emu, link=link, emu_sock=emu_sock, daemon=d, sock=sock,
                   cfg=cfg, t_spawn=t_spawn, t_ready=ready, tmp=tmp)
    finally:
        procs.close()
        notify.close()


def ctl(rig, *args):
    return cli("--socket", rig["sock"], *args)


def test_ready_only_after_start_up_then_watchdog_pings_at_half_the_interval(rig):
    notify, sock, emu_sock = rig["notify"], rig["sock"], rig["emu_sock"]
    # at READY the socket serves, the firmware handshake is done and encoder frames flowed
    s = status(sock)
    assert s["ok"] and s["firmware"]["version"] and s["firmware"]["assembler"]["complete"] >= 1
    assert status(emu_sock)["cycles"] >= 1
    before = [m for t, m in notify.messages if t < rig["t_ready"]]
    assert all("READY=1" not in m and "WATCHDOG=1" not in m for m in before)
    assert any(m.startswith("STATUS=") for m in before)  # start-up progress was reported
    time.sleep(2.5)
    pings = [t for t in notify.times("WATCHDOG=1") if t > rig["t_ready"]]
    assert len(pings) >= 5, pings
    gaps = np.diff(pings)
    assert np.median(gaps) == pytest.approx(WATCHDOG_USEC / 2e6, rel=0.25)
    assert max(gaps) < WATCHDOG_USEC / 1e6  # never let systemd's watchdog expire
    assert any(m.startswith("STATUS=DISABLED") or "STATUS=DISABLED" in m for _, m in notify.messages)


def test_start_converges_onto_the_circle_and_traverses_it(rig):
    r = ctl(rig, "start", "--path", "paper-fig3", "--controller", "robust", "--speed", "100")
    assert r.returncode == 0, r.stderr
    assert "PATH" in r.stdout
    wait_for(lambda: status(rig["sock"])["path_check_armed"], 20.0, "convergence onto the circle", rig["daemon"])
    time.sleep(1.0)
    s0 = status(rig["sock"])
    errs = []
    for _ in range(10):
        time.sleep(0.1)
        errs.append(circle_distance(true_wrist(rig["emu_sock"]), **FIG3))
    s1 = status(rig["sock"])
    assert s1["mode"] == "PATH" and not s1["faults"], json.dumps(s1["faults"])
    assert max(errs) < 3e-3, errs  # the TRUE wrist, from the emulator
    assert s1["transversal_error_mm"] < 3.0
    speed = (s1["arc_m"] - s0["arc_m"]) / (s1["time"] - s0["time"])  # mean speed along the path
    assert speed == pytest.approx(0.1, rel=0.15), speed
    assert s1["speed_mm_s"] is not None
    loop = s1["loop"]
    assert loop["rate_hz"] == 1000.0 and loop["cycles"] > 1000
    assert loop["period_error_us_p99"] is not None and loop["exec_us_p99"] is not None
    # the human-readable status shows the same
    r = ctl(rig, "status")
    assert r.returncode == 0 and "PATH (robust on paper-fig3)" in r.stdout and "transversal error" in r.stdout
    r = ctl(rig, "status", "--json")
    assert set(json.loads(r.stdout)) >= {"mode", "faults", "transversal_error_mm", "speed_mm_s", "loop"}
    # --watch prints one JSON object per interval until interrupted, then exits 0
    p = cli_popen("--socket", rig["sock"], "status", "--watch", "--json", "--interval", "0.2",
                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = [p.stdout.readline() for _ in range(3)]
    p.send_signal(signal.SIGINT)
    assert p.wait(10) == 0
    assert [json.loads(ln)["mode"] for ln in lines] == ["PATH"] * 3
    # the emulator's status through the same command
    r = cli("--socket", rig["emu_sock"], "status", "--json")
    e = json.loads(r.stdout)
    assert r.returncode == 0 and len(e["applied_voltage_V"]) == 4 and "watchdog_tripped" in e and len(e["q"]) == 4


def test_stop_stops_on_the_path_and_holds(rig):
    r = ctl(rig, "stop")
    assert r.returncode == 0 and "STOPPING" in r.stdout
    wait_for(lambda: status(rig["sock"])["mode"] == "HOLD", 10.0, "HOLD after the controlled stop", rig["daemon"])
    time.sleep(0.5)
    y0 = true_wrist(rig["emu_sock"])
    time.sleep(1.0)
    y1 = true_wrist(rig["emu_sock"])
    assert np.linalg.norm(y1 - y0) < 1e-3  # holding still
    assert circle_distance(y1, **FIG3) < 3e-3  # on the path
    s = status(rig["sock"])
    assert s["mode"] == "HOLD" and not s["faults"]
    reasons = [t["reason"] for t in s["transitions"]]
    assert any(r.startswith("controlled stop done") for r in reasons)


def _lapse_bound(s_before, s_after):
    missed = s_after["loop"]["missed_cycles"] - s_before["loop"]["missed_cycles"]
    return 0.2 + PERIOD * (1 + missed) + 1e-6


def test_a_jog_that_is_not_renewed_stops_within_the_lease_plus_one_period(rig):
    s0 = status(rig["sock"])
    r = ctl(rig, "jog", "--joint", "1", "--velocity", "0.2")  # one request, never renewed
    assert r.returncode == 0, r.stderr
    s = wait_for(lambda: (lambda x: x if x["mode"] == "HOLD" and x["jog"]["last_lapse"] else None)(
        status(rig["sock"])), 5.0, "the jog to lapse", rig["daemon"])
    assert s["jog"]["last_lapse"]["after_s"] <= _lapse_bound(s0, s)
    assert "jog lease lapsed" in s["transitions"][-1]["reason"]
    time.sleep(0.5)
    qd = np.array(status(rig["emu_sock"])["qd"])
    assert abs(qd[0]) < 0.02  # the true waist has stopped


def test_a_killed_jog_client_stops_the_arm(rig):
    s0 = status(rig["sock"])
    p = cli_popen("--socket", rig["sock"], "jog", "--joint", "1", "--velocity", "-0.2", "--for", "30",
                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: status(rig["sock"])["mode"] == "JOG", 20.0, "JOG")
        time.sleep(0.6)  # renewing (that renewals keep a jog alive is tested in test_cli_client)
        p.kill()
        s = wait_for(lambda: (lambda x: x if x["mode"] == "HOLD" else None)(status(rig["sock"])), 5.0,
                     "HOLD after the client died", rig["daemon"])
    finally:
        p.kill()
        p.wait(5)
    assert s["jog"]["last_lapse"]["after_s"] <= _lapse_bound(s0, s)
    assert s["transitions"][-1]["reason"].startswith("jog lease lapsed")  # not ended by the client
    time.sleep(0.5)
    assert abs(status(rig["emu_sock"])["qd"][0]) < 0.02


def test_estop_gives_zero_volts_at_once(rig):
    emu_sock = rig["emu_sock"]
    assert status(rig["sock"])["mode"] == "HOLD"
    assert max(abs(v) for v in status(emu_sock)["applied_voltage_V"]) > 0.1  # holding against gravity
    r = ctl(rig, "estop")
    assert r.returncode == 0 and "ESTOP" in r.stdout
    u = wait_for(lambda: (lambda v: v if all(x == 0.0 for x in v) else None)(
        status(emu_sock)["applied_voltage_V"]), 5.0, "0 V at the emulator")  # same cycle: test_runtime_modes
    assert u == [0.0, 0.0, 0.0, 0.0]
    assert status(emu_sock)["state"] == "DISABLED"
    assert status(rig["sock"])["u"] == [0.0, 0.0, 0.0, 0.0]
    r = ctl(rig, "hold")  # latched (issue 10): refused until an explicit reset
    assert r.returncode == 1 and "in ESTOP" in r.stderr and "reset first" in r.stderr
    assert status(rig["sock"])["mode"] == "ESTOP"
    r = ctl(rig, "reset")
    assert r.returncode == 0 and "DISABLED" in r.stdout
    assert ctl(rig, "hold").returncode == 0  # hold again before the arm sags (0 V backdrives it)


def test_bad_commands_are_clear_one_line_errors(rig):
    r = ctl(rig, "start", "--path", "nowhere")
    assert r.returncode == 2 and "unknown path 'nowhere'" in r.stderr and "Traceback" not in r.stderr
    r = ctl(rig, "start", "--speed", "900")
    assert r.returncode == 2 and "exceeds the limit 200 mm/s" in r.stderr
    r = ctl(rig, "jog", "--axis", "x", "--velocity", "500")
    assert r.returncode == 2 and "exceeds the limit 0.05 m/s" in r.stderr
    r = ctl(rig, "jog", "--joint", "7", "--velocity", "0.1")
    assert r.returncode == 2 and "invalid choice: 7" in r.stderr
    r = ctl(rig, "reset")  # in HOLD: nothing latched
    assert r.returncode == 1 and "nothing to reset (mode HOLD)" in r.stderr
    r = cli("--socket", str(rig["tmp"] / "missing.sock"), "status")
    assert r.returncode == 1 and "no such socket" in r.stderr


def test_cable_pull_faults_with_zero_volts_and_a_dump_then_reset_and_start_work(rig):
    sock, emu_sock = rig["sock"], rig["emu_sock"]
    assert ctl(rig, "start", "--path", "paper-fig3").returncode == 0
    wait_for(lambda: status(sock)["path_check_armed"], 20.0, "convergence", rig["daemon"])
    reply = emulator_inject(emu_sock, kind="silent", count=600)  # 0.6 s without the cable
    assert reply["ok"], reply
    s = wait_for(lambda: (lambda x: x if x["mode"] == "FAULT" else None)(status(sock)), 5.0, "FAULT", rig["daemon"])
    f = s["faults"][0]
    assert f["code"] == "ENCODER_STALE" and "(limit 200 ms)" in f["reason"]
    assert s["u"] == [0.0, 0.0, 0.0, 0.0]  # commanded at once
    # the cable is cut, so the emulator's own watchdog (0.5 s here) takes it to 0 V
    wait_for(lambda: status(emu_sock)["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0], 10.0, "0 V at the emulator")
    # a flight-recorder dump exists in the state directory
    state = str(rig["tmp"] / "controller-state")
    r = wait_for(lambda: (lambda x: x if "encoder_stale" in x.stdout else None)(
        cli("recorder", "--state-dir", state, "list")), 10.0, "a flight-recorder dump")
    assert r.returncode == 0
    # latched until reset, also once the cable is back
    wait_for(lambda: "WATCHDOG" in status(sock)["firmware"]["faults"], 10.0,
             "the cable back, and the firmware's latched WATCHDOG seen by the daemon")
    assert status(sock)["mode"] == "FAULT"
    r = ctl(rig, "start")
    assert r.returncode == 1 and "reset first" in r.stderr
    assert ctl(rig, "reset").returncode == 0
    wait_for(lambda: status(sock)["mode"] == "DISABLED" and not status(sock)["faults"], 5.0, "DISABLED after reset")
    wait_for(lambda: not status(emu_sock)["faults"], 5.0, "the emulator's faults cleared")
    assert ctl(rig, "hold").returncode == 0
    r = ctl(rig, "start", "--path", "paper-fig3")
    assert r.returncode == 0, r.stderr
    wait_for(lambda: status(sock)["path_check_armed"], 20.0, "convergence after reset", rig["daemon"])
    assert status(sock)["mode"] == "PATH"


def test_sigterm_is_a_controlled_stop_then_disable_and_exit_0(rig):
    d, emu_sock = rig["daemon"], rig["emu_sock"]
    assert status(rig["sock"])["mode"] == "PATH"
    code = terminate(d, signal.SIGTERM, timeout=30.0)
    assert code == 0, log_of(d)[-2000:]
    text = log_of(d)
    assert "SIGTERM: controlled stop" in text and "stopped: 0 V, firmware disabled" in text
    e = status(emu_sock)
    assert e["state"] == "DISABLED" and not e["watchdog_tripped"]  # disabled by the daemon, not its death
    assert e["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0]
    assert any("STOPPING=1" in m for _, m in rig["notify"].messages)
    # telemetry: a CSV with a header carrying the units, and rows of the run
    (csv_path,) = (rig["tmp"] / "telemetry").glob("*.csv")
    with open(csv_path) as fh:
        header = fh.readline().strip().split(",")
        rows = fh.readlines()
    assert header[0] == "t_s" and "q1_rad" in header and "u1_V" in header and "xi1_m" in header
    assert len(rows) > 100
    modes = {int(float(r.split(",")[header.index("mode")])) for r in rows}
    assert 3 in modes  # PATH was recorded


def test_sigkill_of_the_daemon_trips_the_emulator_watchdog(rig):
    procs, emu_sock = rig["procs"], rig["emu_sock"]
    d, sock = start_daemon(procs, rig["link"], "serial", name="daemon2", config=rig["cfg"])
    assert cli("--socket", sock, "start", "--path", "paper-fig3").returncode == 0
    wait_for(lambda: status(sock)["mode"] == "PATH" and status(emu_sock)["state"] == "ENABLED", 10.0, "PATH", d)
    time.sleep(0.5)
    d.send_signal(signal.SIGKILL)
    d.wait(10)
    e = wait_for(lambda: (lambda x: x if x["watchdog_tripped"] else None)(status(emu_sock)), 10.0,
                 "the emulator's watchdog to trip")
    wd = e["watchdog"]  # at its first check after the deadline (the emulator's own clock)
    assert wd["tripped_after_feed_s"] > wd["timeout_s"] >= wd["check_before_trip_s"] - wd["last_feed_s"], wd
    assert e["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0]
    assert any(f["code"] == "WATCHDOG" for f in e["faults"])


def test_a_restarted_daemon_reports_the_latched_watchdog_until_reset(rig):
    procs, emu_sock = rig["procs"], rig["emu_sock"]
    assert status(emu_sock)["watchdog_tripped"]  # left so by the SIGKILL test
    d, sock = start_daemon(procs, rig["link"], "serial", name="daemon3", config=rig["cfg"])
    s = wait_for(lambda: (lambda x: x if x["mode"] == "FAULT" else None)(status(sock)), 10.0, "FAULT", d)
    assert s["faults"][0]["code"] == "FIRMWARE_FAULT" and "WATCHDOG" in s["faults"][0]["reason"]
    r = cli("--socket", sock, "hold")
    assert r.returncode == 1 and "reset first" in r.stderr
    assert cli("--socket", sock, "reset").returncode == 0
    wait_for(lambda: status(sock)["mode"] == "DISABLED" and not status(emu_sock)["faults"], 5.0, "cleared", d)
    assert cli("--socket", sock, "hold").returncode == 0
    wait_for(lambda: status(emu_sock)["state"] == "ENABLED", 5.0, "the firmware enabled again", d)
    assert terminate(d) == 0
