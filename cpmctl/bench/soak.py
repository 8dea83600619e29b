"""The soak benchmark: an operator session against the README topology (a benchmark, not a test).

:func:`run_soak` starts ``cpmctl emulator --clock realtime`` and ``cpmctl daemon`` as separate
processes with the shipped configs UNMODIFIED (:mod:`cpmctl.bench.topology`), runs
``cpmctl status --watch`` beside them as an operator would, and plays :data:`TIMELINE` (the one
table of the session) while it polls the daemon's status every :data:`POLL_S`.

Per run it reports every fault with its code and reason and the step it came in (an ``estop``
is not a fault: it is counted apart under ``estops``), every refused command, the worst
transversal error of each approach from ``judge_after_s`` after its start (the daemon's
estimate over every PATH cycle: the status's ``path_error_windows``, the worst of each ~0.1 s
publication window, so the polls need not be fast to see every cycle), the loop's figures (over the whole
session, and over the cycles the loop spun for, i.e. those that drove the motors: ``loop.spinning``
of the status), and the
CPU use of the daemon and of the emulator process per step, from ``/proc/PID/stat``.
A run with a fault or a refused command is a defect (``defects``), never an accepted outcome.
Each fault also says whether the emulator's own process had stopped running just before it
(``emulator_gap_ms``, from the emulator's ``host_gaps``; docs/emulator-time.md): such a silence
of the emulated firmware is an artefact of the host that the real microcontroller never has,
but the daemon cannot tell it from a dead firmware, so it stays a defect.
Top-level figures are the medians over the runs.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

from cpmctl.bench.cycle import DEFAULT_CONTROLLER, DEFAULT_EMULATOR, BenchUnavailable, _log
from cpmctl.bench.topology import Topology, check_transport, cpu_seconds, median_of

# s between status polls: the rate of `status --watch` beside it. Polls at 20 Hz, as before the
# daemon kept the windows' worst errors, took the loop's period error p99 from ~26 us to 259-417 us
# (docs/realtime.md, "Where the live cycle's time goes"): the observer set the figure it measured.
POLL_S = 0.5
JOG_RENEW_S = 0.05  # s: a jog lease is renewed this often, as `cpmctl jog --for` does
EMULATOR_GAP_WINDOW_S = 0.1  # s before a fault in which a gap of the emulator is taken as its cause


@dataclass(frozen=True)
class Step:
    """One operator action: send ``request`` (None: only wait), then hold ``hold_s`` seconds.

    ``renew``: re-send the request every JOG_RENEW_S while holding, then end it with
    ``{"cmd": "jog", "stop": true}`` (a jog under its lease). ``judge_after_s``: an approach;
    its worst transversal error is taken from this long after the start. ``driving``: the
    motors are meant to be powered during the step (its CPU use is booked as driving)."""

    name: str
    request: dict | None
    hold_s: float
    driving: bool = False
    renew: bool = False
    judge_after_s: float | None = None


START_FIG3 = {"cmd": "start", "path": "paper-fig3", "controller": "robust", "speed": 0.1}  # 100 mm/s
STOP_S = 3.0  # s after stop: the 0.1 m/s ramp at 0.25 m/s^2 takes 0.4 s, then HOLD

# THE operator session of issue 10 (item 5). Requests are control-socket JSON (SI units). The estop
# latches (mode ESTOP, 0 V) for its 15 s; the reset after it is what leaves ESTOP, so it succeeds.
TIMELINE: tuple[Step, ...] = (
    Step("idle", None, 15.0),
    Step("start paper-fig3", START_FIG3, 60.0, driving=True, judge_after_s=15.0),
    Step("stop", {"cmd": "stop"}, STOP_S, driving=True),
    Step("start paper-fig4", {"cmd": "start", "path": "paper-fig4", "controller": "robust"}, 40.0,
         driving=True, judge_after_s=15.0),
    Step("stop", {"cmd": "stop"}, STOP_S, driving=True),
    Step("jog joint 1", {"cmd": "jog", "joint": 1, "velocity": 0.1}, 2.0, driving=True, renew=True),
    Step("estop", {"cmd": "estop"}, 15.0),
    Step("reset", {"cmd": "reset"}, 1.0),
    Step("start paper-fig3 again", START_FIG3, 25.0, driving=True, judge_after_s=15.0),
    Step("stop", {"cmd": "stop"}, STOP_S, driving=True),
)

# The short session of the slow test and of `bench --quick`: idle, one approach, the path, stop.
SHORT_TIMELINE: tuple[Step, ...] = (
    Step("idle", None, 3.0),
    Step("start paper-fig3", START_FIG3, 25.0, driving=True, judge_after_s=15.0),
    Step("stop", {"cmd": "stop"}, STOP_S, driving=True),
)

_SUMMARY_KEYS = ("period_error_us_p50", "period_error_us_p99", "exec_us_p50", "exec_us_p99", "exec_cpu_us_p50",
                 "exec_cpu_us_p99", "cycles")

GOALS = {"faults": 0, "transversal_max_mm": 2.0, "period_error_us_p99": 100.0, "exec_us_p99": 250.0}


def run_soak(runs: int = 3, transport: str = "serial", timeline: tuple[Step, ...] = TIMELINE,
             controller_config: str | None = None, emulator_config: str | None = None,
             ready_timeout: float = 180.0) -> dict:
    """``runs`` sessions of ``timeline``; every run, the medians and the goals."""
    check_transport(transport, runs)
    ctl = str(controller_config or DEFAULT_CONTROLLER)
    emu = str(emulator_config or DEFAULT_EMULATOR)
    results = []
    with tempfile.TemporaryDirectory(prefix="cpmctl-soak-") as tmp:
        for k in range(runs):
            _log(f"soak run {k + 1} of {runs} over {transport} ({sum(s.hold_s for s in timeline):.0f} s)")
            with Topology(f"{tmp}/run{k}", ctl, emu, transport, ready_timeout=ready_timeout, what="soak") as topo:
                results.append(_Session(topo, timeline).play())

    def med(key: str, sub: str | None = None):
        return median_of((r[sub] if sub else r).get(key) for r in results)

    out = {
        "soak_transport": transport,
        "soak_faults": med("fault_count"),
        "soak_estops": med("estops"),
        "soak_transversal_max_mm": med("transversal_max_mm"),
        "soak_period_error_us_p99": med("period_error_us_p99", "loop_spinning"),
        "soak_exec_us_p50": med("exec_us_p50", "loop_spinning"),
        "soak_exec_us_p99": med("exec_us_p99", "loop_spinning"),
        "soak_exec_cpu_us_p50": med("exec_cpu_us_p50", "loop_spinning"),
        "soak_exec_cpu_us_p99": med("exec_cpu_us_p99", "loop_spinning"),
        "soak_spinning_cycles": med("cycles", "loop_spinning"),
        "soak_missed_cycles": med("missed_cycles", "loop"),
        "soak_loop_all_cycles": {key: med(key, "loop") for key in results[0]["loop"]},
        "soak_cpu": {key: med(key, "cpu") for key in results[0]["cpu"]},
        "soak_runs_with_defects": sum(1 for r in results if r["defects"]),
        "soak_runs": results,
        "soak_timeline": [{"step": s.name, "request": s.request, "hold_s": s.hold_s} for s in timeline],
    }
    got = {"faults": out["soak_faults"], "transversal_max_mm": out["soak_transversal_max_mm"],
           "period_error_us_p99": out["soak_period_error_us_p99"], "exec_us_p99": out["soak_exec_us_p99"]}
    out["soak_goals"] = {k: {"goal": g, "median": got[k], "met": None if got[k] is None else bool(got[k] <= g)}
                         for k, g in GOALS.items()}
    return out


def emulator_gap_before(fault_time: float | None, recent, window_s: float = EMULATOR_GAP_WINDOW_S) -> float | None:
    """The longest gap [ms] of the emulator process (its status ``host_gaps.recent``: [end, length]
    on CLOCK_MONOTONIC, the daemon's fault clock) that overlaps the ``window_s`` before a fault at
    ``fault_time``, or None: whether the emulated firmware itself was not running just before."""
    if fault_time is None:
        return None
    worst = None
    for end, gap in recent or []:
        if end - gap <= fault_time and end >= fault_time - window_s:
            worst = gap if worst is None else max(worst, gap)
    return None if worst is None else round(worst * 1e3, 1)


class _Session:
    """One operator session on a running topology."""

    def __init__(self, topo: Topology, timeline: tuple[Step, ...]):
        self.topo = topo
        self.timeline = timeline
        self.t0 = time.monotonic()
        self.faults: list[dict] = []
        self._seen: set[tuple] = set()
        self.refused: list[dict] = []
        self.resets = 0
        self.estops = 0
        self.status: dict = {}
        self.polls = 0
        self.poll_errors = 0
        self.step_name = "start-up"
        self.emulator_gaps: dict = {}

    def play(self) -> dict:
        from cpmctl import ipc

        topo = self.topo
        with open(f"{topo.tmp}/watch.log", "w") as watch_log:  # the child keeps its own copy
            watch = subprocess.Popen([sys.executable, "-m", "cpmctl", "--socket", topo.ctl_sock, "status", "--watch"],
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=watch_log)
        steps, approaches = [], []
        pids = {"daemon": topo.daemon.pid, "emulator": topo.emulator.pid}
        cpu_by = {f"{who}_{kind}": [0.0, 0.0] for who in pids for kind in ("idle", "driving")}  # [cpu s, wall s]
        try:
            with ipc.JsonLineClient(topo.ctl_sock, 2.0) as client:
                self.client = client
                self.poll()
                for step in self.timeline:
                    topo.daemon.check()
                    topo.emulator.check()
                    self.step_name = step.name
                    cpu0 = {w: cpu_seconds(p) for w, p in pids.items()}
                    t_start = time.monotonic()
                    reply = self.send(step)
                    errs: dict[float, float] = {}  # window end time -> its worst error [mm]
                    self.hold(step, t_start, errs)
                    wall = time.monotonic() - t_start
                    rec = {"step": step.name, "t_s": round(t_start - self.t0, 3), "ok": reply.get("ok"),
                           "mode_at_end": self.status.get("mode")}
                    for who, pid in pids.items():
                        c1 = cpu_seconds(pid)
                        pct = None if c1 is None or cpu0[who] is None else 100.0 * (c1 - cpu0[who]) / wall
                        rec[f"cpu_{who}_pct"] = None if pct is None else round(pct, 1)
                        if pct is not None:
                            acc = cpu_by[f"{who}_{'driving' if step.driving else 'idle'}"]
                            acc[0] += c1 - cpu0[who]
                            acc[1] += wall
                    steps.append(rec)
                    if step.judge_after_s is not None:
                        approaches.append({"step": step.name, "judged_from_s": step.judge_after_s,
                                           "transversal_max_mm": round(max(errs.values()), 4) if errs else None,
                                           "samples": len(errs), "mode_at_end": self.status.get("mode")})
            self._attribute_faults()
        finally:
            watch.terminate()
            try:
                watch.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                watch.kill()
                watch.wait()
        loop = self.status.get("loop") or {}
        spinning = loop.get("spinning") or {}
        sleeping = loop.get("sleeping") or {}
        worst = [a["transversal_max_mm"] for a in approaches]
        defects = [f"fault {f['code']} in step {f['step']!r}: {f['reason']}" for f in self.faults]
        defects += [f"{r['step']!r} refused: {r['error']}" for r in self.refused]
        defects += [f"approach {a['step']!r} never judged on the path" for a in approaches if a["samples"] == 0]
        return {
            "fault_count": len(self.faults),
            "faults": self.faults,
            "estops": self.estops,
            "refused": self.refused,
            "operator_resets_after_fault": self.resets,
            "approaches": approaches,
            "transversal_max_mm": None if None in worst or not worst else max(worst),
            "loop": {k: loop.get(k) for k in ("period_error_us_p50", "period_error_us_p99", "exec_us_p50",
                                               "exec_us_p99", "exec_us_max", "exec_cpu_us_p50", "exec_cpu_us_p99",
                                               "missed_cycles", "cycles")},
            "loop_spinning": {k: spinning.get(k) for k in _SUMMARY_KEYS},
            "loop_sleeping": {k: sleeping.get(k) for k in _SUMMARY_KEYS},
            "cpu": {f"{k}_pct": (round(100.0 * c / w, 1) if w > 0 else None) for k, (c, w) in cpu_by.items()},
            "steps": steps,
            "emulator_host_gaps": self.emulator_gaps,
            "status_polls": self.polls,
            "status_poll_errors": self.poll_errors,
            "defects": defects,
        }

    def _attribute_faults(self) -> None:
        """Ask the emulator which gaps of its own it had (``host_gaps``), and mark each fault that
        followed one (``emulator_gap_ms``): the emulated firmware was silent because its process
        was not running, which the real microcontroller never is (docs/emulator-time.md)."""
        from cpmctl import ipc
        from cpmctl.errors import TransportError

        try:
            gaps = ipc.request(self.topo.emu_sock, {"cmd": "status"}).get("host_gaps") or {}
        except TransportError:
            self.topo.emulator.check()
            gaps = {}
        longest = gaps.get("longest_s")
        self.emulator_gaps = {"count": gaps.get("count"),
                              "longest_ms": None if longest is None else round(longest * 1e3, 1),
                              "recent_over_10ms": len(gaps.get("recent") or [])}
        for f in self.faults:
            f["emulator_gap_ms"] = emulator_gap_before(f.get("time"), gaps.get("recent"))

    def send(self, step: Step) -> dict:
        if step.request is None:
            return {"ok": True}
        if self.status.get("mode") == "FAULT" and step.request["cmd"] not in ("reset", "estop"):
            # A fault latched in an earlier step (reported there): reset as an operator would,
            # so the rest of the session is still measured.
            self.resets += 1
            self.request({"cmd": "reset"})
        reply = self.request(step.request)
        if not reply.get("ok"):
            self.refused.append({"step": step.name, "t_s": round(time.monotonic() - self.t0, 3),
                                 "error": reply.get("error")})
        elif step.request["cmd"] == "estop":
            self.estops += 1
        return reply

    def hold(self, step: Step, t_start: float, errs: dict[float, float]) -> None:
        end = t_start + step.hold_s
        next_renew = t_start + JOG_RENEW_S
        while True:
            now = time.monotonic()
            if now >= end:
                break
            if step.renew and now >= next_renew:
                self.request(step.request)
                next_renew += JOG_RENEW_S
            time.sleep(min(POLL_S, JOG_RENEW_S if step.renew else POLL_S, max(0.0, end - now)))
            self._judge(step, t_start, self.poll(), errs)
        if step.renew:
            self.request({"cmd": "jog", "stop": True})
        self._judge(step, t_start, self.poll(), errs)

    @staticmethod
    def _judge(step: Step, t_start: float, st: dict, errs: dict[float, float]) -> None:
        """Collect the windows (status ``path_error_windows``: end time on the daemon's clock,
        CLOCK_MONOTONIC like ours, and the worst error of its PATH cycles) that end at least
        ``judge_after_s`` after the start (a window covers the ~0.1 s before its end); each
        window once, however many polls show it."""
        if step.judge_after_s is None:
            return
        judged_from = t_start + step.judge_after_s
        for t, worst_mm in st.get("path_error_windows") or []:
            if t >= judged_from:
                errs[t] = float(worst_mm)

    def poll(self) -> dict:
        st = self.request({"cmd": "status"})
        if "mode" not in st:
            self.poll_errors += 1
            return self.status
        self.polls += 1
        self.status = st
        step = self.step_name
        for f in st.get("faults") or []:
            key = (f.get("code"), f.get("time"))
            if key not in self._seen:
                self._seen.add(key)
                self.faults.append({"step": step, "t_s": round(time.monotonic() - self.t0, 3),
                                    "code": f.get("code"), "reason": f.get("reason"), "time": f.get("time")})
        return st

    def request(self, obj: dict) -> dict:
        from cpmctl.errors import TransportError

        try:
            return self.client.request(obj)
        except TransportError as err:
            self.topo.daemon.check()  # a dead daemon is a BenchUnavailable naming its last words
            raise BenchUnavailable(f"soak: control socket: {err}") from err
