"""`cpmctl experiment approach`: start each paper path from the emulator's rest pose, lock-step,
through the daemon's own Controller, and report how the arm gets onto the path (issue 10).

Per path (runs keyed by the path name), from the TRUE plant:
  faults                 faults latched during the run (and their reasons)
  converge_s             from the start until the transversal error stays under 1 mm
  transversal_max_mm     the largest transversal error from converge_s + SETTLE_S to the end: once
                         converged, how well the path is followed (the error passes 1 mm at
                         converge_s by definition, so the window starts a settle time later)
  joint_speed_max_rad_s  max |q_i'| per joint over the whole run
  wrist_speed_max_mm_s   max wrist speed during the approach: from the start until the hand-over
                         to path following (governed start) or until converge_s (direct start)
  saturated_cycles       cycles in which the controller clipped a voltage at the supply limit
plus approach_s (the hand-over time, None for a direct start) and the peaks of the following phase.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cpmctl.config.control import ControlConfig, load_control
from cpmctl.config.emulator import EmulatorConfig, load_emulator
from cpmctl.config.runtime import RuntimeSections, runtime_sections
from cpmctl.control.laws import DEFAULT
from cpmctl.errors import CommandError, CpmError
from cpmctl.experiments.runner import LOCKSTEP_WATCHDOG_S, _TruthInProcess, _TruthRemote, stderr_progress
from cpmctl.model.kinematics import output_jacobian_k, wrist_output_k
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.modes import Mode

PATHS = ("paper-fig3", "paper-fig4")
CONVERGED_M = 1e-3  # "stays under 1 mm"
SETTLE_S = 1.0  # s after converge_s where transversal_max_mm starts
DURATION_S = 15.0
SPEED_M_S = 0.1


def approach_metrics(t, dist, qd, wrist_speed, handover_index: int | None) -> dict:
    """The metrics above from sampled true values (pure NumPy).

    t (n,) [s] from the start; dist (n,) transversal distance [m]; qd (n, 4) [rad/s];
    wrist_speed (n,) [m/s]; handover_index: first sample of path following, None if direct."""
    t = np.asarray(t, float)
    dist = np.asarray(dist, float)
    above = np.nonzero(dist >= CONVERGED_M)[0]
    if len(above) == 0:
        k_conv = 0
    elif above[-1] + 1 < len(t):
        k_conv = int(above[-1] + 1)
    else:
        k_conv = None  # never converged
    out: dict = {"converge_s": None if k_conv is None else float(t[k_conv] - t[0])}
    if k_conv is not None:
        after = t >= t[k_conv] + SETTLE_S
        out["transversal_max_mm"] = float(1e3 * dist[after].max()) if np.any(after) else None
    else:
        out["transversal_max_mm"] = None
    out["joint_speed_max_rad_s"] = [float(v) for v in np.abs(qd).max(axis=0)]
    end = handover_index if handover_index is not None else (k_conv if k_conv is not None else len(t) - 1)
    end = max(int(end), 1)
    out["wrist_speed_max_mm_s"] = float(1e3 * np.max(wrist_speed[:end]))
    out["wrist_speed_max_follow_mm_s"] = float(1e3 * np.max(wrist_speed[end:])) if end < len(t) else None
    out["approach_s"] = None if handover_index is None else float(t[handover_index] - t[0])
    return out


def _drive(control: ControlConfig, ctl: Controller, truth, path: str, duration_s: float, progress) -> dict:
    period = ctl.period
    truth.handshake(ctl)
    reply = ctl.request({"cmd": "start", "path": path, "controller": DEFAULT.cli_name, "speed": SPEED_M_S})
    if not reply.get("ok"):
        raise CpmError(f"approach/{path}: start refused: {reply.get('error')}")
    governed = ctl.approach is not None
    planned = None if not governed else ctl.approach.describe(ctl.now)
    n = int(round(duration_s / period))
    t = np.arange(n) * period
    qd = np.empty((n, 4))
    dist = np.empty(n)
    ws = np.empty(n)
    approaching = np.zeros(n, dtype=bool)
    spec = control.path(path)
    P = control.model.P
    y = np.zeros(4)
    J = np.zeros((4, 4))
    step = max(1, n // 100)
    for k in range(n):
        ctl.cycle(ctl.now + period if k else ctl.now)
        truth.after_cycle()
        q, v, _ = truth.read()
        q = np.ascontiguousarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        qd[k] = v
        wrist_output_k(q, P, y)
        output_jacobian_k(q, P, J)
        dist[k] = spec.transversal_distance(y[None, :3])[0]
        ws[k] = float(np.linalg.norm((J @ v)[:3]))
        approaching[k] = ctl.approach is not None
        if progress is not None and k % step == 0:
            progress(k / n)
    handover = None
    if governed:
        idle = np.nonzero(~approaching)[0]
        handover = int(idle[0]) if len(idle) else None
    m = approach_metrics(t, dist, qd, ws, handover)
    if governed and handover is None:
        m["approach_s"] = None  # still approaching at the end of the run
    status = ctl.status()
    m["faults"] = len(status["faults"])
    m["fault_reasons"] = [f["reason"] for f in status["faults"]]
    m["saturated_cycles"] = int(ctl.saturated_cycles)
    m["governed"] = governed
    m["start_distance_mm"] = float(1e3 * dist[0])
    m["planned"] = planned
    m["final_mode"] = Mode(int(ctl.modes.mode)).name
    m["cycles"] = n
    return m


def run_one(control: ControlConfig, rt: RuntimeSections, emu_cfg: EmulatorConfig, path: str, duration_s: float,
            transport: str = "virtual", progress=None) -> dict:
    """One lock-step run from the scenario's own initial pose (the emulator's rest pose)."""
    if transport in ("serial", "slcan"):
        from cpmctl.experiments.remote import RemoteEmulator

        # as in runner.run_once: lock-step across processes is paced by the CPU, not the wall clock
        rt = dataclasses.replace(rt, transport=dataclasses.replace(rt.transport, watchdog_timeout=LOCKSTEP_WATCHDOG_S))
        remote = RemoteEmulator(emu_cfg, transport)
        try:
            return _drive(control, Controller(control, rt, remote.host_link), _TruthRemote(remote), path,
                          duration_s, progress)
        finally:
            remote.close()
    from cpmctl.emulator.inprocess import InProcessEmulator

    emu = InProcessEmulator(emu_cfg, transport=transport)
    try:
        return _drive(control, Controller(control, rt, emu.host_link), _TruthInProcess(emu), path, duration_s,
                      progress)
    finally:
        emu.close()


def run_approach_experiment(controller_cfg, emulator_cfg, duration=None, transport="virtual", progress=True) -> dict:
    control = load_control(controller_cfg)  # controller.yaml parsed once
    rt = runtime_sections(control.file)
    emu = load_emulator(emulator_cfg)
    duration = DURATION_S if duration is None else duration
    if duration <= SETTLE_S:
        raise CommandError(f"--duration {duration:g} s must be longer than the settle time {SETTLE_S:g} s")
    runs = {}
    for path in PATHS:
        prog = stderr_progress(f"approach/{path}") if progress else None
        runs[path] = run_one(control, rt, emu, path, duration, transport, prog)
    return {
        "experiment": "approach",
        "runs": runs,
        "start_q": list(emu.plant.initial_q),
        "speed_mm_s": 1e3 * SPEED_M_S,
        "converged_below_mm": 1e3 * CONVERGED_M,
        "settle_after_converge_s": SETTLE_S,
        "approach_config": dataclasses.asdict(rt.approach),
        "transport": transport,
        "emulator_config": emulator_cfg,
        "controller_config": controller_cfg,
    }


ROWS = ("faults", "governed", "start_distance_mm", "approach_s", "converge_s", "transversal_max_mm",
        "wrist_speed_max_mm_s", "saturated_cycles", "final_mode")


def print_table(out: dict) -> None:
    runs = out["runs"]
    names = list(runs)
    print(f"experiment approach (from q = {out['start_q']})")
    print(f"{'metric':26s}" + "".join(f"{n:>22s}" for n in names))
    for key in (*ROWS, "joint_speed_max_rad_s"):
        vals = [runs[n].get(key) for n in names]
        cells = []
        for v in vals:
            if isinstance(v, list):
                cells.append(f"{' '.join(f'{x:.2f}' for x in v):>22s}")
            elif isinstance(v, float):
                cells.append(f"{v:22.3f}")
            else:
                cells.append(f"{v!s:>22s}")
        print(f"{key:26s}" + "".join(cells))
