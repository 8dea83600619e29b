"""`cpmctl emulator`: serve the emulated CPM (true plant + firmware twin) to a controller.

    cpmctl emulator --config config/emulator.yaml --transport serial|slcan|virtual --link PATH
                    [--socket PATH] [--clock lockstep|realtime] [--busy-poll]

serial and slcan create a pty and make PATH a symlink to it (removed on exit); the daemon opens
PATH as its serial port, or with python-can's slcan interface. ``--socket`` serves the status
(``cpmctl --socket PATH status --json``) and run-time fault injection. SIGTERM or SIGINT: 0 V,
links and socket removed, exit 0. Start-up information goes to stderr; nothing to stdout.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from cpmctl.emulator.choices import CLOCKS, REALTIME, TRANSPORTS


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("emulator", help="run the CPM emulator (true plant + firmware) on a pty or virtual bus")
    p.add_argument("--config", required=True, metavar="FILE", help="scenario file, e.g. config/emulator.yaml")
    p.add_argument("--transport", choices=TRANSPORTS, default="serial", help="how the controller connects")
    p.add_argument("--link", required=True, metavar="PATH",
                   help="symlink to create for the pty (serial, slcan), or the virtual bus channel")
    p.add_argument("--socket", dest="emulator_socket", metavar="PATH", help="status / fault-injection socket")
    p.add_argument("--clock", choices=CLOCKS, default=REALTIME,
                   help="realtime: the plant runs on the wall clock; lockstep: one period per voltage command")
    p.add_argument("--busy-poll", action="store_true",
                   help="poll the link without sleeping, as firmware does (takes a whole core)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from cpmctl.config.emulator import load_emulator
    from cpmctl.emulator.server import EmulatorServer

    cfg = load_emulator(args.config)
    socket_path = args.emulator_socket or getattr(args, "socket", None)
    stop = threading.Event()

    def on_signal(signum, frame):  # noqa: ARG001 - signal handler signature
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        with EmulatorServer(cfg, args.transport, args.link, socket_path, args.clock,
                            busy_poll=args.busy_poll) as server:
            where = f"{args.link} -> {server.slave_path}" if server.slave_path else f"channel {args.link}"
            sock = f", status socket {socket_path}" if socket_path else ""
            print(f"cpmctl emulator: ready: {args.transport} on {where}{sock}, clock {args.clock}, "
                  f"scenario {args.config}", file=sys.stderr, flush=True)
            server.serve(stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    print("cpmctl emulator: stopped", file=sys.stderr, flush=True)
    return 0
