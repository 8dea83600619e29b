"""`cpmctl emulator`: serve the emulated CPM (true plant + firmware twin) to a controller.

    cpmctl emulator --config config/emulator.yaml --transport serial|slcan|virtual --link PATH
                    [--socket PATH] [--clock lockstep|realtime] [--busy-poll]
                    [--cpus SPEC] [--nice N] [--fifo PRIORITY]

serial and slcan create a pty and make PATH a symlink to it (removed on exit); the daemon opens
PATH as its serial port, or with python-can's slcan interface. ``--socket`` serves the status
(``cpmctl --socket PATH status --json``) and run-time fault injection. SIGTERM or SIGINT: 0 V,
links and socket removed, exit 0. Start-up information goes to stderr; nothing to stdout.

The emulator stands for firmware on its own microcontroller, which never waits for the host's
other work. On a development machine its loop thread therefore takes, by default, the FIRST CPU
this process may use (the daemon's shipped loop.realtime takes the last) at nice -10, so that
neither the daemon's busy-wait nor a test run beside them delays a reply (docs/realtime.md).
A refusal (no CAP_SYS_NICE) is a warning, never an error. ``--cpus ''`` and ``--nice 0`` turn it off.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from cpmctl.config.cpus import cpu_spec_error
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
    p.add_argument("--cpus", type=_cpus, default=DEFAULT_CPUS, metavar="SPEC",
                   help=f"CPUs of the loop thread: '1', '0-3', 'first', 'last', or '' to leave them "
                        f"(default {DEFAULT_CPUS!r})")
    p.add_argument("--nice", type=_nice, default=DEFAULT_NICE, metavar="N",
                   help=f"nice level of the loop thread, -20..19 (default {DEFAULT_NICE})")
    p.add_argument("--fifo", type=_fifo, default=0, metavar="PRIORITY",
                   help="run the loop thread SCHED_FIFO at this priority (1..99) instead of a nice level")
    p.set_defaults(run=run)


DEFAULT_CPUS = "first"  # the daemon's shipped loop.realtime.cpus is "last"
DEFAULT_NICE = -10


def _cpus(text: str) -> str:
    why = cpu_spec_error(text)
    if why:
        raise argparse.ArgumentTypeError(why)
    return text


def _ranged(text: str, lo: int, hi: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [{lo}, {hi}], got {text!r}") from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"must be an integer in [{lo}, {hi}], got {value}")
    return value


def _nice(text: str) -> int:
    from cpmctl.runtime.rtsched import NICE_MAX, NICE_MIN

    return _ranged(text, NICE_MIN, NICE_MAX)


def _fifo(text: str) -> int:
    from cpmctl.runtime.rtsched import FIFO_PRIORITY_MAX, FIFO_PRIORITY_MIN

    return _ranged(text, FIFO_PRIORITY_MIN, FIFO_PRIORITY_MAX)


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
            placed = _place_loop_thread(args)
            from cpmctl.runtime import rtsched

            rtsched.freeze_heap()  # no full collection of the start-up heap while serving
            print(f"cpmctl emulator: ready: {args.transport} on {where}{sock}, clock {args.clock}, "
                  f"scenario {args.config}{placed}", file=sys.stderr, flush=True)
            server.serve(stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    print("cpmctl emulator: stopped", file=sys.stderr, flush=True)
    return 0


def _place_loop_thread(args: argparse.Namespace) -> str:
    """Apply --cpus / --nice / --fifo to this (the serving) thread; the process's other threads
    (the status socket's) go to the same CPUs, at their own priority, so that a GIL they hold
    is never stuck behind the daemon's busy-waiting loop on its CPU (docs/realtime.md). Returns
    the start-up line's note; refusals are printed as warnings."""
    if not (args.cpus or args.nice or args.fifo):
        return ""
    from cpmctl.runtime import rtsched

    report = rtsched.apply(bool(args.fifo), args.fifo or 80, args.cpus, nice=0 if args.fifo else args.nice,
                           others=rtsched.other_tasks(), others_follow=True, source="cpmctl emulator",
                           key_prefix="emulator")
    for text in report.warnings:
        print(f"cpmctl emulator: warning: {text}", file=sys.stderr, flush=True)
    return f", loop thread: {', '.join(report.applied)}" if report.applied else ""
