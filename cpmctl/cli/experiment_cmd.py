"""`cpmctl experiment NAME`: reproduce the paper's experiments through the real pipeline.

    cpmctl experiment robust-vs-state-feedback|path-vs-trajectory|robustness-sweep|approach
          [--emulator-config FILE] [--config FILE] [--duration S] [--json] [--plot DIR]
          [--transport virtual|serial|slcan] [--samples N] [--seed N] [--path NAME]

--json prints one JSON object on stdout and nothing else; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from cpmctl.errors import CommandError
from cpmctl.transport.kinds import KINDS

TRANSPORTS = ("virtual", *(k for k in KINDS if k != "virtual"))  # the one table; virtual first: the default


def add_parser(sub: argparse._SubParsersAction) -> None:
    from cpmctl.experiments.scenarios import NAMES

    p = sub.add_parser("experiment", help="reproduce the paper's experiments against the emulated plant")
    p.add_argument("name", choices=NAMES, metavar="NAME", help=" | ".join(NAMES))
    p.add_argument(
        "--emulator-config",
        metavar="FILE",
        help="the true plant (default: ./config/emulator.yaml, else the shipped one)",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="controller config (default: ./config/controller.yaml, else the shipped one)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="seconds per run (default: the experiment's)")
    p.add_argument("--path", metavar="NAME", help="run on this path of the controller config instead of the "
                   "experiment's (any kind, e.g. vertical-ellipse; not for approach)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout, nothing else")
    p.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    p.add_argument("--mcap", metavar="FILE", help="write the runs' cycle records with the Foxglove channels "
                   "and the configs to an MCAP file (needs foxglove-sdk; not for robustness-sweep)")
    p.add_argument(
        "--transport",
        choices=TRANSPORTS,
        default="virtual",
        help="virtual: in-process python-can virtual bus (default); memory: an in-process MemoryBus; "
        "serial/slcan: the emulator in another process on a pty",
    )
    p.add_argument("--samples", type=int, default=20, metavar="N", help="robustness-sweep: random plants")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="robustness-sweep: random seed")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from cpmctl.experiments.suite import run_paper_experiment, run_sweep

    if args.duration is not None and not args.duration > 0:
        raise CommandError(f"--duration must be > 0 s, got {args.duration:g}")
    if args.samples < 1:
        raise CommandError(f"--samples must be >= 1, got {args.samples}")
    from cpmctl.config.shipped import default_config

    args.config = args.config or default_config("controller.yaml")
    args.emulator_config = args.emulator_config or default_config("emulator.yaml")
    progress = not args.quiet
    if args.mcap:
        from cpmctl.runtime.telemetry import mcap_available

        if args.name in ("robustness-sweep", "approach"):
            raise CommandError(f"--mcap: {args.name} has no single timeline; use it with "
                               "robust-vs-state-feedback or path-vs-trajectory")
        if not mcap_available():
            raise CommandError("--mcap needs the optional package foxglove-sdk: pip install 'cpmctl[mcap]'")
        if os.path.isdir(args.mcap):
            raise CommandError(f"--mcap {args.mcap}: is a directory, give a file name")
    if args.path is not None and args.name == "approach":
        raise CommandError("--path: the approach experiment runs on every paper path; leave --path out")
    if args.name == "approach":
        from cpmctl.experiments.approach import print_table, run_approach_experiment

        out = run_approach_experiment(args.config, args.emulator_config, args.duration, args.transport, progress)
        return _emit(out, args.json, print_table)
    if args.name == "robustness-sweep":
        out = run_sweep(
            args.config,
            args.emulator_config,
            args.samples,
            args.duration,
            args.transport,
            args.seed,
            args.plot,
            progress,
            path=args.path,
        )
    else:
        out = run_paper_experiment(
            args.name, args.config, args.emulator_config, args.duration, args.transport, args.plot, progress,
            mcap_path=args.mcap, path=args.path,
        )
    return _emit(out, args.json, _table)


def _emit(out: dict, as_json: bool, table) -> int:
    """The result on stdout: one JSON line, or the table ``table(out)`` prints."""
    if as_json:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
    else:
        table(out)
    return 0


ROWS = (
    "transversal_max_mm",
    "transversal_rms_mm",
    "psi_max_deg",
    "speed_rms_error_mm_s",
    "inside_cylinder_max_mm",
    "voltage_rms_V",
    "voltage_max_V",
    "voltage_tv_V_per_s",
    "faults",
    "missed_cycles",
    "cycles",
)


def _table(out: dict) -> None:
    runs = out["runs"]
    print(f"experiment {out['experiment']}")
    if out["experiment"] == "robustness-sweep":
        print(f"robust within 3 mm: {100 * out['robust_within_3mm_fraction']:.0f} % of {out['samples']} plants")
        for name, r in runs.items():
            p = r["percentiles"]["transversal_max_mm"]
            print(
                f"  {name:16s} transversal max mm: p50 {p['p50']:.3f}  p90 {p['p90']:.3f}  max {p['max']:.3f}"
                f"  faulted runs {r['faulted_runs']}"
            )
    else:
        names = list(runs)
        print(f"{'metric':26s}" + "".join(f"{n:>18s}" for n in names))
        for key in ROWS:
            vals = [runs[n].get(key) for n in names]
            print(f"{key:26s}" + "".join(f"{v:18.3f}" if isinstance(v, float) else f"{v!s:>18s}" for v in vals))
    for f in out.get("figures", []):
        print(f"figure: {f}")
    if "mcap" in out:
        print(f"mcap: {out['mcap']['file']}")
