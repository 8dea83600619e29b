"""Benchmark of the control law: the numba per-cycle kernel against the NumPy reference.

:func:`run` returns a JSON-ready dict:

* ``law_us_median``: one call of the robust TFL kernel (path_follow_step_k) from Python [us],
  the median over batches of calls;
* ``law_numpy_us_median``: one step of the NumPy reference of the same law [us];
* ``law_speedup``: their ratio;
* ``pid_us_median``: one call of the PID baseline kernel [us];
* ``law_ellipse_us_median``: the robust kernel on the ellipse path ``vertical-ellipse`` [us] (when the
  config has it);
* ``jit_compile_cold_s``: import + first call in a fresh process with an empty NUMBA_CACHE_DIR
  (everything compiled) [s];
* ``jit_load_warm_s``: the same in a second process loading from that cache [s].
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cpmctl.config.shipped import shipped_path

DEFAULT_CONFIG = Path(shipped_path("controller.yaml"))
PATH_NAME = "paper-fig3"
ELLIPSE_PATH = "vertical-ellipse"

# Run in a subprocess: time the import and first call of the kernel (compiling or loading it).
_FIRST_CALL = """
import json, time
t0 = time.perf_counter()
import numpy as np
from cpmctl.config.control import load_control
from cpmctl.control.laws import LAWS
cfg = load_control({config!r})
path = cfg.path({path!r})
q = np.array([0.0, 0.5, -1.5, 1.0])
for law in LAWS.values():
    law.build(cfg, path).step(q, np.zeros(4), 1e-3)
print(json.dumps({{"seconds": time.perf_counter() - t0}}))
"""


def _median_call_us(fn, calls: int, batch: int) -> float:
    """Median over batches of the mean time of one call of fn() [us]."""
    fn()
    times = []
    for _ in range(max(1, calls // batch)):
        t0 = time.perf_counter_ns()
        for _ in range(batch):
            fn()
        times.append((time.perf_counter_ns() - t0) / batch / 1e3)
    return float(np.median(times))


def _first_call_seconds(config: str, cache_dir: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    code = _FIRST_CALL.format(config=config, path=PATH_NAME)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(json.loads(out.stdout.strip().splitlines()[-1])["seconds"])


def run(repeats: int = 20000, config: str | os.PathLike[str] | None = None, jit: bool = True) -> dict:
    """Measure the law; ``repeats`` kernel calls (the NumPy reference gets repeats / 50)."""
    from cpmctl.config.control import load_control
    from cpmctl.control.laws import DEFAULT, LAWS
    from cpmctl.control.reference import ReferenceFollower
    from cpmctl.model.kinematics import inverse_kinematics_k

    config = str(DEFAULT_CONFIG if config is None else config)
    cfg = load_control(config)
    path = cfg.path(PATH_NAME)
    P = cfg.model.P
    # a typical state: 2 mm off the path, moving
    y = path.point(0.03)
    y[:3] += 0.002
    q = np.zeros(4)
    inverse_kinematics_k(y, P, float(cfg.elbow_sign), q)
    qd = np.array([0.0, 0.12, -0.2, 0.08])
    dt = 1e-3

    (tracker,) = (law for law in LAWS.values() if not law.follows_path)
    fast = DEFAULT.build(cfg, path)  # the robust law (27)
    ref = ReferenceFollower(P, path, DEFAULT.pack(cfg, None))
    pid = tracker.build(cfg, path)
    law_us = _median_call_us(lambda: fast.step(q, qd, dt), repeats, 200)
    numpy_us = _median_call_us(lambda: ref.step(q, qd, dt), max(20, repeats // 50), 10)
    pid_us = _median_call_us(lambda: pid.step(q, qd, dt), repeats, 200)
    result = {
        "law_us_median": round(law_us, 3),
        "law_numpy_us_median": round(numpy_us, 2),
        "law_speedup": round(numpy_us / law_us, 1),
        "pid_us_median": round(pid_us, 3),
        "law_path": PATH_NAME,
    }
    if ELLIPSE_PATH in cfg.paths:  # the same state relative to the ellipse
        ellipse = cfg.path(ELLIPSE_PATH)
        ye = ellipse.point(0.03)
        ye[:3] += 0.002
        qe = np.zeros(4)
        inverse_kinematics_k(ye, P, float(cfg.elbow_sign), qe)
        on_ellipse = DEFAULT.build(cfg, ellipse)
        result["law_ellipse_us_median"] = round(_median_call_us(lambda: on_ellipse.step(qe, qd, dt), repeats, 200), 3)
    if jit:
        with tempfile.TemporaryDirectory(prefix="cpmctl-numba-") as cache:
            result["jit_compile_cold_s"] = round(_first_call_seconds(config, cache), 3)
            result["jit_load_warm_s"] = round(_first_call_seconds(config, cache), 3)
    return result
