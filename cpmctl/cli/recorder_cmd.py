"""`cpmctl recorder [list | show DUMP | export DUMP --csv OUT] [--state-dir DIR]`: flight-recorder dumps.

The state directory is ``--state-dir DIR``, else the ``state_dir`` of ``--config controller.yaml``,
else $STATE_DIRECTORY (set by systemd's StateDirectory=), else /var/lib/cpmctl. DUMP is a dump's
name (or a unique prefix of it, or ``latest``) or a path to its ``.npz``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from cpmctl.runtime import recorder

DEFAULT_STATE_DIR = "/var/lib/cpmctl"


def _default_state_dir() -> str:
    # systemd may pass several colon-separated directories; ours is the first
    return (os.environ.get("STATE_DIRECTORY") or DEFAULT_STATE_DIR).split(":")[0]


def _config_state_dir(path: str | None) -> str | None:
    if path is None:
        return None
    from cpmctl.config.controller import load_controller

    return load_controller(path).state_dir


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("recorder", help="list and export flight-recorder dumps (written on every fault)")
    p.add_argument(
        "--state-dir",
        metavar="DIR",
        default=None,
        help=f"the daemon's state directory (default: $STATE_DIRECTORY or {DEFAULT_STATE_DIR})",
    )
    p.add_argument("--config", metavar="FILE", default=None, help="take the state directory from this controller.yaml")
    rsub = p.add_subparsers(dest="recorder_command", metavar="ACTION")
    ls = rsub.add_parser("list", help="list the dumps, oldest first (the default action)")
    ls.add_argument("--json", action="store_true", help="one JSON object per dump, one per line")
    show = rsub.add_parser("show", help="print a dump's sidecar (reason, code, span, columns) as JSON")
    show.add_argument("dump", metavar="DUMP")
    ex = rsub.add_parser("export", help="write a dump as CSV (header with units) or MCAP (Foxglove channels)")
    ex.add_argument("dump", metavar="DUMP")
    fmt = ex.add_mutually_exclusive_group(required=True)
    fmt.add_argument("--csv", metavar="OUT", help="output file, or - for stdout")
    fmt.add_argument("--mcap", metavar="OUT", help="MCAP file with the live bridge's channels (needs foxglove-sdk)")
    ex.add_argument("--controller-config", metavar="FILE",
                    help="--mcap: controller.yaml for the arm's geometry and paths (default: ./config or shipped)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    state_dir = args.state_dir or _config_state_dir(args.config) or _default_state_dir()
    action = args.recorder_command or "list"
    if action == "list":
        return _list(state_dir, getattr(args, "json", False))
    path = _resolve(state_dir, args.dump)
    if action == "show":
        _, meta = recorder.load_dump(path)
        print(json.dumps(meta, indent=1))
        return 0
    if args.mcap:
        return _export_mcap(path, args.mcap, args.controller_config or args.config)
    if args.csv == "-":
        recorder.export_csv(path, sys.stdout)
        return 0
    try:
        with open(args.csv, "w", encoding="ascii", newline="") as out:
            n = recorder.export_csv(path, out)
    except OSError as err:
        raise recorder.RecorderError(f"{args.csv}: cannot write: {err.strerror or err}") from None
    print(f"{args.csv}: {n} records from {path.stem}", file=sys.stderr)
    return 0


def _export_mcap(path, out: str, config: str | None) -> int:
    from cpmctl.runtime.telemetry import mcap_available

    if not mcap_available():
        raise recorder.RecorderError("--mcap needs the optional package foxglove-sdk: pip install 'cpmctl[mcap]'")
    from cpmctl.foxglove.mcap_records import McapRecordWriter

    rows, meta = recorder.load_dump(path)
    try:
        with McapRecordWriter(out, config, source=f"flight-recorder dump {path.stem}",
                              metadata={"dump": str(path), "sidecar": json.dumps(meta)}) as w:
            w.write(rows)
    except OSError as err:
        raise recorder.RecorderError(f"{out}: cannot write: {err.strerror or err}") from None
    print(f"{out}: {rows.shape[0]} records from {path.stem}", file=sys.stderr)
    return 0


def _resolve(state_dir: str, ref: str):
    if ref == "latest":
        dumps = recorder.list_dumps(state_dir)
        if not dumps:
            raise recorder.RecorderError(f"no flight-recorder dumps in {recorder.flight_dir(state_dir)}")
        return dumps[-1].npz
    return recorder.find_dump(state_dir, ref)


def _list(state_dir: str, as_json: bool) -> int:
    dumps = recorder.list_dumps(state_dir)
    if as_json:
        for d in dumps:
            print(
                json.dumps(
                    {
                        "name": d.name,
                        "path": str(d.npz),
                        "code": d.code,
                        "reason": d.reason,
                        "utc": d.meta.get("utc"),
                        "records": d.meta.get("records"),
                    }
                )
            )
        return 0
    if not dumps:
        print(f"no flight-recorder dumps in {recorder.flight_dir(state_dir)}", file=sys.stderr)
        return 0
    for d in dumps:
        span = ""
        t0, t1 = d.meta.get("t_first_s"), d.meta.get("t_last_s")
        if isinstance(t0, (int, float)) and isinstance(t1, (int, float)):
            span = f"{t1 - t0:7.3f} s"
        print(f"{d.name}  {d.meta.get('records', '?'):>6} rec {span}  {d.code}: {d.reason}")
    return 0
