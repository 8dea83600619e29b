"""`cpmctl foxglove --socket DAEMON_SOCK [--host 127.0.0.1] [--port 8765]`: the live Foxglove bridge."""

from __future__ import annotations

import argparse
import importlib.util

from cpmctl.errors import CommandError


def add_parser(sub: argparse._SubParsersAction) -> None:
    from cpmctl.foxglove.bridge import DEFAULT_HOST, DEFAULT_PORT, DEFAULT_RATE_HZ

    p = sub.add_parser(
        "foxglove", help="serve the daemon's state to Foxglove on a WebSocket (a separate process)",
        description="Poll the daemon's status over its control socket and serve the arm's frames, scene, "
        "joint states, voltages, xi/eta and mode changes on a Foxglove WebSocket. Prints "
        "'foxglove: serving ws://HOST:PORT' once serving. Open cpmctl/foxglove/layout.json in Foxglove.")
    p.add_argument("--socket", dest="daemon_socket", metavar="PATH",
                   help="the daemon's control socket (same as the global --socket)")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to listen on (default {DEFAULT_HOST})")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"TCP port, 0 = any free one (default {DEFAULT_PORT})")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"status polls per second (default {DEFAULT_RATE_HZ:g}; the daemon publishes ~50 Hz)")
    p.add_argument("--config", metavar="FILE", help="controller.yaml for geometry and paths (default: the daemon's)")
    p.add_argument("--print-layout", action="store_true",
                   help="print the shipped Foxglove layout (JSON) on stdout and exit: cpmctl foxglove "
                   "--print-layout > cpmctl-layout.json, then import it in Foxglove")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.print_layout:
        from cpmctl.foxglove.layout import LAYOUT_FILE

        print(LAYOUT_FILE.read_text(), end="")
        return 0
    if importlib.util.find_spec("foxglove") is None:
        raise CommandError("cpmctl foxglove needs the optional package foxglove-sdk: pip install 'cpmctl[foxglove]'")
    if not 0 <= args.port <= 65535:
        raise CommandError(f"--port must be 0..65535, got {args.port}")
    from cpmctl.client import default_socket
    from cpmctl.foxglove.bridge import serve

    return serve(args.daemon_socket or args.socket or default_socket(), args.host, args.port, args.rate, args.config)
