"""End to end over CAN: the emulator acts as an slcan USB-CAN adapter on a pty and the daemon uses
python-can's own ``slcan`` interface (``--transport can --can-interface slcan``).

python-can's slcan backend reads one byte per system call, so a cycle costs ~0.2 ms more than
over the serial link. (This test used to run plain state feedback, while CanLink still ended each drain at
the adapter's 'z' acknowledgement lines, which left the loop acting on samples 12-56 cycles old; see
test_transport_errors.) Checks: start with the robust law converges onto the circle, estop gives
0 V at the plant, SIGTERM is a controlled stop and exit 0.
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
from e2e_helpers import Procs, cli, daemon_config, log_of, start_daemon, start_emulator, status, terminate, wait_for

pytestmark = pytest.mark.slow

FIG3_CENTRE = np.array([0.5, 0.0, 0.0])  # vertical circle in the x-z plane, r = 0.1 m


def fig3_distance(p):
    d = np.asarray(p) - FIG3_CENTRE
    return float(np.hypot(d[1], np.hypot(d[0], d[2]) - 0.1))


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("slcan")
    procs = Procs(tmp)
    try:
        emu, link, emu_sock = start_emulator(procs, "slcan")
        cfg = daemon_config(tmp)
        d, sock = start_daemon(procs, link, "slcan", config=cfg)
        yield dict(daemon=d, sock=sock, emu_sock=emu_sock)
    finally:
        procs.close()


def test_over_slcan_start_converges_onto_the_circle(rig):
    sock, emu_sock = rig["sock"], rig["emu_sock"]
    s = status(sock)
    assert s["daemon"]["transport"].startswith("CAN slcan:")
    assert s["firmware"]["version"].startswith("1.0")
    r = cli("--socket", sock, "start", "--path", "paper-fig3", "--controller", "robust")
    assert r.returncode == 0, r.stderr
    wait_for(lambda: status(sock)["path_check_armed"], 30.0, "convergence onto the circle", rig["daemon"])
    time.sleep(1.0)
    errs = []
    for _ in range(10):
        time.sleep(0.1)
        errs.append(fig3_distance(status(emu_sock)["wrist_m"]))
    s = status(sock)
    assert s["mode"] == "PATH" and not s["faults"], s["faults"]
    assert max(errs) < 5e-3, errs
    assert s["controller"] == "robust"


def test_over_slcan_estop_gives_zero_volts(rig):
    r = cli("--socket", rig["sock"], "estop")
    assert r.returncode == 0
    wait_for(lambda: status(rig["emu_sock"])["applied_voltage_V"] == [0.0, 0.0, 0.0, 0.0], 5.0, "0 V")
    assert status(rig["emu_sock"])["state"] == "DISABLED"


def test_over_slcan_sigterm_exits_0(rig):
    assert cli("--socket", rig["sock"], "reset").returncode == 0  # the estop above latched (issue 10)
    assert cli("--socket", rig["sock"], "hold").returncode == 0
    d = rig["daemon"]
    assert terminate(d, signal.SIGTERM) == 0, log_of(d)[-2000:]
    assert "stopped: 0 V, firmware disabled" in log_of(d)
    e = status(rig["emu_sock"])
    assert e["state"] == "DISABLED" and not e["watchdog_tripped"]
