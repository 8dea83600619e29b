"""The three experiments of issue 7 as functions returning the JSON contract:

{"experiment": NAME, "runs": {RUN: METRICS, ...}, ...}
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cpmctl.config.control import load_control
from cpmctl.config.emulator import EmulatorConfig, load_emulator
from cpmctl.config.runtime import runtime_sections
from cpmctl.errors import CpmError
from cpmctl.experiments.runner import run_once, stderr_progress
from cpmctl.experiments.scenarios import EXPERIMENTS, NAMES, SWEEP_BASE, SWEEP_FRICTION, SWEEP_RANGE  # noqa: F401
from cpmctl.experiments.sweep import random_plant, summarise

SWEEP_METRICS = (
    "transversal_max_mm",
    "transversal_rms_mm",
    "psi_max_deg",
    "speed_rms_error_mm_s",
    "voltage_tv_V_per_s",
    "voltage_rms_V",
    "faults",
)


def with_path(exp, control, path: str | None):
    """The experiment on another path of controller.yaml (any kind); its start pose is given in the
    path's own frame, so it moves with the path. CpmError naming the known paths otherwise."""
    if path is None:
        return exp
    if path not in control.paths:
        raise CpmError(f"--path {path!r}: not a path of {control.source} (known: {', '.join(control.paths)})")
    return dataclasses.replace(exp, path=path)


def run_paper_experiment(
    name, controller_cfg, emulator_cfg, duration=None, transport="virtual", plot_dir=None, progress=True,
    mcap_path=None, path=None,
) -> dict:
    control = load_control(controller_cfg)  # controller.yaml parsed once
    exp = with_path(EXPERIMENTS[name], control, path)
    rt = runtime_sections(control.file)
    emu: EmulatorConfig = load_emulator(emulator_cfg)
    duration = exp.duration_s if duration is None else duration
    if duration <= min(exp.settle_s, 3.0):
        raise CpmError(f"--duration {duration:g} s must be longer than the settle time {exp.settle_s:g} s")
    runs, traces, collected = {}, {}, {}
    for spec in exp.runs:
        prog = stderr_progress(f"{name}/{spec.name}") if progress else None
        sink = None
        if mcap_path:
            from cpmctl.experiments.mcap_export import RecordCollector

            sink = RecordCollector()
        runs[spec.name], traces[spec.name] = run_once(control, rt, emu, exp, spec, duration, transport, prog,
                                                      telemetry=sink)
        if sink is not None:
            collected[spec.name] = sink.rows()
    out = {
        "experiment": name,
        "runs": runs,
        "path": exp.path,
        "speed_mm_s": 1e3 * exp.speed_m_s,
        "transport": transport,
        "emulator_config": emulator_cfg,
        "controller_config": controller_cfg,
        "supervisor_overrides": {} if exp.deviation_limit_m is None else {"deviation_limit_m": exp.deviation_limit_m},
        "approach_overrides": {} if exp.capture_distance_m is None else {"capture_distance_m": exp.capture_distance_m},
    }
    if plot_dir:
        from cpmctl.experiments.plots import plot_runs

        out["figures"] = plot_runs(name, control.path(exp.path), traces, plot_dir)
    if mcap_path:
        from cpmctl.experiments.mcap_export import write_experiment_mcap

        out["mcap"] = {"file": str(mcap_path), "runs": write_experiment_mcap(
            str(mcap_path), name, controller_cfg, emulator_cfg, collected, exp.path, runs)}
    return out


MAX_SUBSTEPS = 40


def _stable_integrator(cfg: EmulatorConfig, check) -> EmulatorConfig:
    """A drawn plant whose friction is too stiff for the scenario's integrator step gets a finer
    step (more RK4 substeps per period): the step is the emulator's numerics, not the plant."""
    import dataclasses

    from cpmctl.errors import ConfigError

    while True:
        try:
            check(cfg)
            return cfg
        except ConfigError:
            if cfg.plant.substeps * 2 > MAX_SUBSTEPS:
                raise
            cfg = dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, substeps=cfg.plant.substeps * 2))


def run_sweep(
    controller_cfg, emulator_cfg, samples=20, duration=None, transport="virtual", seed=0, plot_dir=None, progress=True,
    path=None,
) -> dict:
    control = load_control(controller_cfg)  # controller.yaml parsed once
    exp = with_path(EXPERIMENTS[SWEEP_BASE], control, path)
    rt = runtime_sections(control.file)
    base = load_emulator(emulator_cfg)
    duration = exp.duration_s if duration is None else duration
    rng = np.random.default_rng(seed)
    per_run: dict[str, dict[str, list]] = {s.name: {m: [] for m in SWEEP_METRICS} for s in exp.runs}
    draws_all = []
    substeps: list[int] = []  # RK4 substeps per period each drawn plant needed (numerics, not a draw)
    from cpmctl.emulator.stability import check_friction_stability

    check = check_friction_stability
    if base.structure.present:
        from cpmctl.emulator.stability import check_transmission_stability

        check = lambda c: (check_friction_stability(c), check_transmission_stability(c))  # noqa: E731
    for i in range(samples):
        cfg, draws = random_plant(base, rng)
        cfg = _stable_integrator(cfg, check)
        substeps.append(cfg.plant.substeps)
        draws_all.append(draws)
        for spec in exp.runs:
            prog = stderr_progress(f"sweep {i + 1}/{samples} {spec.name}") if progress else None
            m, _ = run_once(control, rt, cfg, exp, spec, duration, transport, prog)
            for key in SWEEP_METRICS:
                per_run[spec.name][key].append(m[key])
    runs = {}
    for name, lists in per_run.items():
        runs[name] = {
            **lists,
            "percentiles": {k: summarise(v) for k, v in lists.items() if k != "faults"},
            "faulted_runs": int(sum(1 for f in lists["faults"] if f)),
        }
    robust = per_run[exp.runs[0].name]  # the robust law's run
    ok = [mx <= 3.0 and f == 0 for mx, f in zip(robust["transversal_max_mm"], robust["faults"], strict=True)]
    out = {
        "experiment": "robustness-sweep",
        "runs": runs,
        "samples": samples,
        "seed": seed,
        "parameter_range": SWEEP_RANGE,
        "friction_scale": list(SWEEP_FRICTION),
        "robust_within_3mm_fraction": float(np.mean(ok)) if ok else 0.0,
        "draws": draws_all,
        "integrator_substeps": substeps,
        "path": exp.path,
        "transport": transport,
        "emulator_config": emulator_cfg,
    }
    if plot_dir:
        from cpmctl.experiments.plots import plot_sweep

        out["figures"] = plot_sweep(
            "robustness-sweep", {k: v["transversal_max_mm"] for k, v in per_run.items()}, plot_dir
        )
    return out
