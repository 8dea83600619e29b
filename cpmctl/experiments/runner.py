"""Run one experiment run through the real pipeline: the daemon's Controller (protocol codec,
estimator, supervisor, law kernels) against the emulated TRUE plant, lock-step.

Nothing here re-implements control: :class:`cpmctl.runtime.controller.Controller` does every
cycle exactly as the daemon does; this module only sets the start pose, issues the same
``start`` command an operator would, steps the cycles and reads the plant's truth for metrics.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable

import numpy as np

from cpmctl.config.control import ControlConfig
from cpmctl.config.emulator import EmulatorConfig
from cpmctl.config.runtime import RuntimeSections
from cpmctl.errors import CpmError
from cpmctl.experiments.metrics import run_metrics
from cpmctl.experiments.scenarios import Experiment, RunSpec
from cpmctl.experiments.trace import RunTrace
from cpmctl.model.kinematics import inverse_kinematics_k, output_jacobian_k
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.modes import Mode

Progress = Callable[[float], None]
LOCKSTEP_WATCHDOG_S = 1.0  # firmware watchdog for cross-process lock-step runs [s]


def start_pose(control: ControlConfig, exp: Experiment) -> np.ndarray:
    """Joint angles of the experiment's start: a wrist point off the path, at the path's pitch."""
    y = control.path(exp.path).offset_point(exp.start_theta_rad, exp.start_radial_m, exp.start_normal_m)
    q = np.zeros(4)
    status = inverse_kinematics_k(y, control.model.P, float(control.elbow_sign), q)
    if status != 0:
        raise CpmError(f"{exp.name}: the start point {y[:3].tolist()} m is out of reach (IK status {status})")
    lim = control.model.joint_limits
    if np.any(q < lim[:, 0]) or np.any(q > lim[:, 1]):
        raise CpmError(f"{exp.name}: the start pose {q.round(3).tolist()} rad is outside the joint limits")
    return q


def with_start(emu_cfg: EmulatorConfig, q0: np.ndarray) -> EmulatorConfig:
    return dataclasses.replace(emu_cfg, plant=dataclasses.replace(emu_cfg.plant, initial_q=tuple(float(x) for x in q0)))


class _TruthInProcess:
    """The lock-step driver of the in-process emulator, and the plant's truth from it: the only
    caller of its ``service`` (the device's turn)."""

    def __init__(self, emu):
        self.emu = emu

    def handshake(self, ctl: Controller) -> None:
        ctl.handshake(sleep=self.emu.sleep)  # each wait of the handshake is the device's turn

    def after_cycle(self) -> None:
        self.emu.service()  # the plant takes this cycle's voltage command and advances

    def read(self):
        return self.emu.q, self.emu.qd, self.emu.applied_voltage


class _TruthRemote:
    """The plant's truth from an emulator process (its status socket)."""

    def __init__(self, remote):
        self.remote = remote

    def handshake(self, ctl: Controller) -> None:
        ctl.handshake()  # the emulator process runs on its own: the handshake waits for it

    def after_cycle(self) -> None:
        self.remote.await_cycle()

    def read(self):
        return self.remote.read()


def run_once(
    control: ControlConfig,
    rt: RuntimeSections,
    emu_cfg: EmulatorConfig,
    exp: Experiment,
    spec: RunSpec,
    duration_s: float,
    transport: str = "virtual",
    progress: Progress | None = None,
    telemetry=None,
) -> tuple[dict, RunTrace]:
    """One lock-step run. ``transport``: "virtual" (python-can virtual bus, in-process), "memory"
    (in-process queues), or "serial" / "slcan" (the emulator in another process, on a pty).
    ``telemetry``: the Controller's record sink (``offer(record)``), e.g. for ``--mcap``."""
    cfg = with_start(emu_cfg, start_pose(control, exp))
    if exp.deviation_limit_m is not None:
        rt = dataclasses.replace(rt, safety=dataclasses.replace(rt.safety, deviation_limit=exp.deviation_limit_m))
    if exp.capture_distance_m is not None:
        rt = dataclasses.replace(rt, approach=dataclasses.replace(rt.approach, capture_distance=exp.capture_distance_m))
    if transport in ("serial", "slcan"):
        from cpmctl.experiments.remote import RemoteEmulator

        # Lock-step across processes is paced by the CPU, not by the wall clock, and a shared
        # machine stalls a process for tens of ms now and then: the firmware's wall-clock
        # watchdog gets its longest allowed timeout here (it still trips if this process dies).
        rt = dataclasses.replace(rt, transport=dataclasses.replace(rt.transport, watchdog_timeout=LOCKSTEP_WATCHDOG_S))
        remote = RemoteEmulator(cfg, transport)
        try:
            ctl = Controller(control, rt, remote.host_link, telemetry=telemetry)
            return _drive(control, ctl, _TruthRemote(remote), exp, spec, duration_s, progress)
        finally:
            remote.close()
    from cpmctl.emulator.inprocess import InProcessEmulator

    emu = InProcessEmulator(cfg, transport=transport)
    try:
        ctl = Controller(control, rt, emu.host_link, telemetry=telemetry)
        return _drive(control, ctl, _TruthInProcess(emu), exp, spec, duration_s, progress)
    finally:
        emu.close()


def lockstep_reply_arrived(ctl: Controller) -> bool:
    """Whether the cycle just run had a fresh encoder sample: in lock-step the device's reply to
    the previous cycle's command. Lock-step has no deadline, so no cycle can be late; what it can
    miss is that reply (dropped or damaged on the way, or a sample the estimator rejects). A cycle without it counts as
    missed (``missed_cycles``). The first cycle is not counted: its state is the handshake's
    sample, which no cycle has used yet."""
    return ctl.sup.stale == 0


def _start_request(ctl: Controller, exp: Experiment, spec: RunSpec) -> None:
    req = {"cmd": "start", "path": exp.path, "controller": spec.controller, "speed": exp.speed_m_s}
    if spec.trajectory_start is not None:
        req["trajectory_start"] = spec.trajectory_start
    reply = ctl.request(req)
    if not reply.get("ok"):
        raise CpmError(f"{exp.name}/{spec.name}: start refused: {reply.get('error')}")


def _drive(control, ctl: Controller, truth, exp: Experiment, spec: RunSpec, duration_s: float, progress):
    period = ctl.period
    truth.handshake(ctl)
    _start_request(ctl, exp, spec)
    n = int(round(duration_s / period))
    t = np.arange(n) * period
    q_true = np.empty((n, 4))
    qd_true = np.empty((n, 4))
    u = np.empty((n, 4))
    xi = np.empty((n, 6))
    mode = np.empty(n, dtype=np.int8)
    from cpmctl.control import layout as CL

    step = max(1, n // 100)
    missed = 0
    for k in range(n):
        ctl.cycle(ctl.now + period if k else ctl.now)
        missed += k > 0 and not lockstep_reply_arrived(ctl)
        truth.after_cycle()
        q, qd, v = truth.read()
        q_true[k] = q
        qd_true[k] = qd
        u[k] = v
        xi[k] = ctl.diag[CL.D_XI : CL.D_XI + 6]
        mode[k] = int(ctl.modes.mode)
        if progress is not None and k % step == 0:
            progress(k / n)
    model = control.model
    y = np.empty((n, 4))
    yd = np.empty((n, 3))
    J = np.empty((4, 4))
    from cpmctl.model.kinematics import wrist_output_k

    for k in range(n):
        wrist_output_k(q_true[k], model.P, y[k])
        output_jacobian_k(q_true[k], model.P, J)
        yd[k] = (J @ qd_true[k])[:3]
    trace = RunTrace(t=t, y=y[:, :3], yd=yd, pitch=y[:, 3], u=u, xi=xi, mode=mode)
    metrics = run_metrics(
        control.path(exp.path), t, y[:, :3], yd, y[:, 3], u, exp.speed_m_s, min(exp.settle_s, 3.0)
    )
    status = ctl.status()
    metrics["faults"] = len(status.get("faults", []))
    metrics["fault_reasons"] = [f.get("reason", "") for f in status.get("faults", [])]
    metrics["missed_cycles"] = missed
    metrics["cycles"] = n
    metrics["final_mode"] = Mode(int(ctl.modes.mode)).name
    return metrics, trace


def stderr_progress(label: str) -> Progress:
    """A percentage on stderr, rewritten in place when stderr is a terminal."""
    tty = sys.stderr.isatty()
    last = [-1]

    def report(frac: float) -> None:
        pct = int(100 * frac)
        if pct == last[0] or (not tty and pct % 25):
            return
        last[0] = pct
        end = "\r" if tty else "\n"
        print(f"{label}: {pct:3d} %", end=end, file=sys.stderr, flush=True)

    return report
