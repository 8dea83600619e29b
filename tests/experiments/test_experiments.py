"""Shortened runs of the three experiments of issue 7 through the real pipeline (Controller,
estimator, supervisor, law kernels, protocol codec, python-can virtual bus) against the default
uncertain emulated plant: the JSON contract and the paper's orderings."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from cpmctl.experiments.suite import run_paper_experiment, run_sweep

METRICS = {
    "transversal_max_mm",
    "transversal_rms_mm",
    "settle_s",
    "voltage_tv_V_per_s",
    "psi_max_deg",
    "speed_rms_error_mm_s",
    "inside_cylinder_max_mm",
    "voltage_rms_V",
    "voltage_max_V",
    "faults",
    "missed_cycles",
    "cycles",
}


def check_contract(out: dict, name: str, runs: set[str]) -> None:
    assert out["experiment"] == name
    assert set(out["runs"]) == runs
    for metrics in out["runs"].values():
        assert METRICS <= set(metrics), METRICS - set(metrics)
        assert metrics["settle_s"] <= 3.0


def test_robust_vs_state_feedback_via_cli_json(repo):
    """Fig. 3, via the CLI: stdout is exactly one JSON object; the robust term removes most of the error."""
    res = subprocess.run(
        [sys.executable, "-m", "cpmctl", "experiment", "robust-vs-state-feedback", "--duration", "3.5", "--json"],
        capture_output=True,
        text=True,
        cwd=repo,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)  # nothing but JSON on stdout
    check_contract(out, "robust-vs-state-feedback", {"robust", "state_feedback"})
    r, sf = out["runs"]["robust"], out["runs"]["state_feedback"]
    print(f"robust max {r['transversal_max_mm']:.3f} mm, state feedback max {sf['transversal_max_mm']:.3f} mm")
    assert r["faults"] == sf["faults"] == 0
    assert r["cycles"] == sf["cycles"] == 3500
    assert r["transversal_max_mm"] <= 2.0
    assert r["transversal_rms_mm"] <= 0.5
    assert r["psi_max_deg"] <= 0.5
    assert sf["transversal_max_mm"] >= 5 * r["transversal_max_mm"]
    assert "robust-vs-state-feedback" in res.stderr  # progress went to stderr


def test_path_following_does_not_cut_across(repo, tmp_path):
    out = run_paper_experiment(
        "path-vs-trajectory",
        str(repo / "config/controller.yaml"),
        str(repo / "config/emulator.yaml"),
        duration=4.0,
        plot_dir=str(tmp_path),
        progress=False,
    )
    check_contract(out, "path-vs-trajectory", {"path_following", "pid_tracking"})
    pf, pid = out["runs"]["path_following"], out["runs"]["pid_tracking"]
    print(
        f"inside the cylinder: path following {pf['inside_cylinder_max_mm']:.2f} mm, "
        f"PID {pid['inside_cylinder_max_mm']:.2f} mm; voltage rms {pf['voltage_rms_V']:.2f} / "
        f"{pid['voltage_rms_V']:.2f} V"
    )
    assert pf["faults"] == pid["faults"] == 0
    assert pid["inside_cylinder_max_mm"] >= 5 * pf["inside_cylinder_max_mm"]
    assert pid["inside_cylinder_max_mm"] > 20.0  # it really cuts across
    assert abs(pf["voltage_rms_V"] - pid["voltage_rms_V"]) <= 0.3 * max(pf["voltage_rms_V"], pid["voltage_rms_V"])
    assert len(out["figures"]) == 3
    for f in out["figures"]:
        with open(f, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_sweep_reports_distributions(repo):
    out = run_sweep(
        str(repo / "config/controller.yaml"),
        str(repo / "config/emulator.yaml"),
        samples=2,
        duration=3.0,
        seed=3,
        progress=False,
    )
    assert out["experiment"] == "robustness-sweep"
    assert set(out["runs"]) == {"robust", "state_feedback"}
    assert len(out["draws"]) == 2
    assert len(out["integrator_substeps"]) == 2 and min(out["integrator_substeps"]) >= 5
    draws = out["draws"][0]
    assert all(0.6 <= v <= 1.4 for k, v in draws.items() if not k.startswith("friction"))
    assert all(0.5 <= v <= 2.0 for k, v in draws.items() if k.startswith("friction"))
    for run in out["runs"].values():
        assert len(run["transversal_max_mm"]) == 2
        assert {"p50", "p90", "max"} <= set(run["percentiles"]["transversal_max_mm"])
    assert 0.0 <= out["robust_within_3mm_fraction"] <= 1.0
    r, sf = out["runs"]["robust"], out["runs"]["state_feedback"]
    assert r["percentiles"]["transversal_max_mm"]["p50"] < sf["percentiles"]["transversal_max_mm"]["p50"]


@pytest.mark.slow
def test_experiment_across_processes_on_serial(repo):
    """--transport serial: the emulator in its own process on a pty, lock-step; same result class."""
    out = run_paper_experiment(
        "robust-vs-state-feedback",
        str(repo / "config/controller.yaml"),
        str(repo / "config/emulator.yaml"),
        duration=2.5,
        transport="serial",
        progress=False,
    )
    r, sf = out["runs"]["robust"], out["runs"]["state_feedback"]
    assert r["faults"] == sf["faults"] == 0
    assert sf["transversal_max_mm"] >= 5 * r["transversal_max_mm"]


def test_bad_experiment_arguments_are_one_line_errors(repo):
    run = lambda *a: subprocess.run(
        [sys.executable, "-m", "cpmctl", "experiment", *a], capture_output=True, text=True, cwd=repo, timeout=120
    )
    res = run("robust-vs-state-feedback", "--duration", "-1")
    assert res.returncode == 2 and "--duration must be > 0" in res.stderr and "Traceback" not in res.stderr
    res = run("robust-vs-state-feedback", "--emulator-config", "nope.yaml")
    assert res.returncode == 2 and "nope.yaml: no such file" in res.stderr and "Traceback" not in res.stderr
    res = run("no-such-experiment")
    assert res.returncode == 2 and "invalid choice" in res.stderr


def test_sweep_refines_the_integrator_for_stiff_drawn_friction(repo):
    """A drawn friction too stiff for 5 substeps gets more substeps instead of aborting the sweep."""
    import dataclasses

    from cpmctl.config.emulator import load_emulator
    from cpmctl.emulator.stability import check_friction_stability
    from cpmctl.errors import ConfigError
    from cpmctl.experiments.suite import _stable_integrator

    base = load_emulator(str(repo / "config/emulator.yaml"))
    f = base.friction
    stiff = dataclasses.replace(base, friction=dataclasses.replace(f, static=tuple(3.0 * x for x in f.static)))
    with pytest.raises(ConfigError):
        check_friction_stability(stiff)
    fixed = _stable_integrator(stiff, check_friction_stability)
    assert fixed.plant.substeps > base.plant.substeps
    check_friction_stability(fixed)  # now stable
    assert fixed.friction == stiff.friction  # the plant itself is unchanged
