"""The `cpmctl` command line. Each subcommand lives in its own module under cpmctl.cli.

Exit codes: 0 ok, 1 refused or failed, 2 usage or configuration error. User errors print one
line on stderr (``cpmctl: error: ...``), never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

from cpmctl import __version__
from cpmctl.errors import CommandError, ConfigError, CpmError

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

# subcommand -> module under cpmctl.cli that defines add_parser(subparsers) and run(args) -> int
COMMANDS = {
    "config": "config_cmd",
    "bench": "bench_cmd",
    "daemon": "daemon_cmd",
    "emulator": "emulator_cmd",
    "status": "client_cmd",
    "start": "client_cmd",
    "stop": "client_cmd",
    "estop": "client_cmd",
    "reset": "client_cmd",
    "hold": "client_cmd",
    "jog": "client_cmd",
    "recorder": "recorder_cmd",
    "experiment": "experiment_cmd",
    "init": "init_cmd",
    "foxglove": "foxglove_cmd",
    "demo": "demo_cmd",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's usage errors: one line, exit 2
        self.print_usage(sys.stderr)
        print(f"cpmctl: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="cpmctl", description="Robust TFL path-following controller for the CPM arm")
    parser.add_argument("--socket", metavar="PATH", help="control socket of the daemon or the emulator")
    parser.add_argument("--version", action="version", version=f"cpmctl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    seen = set()
    for mod_name in dict.fromkeys(COMMANDS.values()):
        try:
            mod = importlib.import_module(f"cpmctl.cli.{mod_name}")
        except ModuleNotFoundError as err:
            if err.name == f"cpmctl.cli.{mod_name}":
                continue  # subcommand not built yet
            raise
        mod.add_parser(sub)
        seen.add(mod_name)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None) or not hasattr(args, "run"):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.run(args) or 0)
    except BrokenPipeError:
        # the reader went away (``cpmctl status | head``): stop quietly, like other Unix tools,
        # and keep Python from complaining again when it flushes stdout at exit
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAILED
    except ConfigError as err:
        print(f"cpmctl: config error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except CommandError as err:
        print(f"cpmctl: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except (CpmError, OSError) as err:
        print(f"cpmctl: error: {err}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("cpmctl: interrupted", file=sys.stderr)
        return 130


def _entry() -> None:
    sys.exit(main())
