"""The shipped structural scenario in closed loop (the daemon's Controller, lock-step): the robust
law runs on it (self-locking drives, the default) without a fault and within issue 15's goals
(3 mm max, 1 mm RMS), and the waist backlash behind the motor-side encoder still costs: the same
plant read by an arm-side waist encoder tracks tighter (5 s runs: 0.37 vs 0.15 mm RMS)."""

from __future__ import annotations

import dataclasses

import pytest

pytest.importorskip("pinocchio")

from cpmctl.config.control import load_control  # noqa: E402
from cpmctl.config.controller import load_controller  # noqa: E402
from cpmctl.config.emulator import load_emulator  # noqa: E402
from cpmctl.config.runtime import runtime_sections  # noqa: E402
from cpmctl.experiments.runner import run_once  # noqa: E402
from cpmctl.experiments.scenarios import EXPERIMENTS  # noqa: E402


@pytest.mark.slow
def test_structural_plant_robust_run_and_the_backlash_finding(repo):
    ctl_path = str(repo / "config" / "controller.yaml")
    control, rt = load_control(ctl_path), runtime_sections(load_controller(ctl_path))
    emu = load_emulator(str(repo / "config" / "emulator-structural.yaml"))
    exp = EXPERIMENTS["robust-vs-state-feedback"]
    robust = exp.runs[0]
    rms = {}
    for side in ("motor", "arm"):
        cfg = dataclasses.replace(emu, structure=dataclasses.replace(emu.structure, waist_encoder=side))
        m, _ = run_once(control, rt, cfg, exp, robust, 5.0)
        assert m["faults"] == 0 and m["final_mode"] == "PATH", m.get("fault_reasons")
        assert m["transversal_max_mm"] <= 3.0
        assert m["transversal_rms_mm"] <= 1.0
        rms[side] = m["transversal_rms_mm"]
    print(f"\nrobust on the structural plant, transversal rms [mm]: waist encoder on the motor "
          f"{rms['motor']:.3f}, on the arm {rms['arm']:.3f}")
    # the arm's place in the 0.3 deg play (~2.6 mm at the wrist's ~0.5 m reach) is unseen by a
    # motor-side encoder: it costs, though less than on back-drivable drives (docs/plant-engines.md)
    assert rms["motor"] > 1.5 * rms["arm"]
