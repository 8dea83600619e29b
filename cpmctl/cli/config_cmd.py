"""`cpmctl config check FILE...`: validate config files; exit 2 on the first bad one."""

from __future__ import annotations

import argparse
import sys

from cpmctl.config.kinds import KINDS, check_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="validate configuration files")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    c = csub.add_parser("check", help="load and fully validate config files")
    c.add_argument("files", nargs="+", metavar="FILE")
    c.add_argument("--kind", choices=sorted(KINDS), help="file kind (default: recognised from its keys)")
    c.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    for path in args.files:
        kind, _ = check_file(path, args.kind)
        print(f"{path}: ok ({kind})", file=sys.stdout)
    return 0
