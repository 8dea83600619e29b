"""`cpmctl bench [--json] [--quick] [--only law,cycle,realtime,soak] [--seconds S] [--runs N]`: measured speeds.

Prints ONE JSON object (``--json``) merging the law benchmark (:mod:`cpmctl.bench.law`: law_us_median,
law_numpy_us_median, law_speedup, jit_compile_cold_s, jit_load_warm_s, ...), the model API's
call cost against pinocchio's (:mod:`cpmctl.bench.model`: model_api_us_median,
model_pinocchio_us_median, model_api_vs_pinocchio, ...), the whole-cycle
benchmark (:func:`cpmctl.bench.cycle.run_cycle`: cycle_us_median, cycle_us_p99) and the
real-time runs against an emulator process (:func:`cpmctl.bench.realtime.run_realtime`:
period_error_us_p99, missed_cycles as medians over --runs runs, each run, the profile, and the
host floor: what this machine lets an empty loop do), plus machine info. Progress goes to stderr.
``--only soak`` (not in the default set: ~3 min a run) plays the operator session of
:mod:`cpmctl.bench.soak` against the README topology with the shipped configs (soak_* keys;
``--quick``: one run of its short timeline).

``--quick`` runs every part briefly (one 2 s real-time run) and skips the JIT cold-compile timing
(its keys are null).
A part that cannot run here (e.g. no emulator) is reported under ``"unavailable"`` with the
reason, and its keys are null; the exit status is then 1. This is a benchmark, not a test: the
goals (cycle_us_median <= 50, period_error_us_p99 <= 100 on an idle machine) are reported under
``"goals"``, never asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from cpmctl.errors import CommandError

PARTS = ("law", "model", "cycle", "realtime", "soak", "engines")
DEFAULT_PARTS = ("law", "model", "cycle", "realtime", "engines")  # soak only when asked for: it takes minutes a run
GOALS = {"cycle_us_median": 50.0, "period_error_us_p99": 100.0}
PART_KEYS = {
    "law": ("law_us_median", "law_numpy_us_median", "law_speedup", "jit_compile_cold_s", "jit_load_warm_s"),
    "model": ("model_api_us_median", "model_pinocchio_us_median", "model_api_vs_pinocchio"),  # cpmctl.bench.model
    "cycle": ("cycle_us_median", "cycle_us_p99"),
    "realtime": ("period_error_us_p99", "missed_cycles"),
    "soak": ("soak_faults", "soak_transversal_max_mm", "soak_period_error_us_p99", "soak_exec_us_p99"),
    "engines": ("engine_pinocchio_lockstep_factor",),  # cpmctl.bench.engines: each plant engine in lock-step
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmark the law, one whole cycle and the real-time loop")
    p.add_argument("--json", action="store_true", help="print one JSON object (default: a readable table)")
    p.add_argument("--quick", action="store_true",
                   help="short runs for a smoke test: noisier numbers, no JIT cold/warm timing (null)")
    p.add_argument(
        "--only",
        metavar="PARTS",
        default=",".join(DEFAULT_PARTS),
        help=f"comma-separated parts to run: {', '.join(PARTS)} (default: {','.join(DEFAULT_PARTS)})",
    )
    p.add_argument(
        "--seconds", type=float, default=None, metavar="S", help="length of the real-time run (default 10, --quick 2)"
    )
    p.add_argument("--config", metavar="FILE", default=None, help="controller.yaml (default: the repository's)")
    p.add_argument("--emulator-config", metavar="FILE", default=None, help="emulator.yaml (default: the repository's)")
    p.add_argument("--transport", choices=("serial", "slcan"), default="serial",
                   help="link of the real-time runs and the soak")
    p.add_argument("--fifo", type=int, metavar="PRIO", default=None,
                   help="real-time run with the daemon's loop SCHED_FIFO at PRIO + mlockall (opt-in; needs permission)")
    p.add_argument("--runs", type=int, default=None, metavar="N",
                   help="real-time runs, reported as medians (default 3, --quick 1)")
    p.add_argument("--spin-us", type=float, default=None, metavar="US",
                   help="real-time run with this loop.spin_us instead of the config's")
    p.add_argument("--emulator-busy-poll", action="store_true",
                   help="real-time run with the emulator busy-polling (cpmctl emulator --busy-poll); "
                        "default: it sleeps")
    p.add_argument("--foxglove", action="store_true",
                   help="real-time run with `cpmctl foxglove` attached and a WebSocket client subscribed")
    p.set_defaults(run=run)


def _parts(text: str) -> list[str]:
    parts = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in parts if t not in PARTS]
    if bad or not parts:
        raise CommandError(f"bench --only: unknown part {', '.join(bad) or '(none)'}; choose from {', '.join(PARTS)}")
    return list(dict.fromkeys(parts))


def run(args: argparse.Namespace) -> int:
    from cpmctl.bench import cycle as cyc

    parts = _parts(args.only)
    seconds = args.seconds if args.seconds is not None else (2.0 if args.quick else 10.0)
    if not seconds > 0:
        raise CommandError(f"bench --seconds must be > 0, got {seconds:g}")
    runs = args.runs if args.runs is not None else (1 if args.quick else 3)
    if runs < 1:
        raise CommandError(f"bench --runs must be >= 1, got {runs}")
    if args.spin_us is not None and "realtime" in parts:
        _check_spin(args.spin_us, args.config or str(cyc.DEFAULT_CONTROLLER))
    args.runs = runs
    result: dict = {}
    unavailable: dict[str, str] = {}
    started = time.monotonic()
    for part in parts:
        cyc._log(f"{part} ...")
        t0 = time.monotonic()
        try:
            result.update(_run_part(part, args, seconds))
        except cyc.BenchUnavailable as err:
            unavailable[part] = str(err)
        except (ImportError, OSError, RuntimeError, ValueError) as err:  # a broken part: say which and why
            unavailable[part] = f"{part}: {type(err).__name__}: {err}"
        if part in unavailable:
            cyc._log(f"{part} unavailable: {unavailable[part]}")
            result.update({k: None for k in PART_KEYS[part] if k not in result})
        else:
            cyc._log(f"{part} done in {time.monotonic() - t0:.1f} s")
    result["goals"] = {
        k: {"goal": v, "met": None if result.get(k) is None else bool(result[k] <= v)}
        for k, v in GOALS.items()
        if k in result
    }
    result["machine"] = cyc.machine_info()
    result["quick"] = bool(args.quick)
    result["bench_seconds"] = round(time.monotonic() - started, 1)
    if unavailable:
        result["unavailable"] = unavailable
    if args.json:
        print(json.dumps(result))
    else:
        _print_table(result)
    return 1 if unavailable else 0


def _check_spin(spin_us: float, config: str) -> None:
    from cpmctl.config.controller import load_controller
    from cpmctl.config.runtime import runtime_sections

    period_us = runtime_sections(load_controller(config)).loop.period * 1e6
    if not 0.0 <= spin_us < period_us:
        raise CommandError(f"bench --spin-us must be >= 0 and shorter than the period ({period_us:g} us, "
                           f"loop.rate_hz of {config}), got {spin_us:g}")


def _run_part(part: str, args: argparse.Namespace, seconds: float) -> dict:
    from cpmctl.bench import cycle as cyc

    if part == "law":
        from cpmctl.bench import law

        out = law.run(repeats=2000 if args.quick else 20000, config=args.config, jit=not args.quick)
        if args.quick:  # the cold compile alone takes longer than the rest of a quick run
            out.update(jit_compile_cold_s=None, jit_load_warm_s=None)
        return out
    if part == "model":
        from cpmctl.bench import model

        return model.run(calls=2000 if args.quick else 20000)
    if part == "cycle":
        n, warm = (1000, 200) if args.quick else (10000, 1000)
        return cyc.run_cycle(cycles=n, warmup=warm, controller_config=args.config, emulator_config=args.emulator_config)
    if part == "soak":
        from cpmctl.bench.soak import SHORT_TIMELINE, TIMELINE, run_soak

        return run_soak(runs=args.runs, transport=args.transport, timeline=SHORT_TIMELINE if args.quick else TIMELINE,
                        controller_config=args.config, emulator_config=args.emulator_config)
    if part == "engines":
        from cpmctl.bench import engines

        return engines.run(quick=args.quick)
    from cpmctl.bench.realtime import run_realtime

    return run_realtime(seconds=seconds, runs=args.runs, controller_config=args.config,
                        emulator_config=args.emulator_config, transport=args.transport, fifo_priority=args.fifo,
                        spin_us=args.spin_us, emulator_busy_poll=args.emulator_busy_poll,
                        floor_seconds=0.5 if args.quick else 2.0, foxglove=args.foxglove)


def _print_table(result: dict) -> None:
    for key, value in result.items():
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            print(f"{key}:")
            for n, item in enumerate(value, 1):
                print(f"  {n}: " + ", ".join(f"{k} {v}" for k, v in item.items()))
        elif isinstance(value, dict):
            print(f"{key}:")
            for k, v in value.items():
                print(f"  {k:28s} {v}")
        else:
            print(f"{key:30s} {value}")
    sys.stdout.flush()
