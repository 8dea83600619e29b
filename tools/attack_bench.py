"""Figures for issue 11: estop latency and loop timing with and without an attack on the control
socket, against real processes (``cpmctl emulator --clock realtime`` + ``cpmctl daemon``, the
shipped configs with the shared-machine settings of tests/e2e_helpers.daemon_config, or with the
shipped loop settings unchanged under ``--shipped-loop``).

    python tools/attack_bench.py --trials 20 --json

Three runs, each on a fresh emulator + daemon pair: ``baseline`` (nobody else on the socket),
``attack`` (tools/socket_attack.py in its own process: 5 never-reading clients, a deeply nested
line, 1100 idle connections, big-integer and 64 KiB line floods) and ``attack_elsewhere`` (the same
attack on a decoy JsonLineServer with the daemon's limits in a third process: the CPU contention of
the attack without its GIL contention, i.e. what moving the socket into another process would
leave; the decoy's own estop reply latency under attack is reported as ``decoy_estop_reply``).
In each run, ``--trials`` times: start the robust law on paper-fig4, follow for ``--follow`` s,
send ``estop`` on a NEW connection and measure (client side, time.monotonic) the time to its
reply and the time until the emulator reports 0 V applied on all four axes. The daemon's own
loop statistics (missed cycles, period error, execution time, over the run's whole life) and its
socket counters are reported with them.

Why a script under tools/ and not ``cpmctl bench --only attack``: it needs the emulator, the
daemon and the attacker as separate processes (the point is the daemon's own process), which the
in-process bench does not start, and the bench module is being reworked on another branch.
Timing figures from a loaded machine are not the daemon's: re-measure on an idle one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "tools"))

import numpy as np  # noqa: E402
from e2e_helpers import CONFIG, Procs, daemon_config, start_daemon, start_emulator, status, wait_for  # noqa: E402

from cpmctl import ipc  # noqa: E402

ATTACKER = REPO / "tools" / "socket_attack.py"


def _pct(xs: list[float]) -> dict:
    if not xs:
        return {"n": 0}
    a = np.asarray(xs) * 1e3
    return {"n": len(xs), "p50_ms": round(float(np.percentile(a, 50)), 3),
            "p99_ms": round(float(np.percentile(a, 99)), 3), "max_ms": round(float(a.max()), 3)}


def estop_trial(sock: str, emu_sock: str, follow: float) -> tuple[float, float, dict]:
    """(reply latency [s], time to 0 V at the plant [s], the start reply) of one estop while following."""
    r = ipc.request(sock, {"cmd": "start", "path": "paper-fig4", "controller": "robust"}, timeout=5.0)
    if not r.get("ok"):
        return float("nan"), float("nan"), r
    time.sleep(follow)
    t0 = time.monotonic()
    reply = ipc.request(sock, {"cmd": "estop"}, timeout=5.0)
    t_reply = time.monotonic() - t0
    if not reply.get("ok"):
        return float("nan"), float("nan"), reply
    while True:
        v = status(emu_sock)["applied_voltage_V"]
        if all(x == 0.0 for x in v):
            return t_reply, time.monotonic() - t0, r
        if time.monotonic() - t0 > 5.0:
            return t_reply, float("nan"), {"ok": False, "error": f"plant still at {v} V after 5 s"}
        time.sleep(0.002)


def decoy_main(path: str) -> int:
    """A control socket with the daemon's limits and no loop behind it (the attack_elsewhere target)."""
    from cpmctl.config.runtime import SocketConfig
    from cpmctl.ipc import JsonLineServer

    srv = JsonLineServer(path, lambda req: {"mode": "DISABLED"}, limits=SocketConfig().limits()).start()
    try:
        while True:
            time.sleep(1.0)
    finally:
        srv.close()


def one_run(tmp: Path, name: str, attack: str, trials: int, follow: float, shipped_loop: bool) -> dict:
    run_dir = tmp / name
    run_dir.mkdir()
    procs = Procs(run_dir)
    attacker = decoy = None
    decoy_replies: list[float] = []
    try:
        _, link, emu_sock = start_emulator(procs, "serial", config=CONFIG / "emulator.yaml")
        cfg = daemon_config(run_dir)
        if shipped_loop:
            import yaml

            data = yaml.safe_load(Path(cfg).read_text())
            shipped = yaml.safe_load((CONFIG / "controller.yaml").read_text())
            data["loop"] = shipped["loop"]
            Path(cfg).write_text(yaml.safe_dump(data))
        d, sock = start_daemon(procs, link, "serial", config=cfg)
        time.sleep(1.0)
        target = sock
        if attack == "elsewhere":
            target = str(run_dir / "decoy.sock")
            decoy = subprocess.Popen([sys.executable, __file__, "--decoy", target])
            wait_for(lambda: os.path.exists(target), 30.0, "decoy socket", decoy)
        if attack:
            attacker = subprocess.Popen([sys.executable, str(ATTACKER), "--socket", target, "--seconds", "3600"],
                                        stdout=subprocess.PIPE, text=True)
            time.sleep(1.5)  # the idle connections and the floods are up
        replies, zeros, errors = [], [], []
        for _ in range(trials):
            t_reply, t_zero, info = estop_trial(sock, emu_sock, follow)
            if t_reply == t_reply:
                replies.append(t_reply)
            if t_zero == t_zero:
                zeros.append(t_zero)
            else:
                errors.append(info.get("error", str(info)))
            if decoy is not None:
                t0 = time.monotonic()
                ipc.request(target, {"cmd": "estop"}, timeout=5.0)
                decoy_replies.append(time.monotonic() - t0)
        attack_counts = None
        if attacker is not None:
            attacker.terminate()
            out, _ = attacker.communicate(timeout=20)
            attack_counts = json.loads(out.strip().splitlines()[-1]) if out.strip() else None
            attacker = None
        st = wait_for(lambda: status(sock), 10.0, "daemon status after the run", d)
        loop = st["loop"]
        return {
            "estop_reply": _pct(replies),
            "estop_to_0V_at_plant": _pct(zeros),
            "errors": errors[:5],
            "loop": {k: loop[k] for k in ("cycles", "missed_cycles", "overruns", "period_error_us_p50",
                                          "period_error_us_p99", "period_error_us_max", "exec_us_p50",
                                          "exec_us_p99", "exec_us_max")},
            "faults": [f"{f['code']}: {f['reason']}" for f in st["faults"]],
            "socket": st.get("socket"),
            "attacker": attack_counts,
            **({"decoy_estop_reply": _pct(decoy_replies)} if decoy is not None else {}),
        }
    finally:
        for p in (attacker, decoy):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
        procs.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--follow", type=float, default=0.3, help="s of path following before each estop")
    ap.add_argument("--shipped-loop", action="store_true", help="keep config/controller.yaml's loop section")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--decoy", metavar="PATH", help=argparse.SUPPRESS)  # internal: serve a decoy socket
    a = ap.parse_args()
    if a.decoy:
        return decoy_main(a.decoy)
    with tempfile.TemporaryDirectory(prefix="socket-bench-") as tmp:
        out = {"machine": {"cpus": os.cpu_count(), "loadavg_1m": os.getloadavg()[0]},
               "baseline": one_run(Path(tmp), "baseline", "", a.trials, a.follow, a.shipped_loop),
               "attack": one_run(Path(tmp), "attack", "daemon", a.trials, a.follow, a.shipped_loop),
               "attack_elsewhere": one_run(Path(tmp), "attack_elsewhere", "elsewhere", a.trials, a.follow,
                                           a.shipped_loop)}
    out["machine"]["loadavg_1m_end"] = os.getloadavg()[0]
    print(json.dumps(out, indent=None if a.json else 1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
