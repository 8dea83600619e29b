"""A deliberately broken model term is caught by the independent plant, and only by it.

The sign of one Coriolis entry, C_(shoulder, elbow), is flipped in the Christoffel kernel the
controller's model uses (tests/broken_model_run.py, in a subprocess with a fresh numba cache).
The native plant calls that same kernel, so a closed loop against it cannot tell: its metrics
stay where the right model puts them. The pinocchio engine shares no model code: with the right
model the closed-loop wrist paths on the two engines agree to rounding; with the broken one they
part by micrometres, ten orders of magnitude more."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("pinocchio")

HELPER = os.path.join(os.path.dirname(os.path.dirname(__file__)), "broken_model_run.py")


def closed_loop(tmp, broken: bool) -> dict:
    env = dict(os.environ)
    args = [sys.executable, HELPER, str(tmp)]
    if broken:
        args.append("--break-coriolis")
        env["NUMBA_CACHE_DIR"] = str(tmp / "numba-cache")  # cached callers would keep the right kernel
    out = subprocess.run(args, env=env, capture_output=True, text=True, timeout=900, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def path_gap(run: dict) -> float:
    """Largest distance between the true wrist paths on the two engines [m]."""
    return float(np.abs(np.array(run["native"]["y"]) - np.array(run["pinocchio"]["y"])).max())


@pytest.mark.slow
def test_flipped_coriolis_entry_is_caught_by_the_independent_plant_only(tmp_path):
    (tmp_path / "right").mkdir()
    (tmp_path / "broken").mkdir()
    right = closed_loop(tmp_path / "right", broken=False)
    broken = closed_loop(tmp_path / "broken", broken=True)
    for run in (right, broken):
        for engine in ("native", "pinocchio"):
            assert run[engine]["metrics"]["faults"] == 0
    rms = {k: {e: r[e]["metrics"]["transversal_rms_mm"] for e in r} for k, r in (("right", right), ("broken", broken))}
    print(f"\ntransversal rms [mm] {rms}; engine path gap [m] right {path_gap(right):.3g}, "
          f"broken {path_gap(broken):.3g}")
    # the right model: the two engines give the same closed loop
    assert path_gap(right) < 1e-9
    # not caught before: against the native plant the broken model looks as good as the right one
    assert abs(rms["broken"]["native"] - rms["right"]["native"]) < 0.02 * rms["right"]["native"]
    # caught now: the independent plant's closed loop parts from the native one
    assert path_gap(broken) > 1e-6
    assert abs(rms["broken"]["pinocchio"] - rms["right"]["pinocchio"]) > 0.05 * rms["right"]["pinocchio"]
