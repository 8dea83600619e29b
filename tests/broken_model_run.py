"""Helper of tests/model/test_broken_model.py, run as a subprocess: one closed-loop lock-step run of the
daemon's Controller against each plant engine, on a plant equal to the controller's model.

``--break-coriolis``: before any kernel that calls it is compiled, the Christoffel kernel
:func:`cpmctl.model.rigid_body.rb_coriolis` is replaced by one whose C_(1,2) entry (shoulder row,
elbow column) has the wrong sign. The native plant calls that same kernel, the pinocchio engine
does not. Run with a fresh NUMBA_CACHE_DIR (cached callers would keep the right kernel).
Prints one JSON line: per engine the run's metrics and the true wrist path.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parent.parent
ROW, COL = 1, 2  # the flipped entry C_(ROW, COL) of C(q, q')


def break_coriolis() -> None:
    from numba import njit

    import cpmctl.model.rigid_body as rb

    n = rb.N

    @njit(cache=False)
    def rb_coriolis_broken(q, qd, dD, out):
        for k in range(n):
            acc = 0.0
            for i in range(n):
                row = 0.0
                for j in range(n):
                    row += (dD[i, k, j] - 0.5 * dD[k, i, j]) * qd[j]
                acc += row * qd[i]
            out[k] = acc
        c = 0.0  # C_kj = sum_i 1/2 (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) q'_i
        for i in range(n):
            c += 0.5 * (dD[i, ROW, COL] + dD[COL, ROW, i] - dD[ROW, i, COL]) * qd[i]
        out[ROW] -= 2.0 * c * qd[COL]

    right = rb.rb_coriolis
    # every module that already bound the right kernel by name (nothing is compiled yet: numba
    # resolves a kernel's callees at its first call); later imports bind the broken one
    for name, mod in list(sys.modules.items()):
        if name.startswith("cpmctl") and getattr(mod, "rb_coriolis", None) is right:
            mod.rb_coriolis = rb_coriolis_broken


def write_configs(tmp: Path) -> tuple[str, str]:
    """A model with massless actuator bodies (so both engines and the model agree), a controller
    config on it, and a scenario equal to that model (no friction, noise, latency)."""
    cpm = yaml.safe_load((REPO / "config" / "cpm.yaml").read_text())
    for act in cpm["actuators"].values():
        act["housing_mass"] = 0.0
        act["rod_mass"] = 0.0
    (tmp / "cpm.yaml").write_text(yaml.safe_dump(cpm))
    ctl = yaml.safe_load((REPO / "config" / "controller.yaml").read_text())
    ctl["model"] = "cpm.yaml"
    ctl["controllers"]["screw_friction"]["enabled"] = False  # the nominal plant's transmission is ideal
    (tmp / "controller.yaml").write_text(yaml.safe_dump(ctl))
    emu = yaml.safe_load((REPO / "config" / "emulator-nominal.yaml").read_text())
    emu["plant"]["actuator_inertia"] = "varying"  # the same as averaged for massless actuators
    (tmp / "emulator.yaml").write_text(yaml.safe_dump(emu))
    return str(tmp / "controller.yaml"), str(tmp / "emulator.yaml")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("tmp")
    ap.add_argument("--break-coriolis", action="store_true")
    ap.add_argument("--duration", type=float, default=3.0)
    args = ap.parse_args()
    if args.break_coriolis:
        break_coriolis()
    from cpmctl.config.control import load_control
    from cpmctl.config.controller import load_controller
    from cpmctl.config.emulator import load_emulator
    from cpmctl.config.runtime import runtime_sections
    from cpmctl.experiments.runner import run_once
    from cpmctl.experiments.scenarios import EXPERIMENTS

    ctl_path, emu_path = write_configs(Path(args.tmp))
    control = load_control(ctl_path)
    rt = runtime_sections(load_controller(ctl_path))
    exp = dataclasses.replace(EXPERIMENTS["robust-vs-state-feedback"], speed_m_s=0.2, settle_s=1.0)
    spec = exp.runs[1]  # state feedback: no robust term to hide a model error
    emu = load_emulator(emu_path)
    out = {}
    for engine in ("native", "pinocchio"):
        cfg = dataclasses.replace(emu, plant=dataclasses.replace(emu.plant, engine=engine))
        metrics, trace = run_once(control, rt, cfg, exp, spec, args.duration)
        out[engine] = {"metrics": {k: v for k, v in metrics.items() if k != "fault_reasons"},
                       "y": np.asarray(trace.y).tolist()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
