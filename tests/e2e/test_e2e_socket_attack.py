"""Issue 11, end to end: attack a real daemon process while it follows a path, then stop the arm.

``cpmctl emulator --clock realtime`` and ``cpmctl daemon`` run as separate processes on the shipped
configs (with the shared-machine settings of e2e_helpers.daemon_config, each explained there). The
attacker is tools/socket_attack.py in a third process: 5 clients that flood status and never read,
one line of 60000 '[', 1100 idle connections (the attacker raises its own RLIMIT_NOFILE; the daemon
runs with the usual default soft limit of 1024), and a flood of
big-integer lines, for 4 s. During the attack an estop on a new connection must be answered and
the emulator (the plant) must apply 0 V within 250 ms of sending it, with no fault before it; after
it, the daemon still answers status.

Under the current machine load this test may see unrelated encoder faults until the fault-policy
branch merges; the limits are not relaxed to hide them.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time

import pytest
from e2e_helpers import REPO, Procs, daemon_config, log_of, start_daemon, start_emulator, status, wait_for

from cpmctl import ipc

pytestmark = pytest.mark.slow

ATTACK_S = 4.0
DAEMON_NOFILE = 1024
ESTOP_TO_0V = 0.250  # s: the bound, from sending estop to 0 V applied at the plant


def test_estop_gets_through_an_attack_on_the_control_socket_while_following_a_path(tmp_path):
    procs = Procs(tmp_path)
    attacker = None
    try:
        _, link, emu_sock = start_emulator(procs, "serial")
        # the daemon gets the usual default soft limit (systemd's LimitNOFILE=1024:...), fewer
        # descriptors than the attack opens; it inherits this process's limit at fork
        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(soft, DAEMON_NOFILE), hard))
        try:
            d, sock = start_daemon(procs, link, "serial", config=daemon_config(tmp_path))
        finally:
            resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))
        with open(f"/proc/{d.pid}/limits") as fh:
            line = next(ln for ln in fh if ln.startswith("Max open files"))
        assert int(line.split()[3]) <= DAEMON_NOFILE < 1100
        r = ipc.request(sock, {"cmd": "start", "path": "paper-fig4", "controller": "robust"}, timeout=5.0)
        assert r["ok"], r
        wait_for(lambda: status(sock)["path_check_armed"], 30.0, "the path check to arm (on the path)", d)

        attacker = subprocess.Popen([sys.executable, str(REPO / "tools" / "socket_attack.py"), "--socket", sock,
                                     "--seconds", str(ATTACK_S)], stdout=subprocess.PIPE, text=True)
        time.sleep(ATTACK_S - 1.0)  # idle connections made, floods running
        assert attacker.poll() is None, "the attack ended early"
        t0 = time.monotonic()
        reply = ipc.request(sock, {"cmd": "estop"}, timeout=5.0)
        t_reply = time.monotonic() - t0
        assert reply["ok"] is True, reply
        while True:
            v = status(emu_sock)["applied_voltage_V"]
            t_zero = time.monotonic() - t0
            if all(x == 0.0 for x in v) or t_zero > 5.0:
                break
            time.sleep(0.002)
        out, _ = attacker.communicate(timeout=30)
        attacker = None
        counts = json.loads(out.strip().splitlines()[-1])

        st = wait_for(lambda: status(sock), 10.0, "the daemon to answer status after the attack", d)
        info = (f"estop reply {t_reply * 1e3:.1f} ms, 0 V at the plant {t_zero * 1e3:.1f} ms; "
                f"attacker {counts}; socket {st['socket']}; faults {st['faults']}")
        assert st["faults"] == [], info  # no fault before (or after) the estop
        last = st["transitions"][-1]
        assert (last["from"], last["to"], last["reason"]) == ("PATH", "ESTOP", "estop command"), info
        assert all(x == 0.0 for x in v) and t_zero <= ESTOP_TO_0V, info
        # the attack happened as described, and the daemon defended as designed
        assert counts["idle_connected"] == 1100 and counts["bigint_lines"] > 0, info
        assert "longer than" in counts["nested_reply"], info
        sk = st["socket"]
        assert sk["shed"] >= 1100 - sk["max_clients"] and sk["refused_lines"] > 0, info
        assert sk["server_errors"] == 0, info
        assert d.poll() is None, log_of(d)[-3000:]
    finally:
        if attacker is not None:
            attacker.kill()
            attacker.wait(10)
        procs.close()
