"""The ellipse path followed on the shipped emulator, lock-step, through the daemon's own Controller:
the robust law on vertical-ellipse (config/controller.yaml) against the Fig. 3 circle in the same plane,
and a far start that the approach governor brings onto the ellipse first."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cpmctl.config.control import load_control
from cpmctl.config.emulator import load_emulator
from cpmctl.config.runtime import runtime_sections
from cpmctl.experiments.approach import run_one
from cpmctl.experiments.runner import run_once, with_start
from cpmctl.experiments.scenarios import EXPERIMENTS
from cpmctl.model.kinematics import inverse_kinematics_k

ELLIPSE = "vertical-ellipse"


@pytest.fixture(scope="module")
def shipped(repo):
    control = load_control(str(repo / "config" / "controller.yaml"))
    return control, runtime_sections(control.file), load_emulator(str(repo / "config" / "emulator.yaml"))


def test_the_robust_law_follows_the_ellipse_as_well_as_the_circle(shipped):
    control, rt, emu = shipped
    base = EXPERIMENTS["robust-vs-state-feedback"]
    robust = base.runs[0]
    assert control.path(ELLIPSE).kind != control.path(base.path).kind  # a different kernel, the same plane
    out = {}
    for path in (base.path, ELLIPSE):
        exp = dataclasses.replace(base, path=path)
        out[path], _ = run_once(control, rt, emu, exp, robust, 4.0, "memory")
    circle, ellipse = out[base.path], out[ELLIPSE]
    print({p: {k: round(m[k], 3) for k in ("transversal_max_mm", "transversal_rms_mm", "speed_rms_error_mm_s")}
           for p, m in out.items()})
    assert ellipse["faults"] == 0 and ellipse["final_mode"] == "PATH"
    assert ellipse["cycles"] == 4000
    # comparable to the circle's: the same sub-millimetre error band after the same settle time
    assert ellipse["transversal_max_mm"] < 1.0
    assert ellipse["transversal_max_mm"] < 2.0 * circle["transversal_max_mm"] + 0.1
    assert ellipse["psi_max_deg"] < 0.5
    # pi is the arc length, so the tangential PI holds the wrist at 100 mm/s along the ellipse too
    assert ellipse["speed_rms_error_mm_s"] < 5.0


def test_a_far_start_approaches_the_ellipse_then_follows_it(shipped):
    control, rt, emu = shipped
    ellipse = control.path(ELLIPSE)
    # 60 mm above the ellipse's top (theta = pi/2) and 30 mm off its plane
    y0 = ellipse.offset_point(np.pi / 2, 0.06, 0.03)
    q0 = np.zeros(4)
    assert inverse_kinematics_k(y0, control.model.P, float(control.elbow_sign), q0) == 0
    m = run_one(control, rt, with_start(emu, q0), ELLIPSE, 10.0, "memory", None)
    print({k: m.get(k) for k in ("approach_s", "converge_s", "transversal_max_mm", "faults")})
    assert m["faults"] == 0
    assert m["approach_s"] is not None  # governed: the approach planned to the nearest ellipse point
    assert m["converge_s"] is not None and m["converge_s"] < 8.0
    assert m["transversal_max_mm"] is not None and m["transversal_max_mm"] < 1.0
