"""`cpmctl init DIR`: write editable copies of the shipped config files into DIR."""

from __future__ import annotations

import argparse

from cpmctl.config.shipped import NAMES, write_copies


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "init", help="write editable copies of the default config files into DIR",
        description=f"Copy the shipped {', '.join(NAMES)} into DIR (created if missing). "
        "`cpmctl init config` in a working directory makes its ./config/ the default of every command.")
    p.add_argument("directory", metavar="DIR")
    p.add_argument("--force", action="store_true", help="overwrite files that are already there")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    for path in write_copies(args.directory, force=args.force):
        print(f"wrote {path}")
    return 0
