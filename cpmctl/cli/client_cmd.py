"""The operator's commands to a running daemon (or, for ``status``, an emulator) over the control
socket: status, start, stop, estop, reset, hold, jog.

The socket is the global ``--socket PATH``, else $CPMCTL_SOCKET, else /run/cpmctl/control.sock.
Display units: mm and mm/s (the wire and the config are SI). Exit codes: 0 ok, 1 refused or
failed (e.g. start in FAULT, no daemon), 2 a bad command (the daemon names what was wrong).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from cpmctl.client import Client, CommandInvalid, CommandRefused, default_socket, dumps
from cpmctl.control import laws

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
CONTROLLER_CHOICES = laws.CLI_CHOICES  # start --controller (and cpmctl demo); default first
CONTROLLER_HELP = "; ".join(f"{law.cli_name}: {law.help}" for law in laws.LAWS.values())


def socket_path(args: argparse.Namespace) -> str:
    return args.socket or default_socket()


def _json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the daemon's reply as one JSON object")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("status", help="show the daemon's (or the emulator's) status")
    p.add_argument("--json", action="store_true",
                   help="print the status as one JSON object (one a line with --watch)")
    p.add_argument("--watch", action="store_true", help="repeat until interrupted")
    p.add_argument("--interval", type=_positive, default=0.5, metavar="S", help="--watch period (default 0.5 s)")
    p.set_defaults(run=run_status)

    p = sub.add_parser("start", help="start path following (or the PID baseline) on a named path")
    p.add_argument("--path", metavar="NAME",
                   help="a path named in controller.yaml, e.g. paper-fig3, paper-fig4, vertical-ellipse "
                   "(default: the first)")
    p.add_argument("--controller", choices=CONTROLLER_CHOICES, default=CONTROLLER_CHOICES[0],
                   help=CONTROLLER_HELP)
    p.add_argument("--speed", type=_finite, metavar="MM_S", help="speed along the path in mm/s (default from config)")
    _json_flag(p)
    p.set_defaults(run=run_start)

    for name, text in (
        ("stop", "controlled stop: the path speed ramps to 0, then joint hold"),
        ("estop", "emergency stop: 0 V and firmware DISABLE at once, latched (ESTOP) until reset"),
        ("reset", "leave FAULT or ESTOP (to DISABLED) and clear the firmware's latched faults"),
        ("hold", "joint position hold at the current pose (enables the drives)"),
    ):
        p = sub.add_parser(name, help=text)
        _json_flag(p)
        p.set_defaults(run=run_simple, command_name=name)

    p = sub.add_parser(
        "jog", help="jog a joint (rad/s) or the wrist along x, y, z (mm/s) under a 0.2 s lease",
        description="Jog under a lease: without --for it moves for one lease (0.2 s); with --for it renews "
        "the lease every 50 ms for that long, then ends the jog. If this command dies, the arm stops.",
    )
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--joint", type=int, choices=(1, 2, 3, 4), metavar="N",
                        help="joint 1 waist, 2 shoulder, 3 elbow, 4 wrist")
    target.add_argument("--axis", choices=("x", "y", "z"), help="Cartesian axis of the wrist (base frame)")
    p.add_argument("--velocity", type=_finite, required=True, metavar="V",
                   help="rad/s for --joint, mm/s for --axis")
    p.add_argument("--for", dest="duration", type=_positive, metavar="SECONDS", help="keep jogging this long")
    _json_flag(p)
    p.set_defaults(run=run_jog)


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _positive(text: str) -> float:
    v = _finite(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


# --- replies ------------------------------------------------------------------------------------
def _command(args: argparse.Namespace, call) -> int:
    """Run ``call(client)``; print ``ok: mode X`` (or the JSON reply); map refusals to exit codes."""
    try:
        with Client(socket_path(args)) as client:
            reply = call(client)
    except CommandRefused as err:
        return _refused(args, err)
    if args.json:
        print(dumps(reply))
    elif reply.get("mode"):
        print(f"ok: mode {reply['mode']}")
    return EXIT_OK


def _refused(args: argparse.Namespace, err: CommandRefused) -> int:
    if args.json:
        print(dumps(err.reply))
    print(f"cpmctl: error: {err}", file=sys.stderr)
    return EXIT_USAGE if isinstance(err, CommandInvalid) else EXIT_FAILED


def run_simple(args: argparse.Namespace) -> int:
    return _command(args, lambda c: getattr(c, args.command_name)())


def run_start(args: argparse.Namespace) -> int:
    speed = None if args.speed is None else args.speed * 1e-3  # mm/s -> m/s
    return _command(args, lambda c: c.start(path=args.path, controller=args.controller, speed=speed))


def run_jog(args: argparse.Namespace) -> int:
    # --axis velocities are given in mm/s; the wire is m/s
    velocity = args.velocity if args.joint is not None else args.velocity * 1e-3
    return _command(args, lambda c: c.jog(joint=args.joint, axis=args.axis, velocity=velocity,
                                          duration=args.duration))


# --- status ---------------------------------------------------------------------------------------
def run_status(args: argparse.Namespace) -> int:
    try:
        with Client(socket_path(args)) as client:
            statuses = client.watch(args.interval) if args.watch else iter([client.status()])
            for body in statuses:
                print(dumps(body) if args.json else format_status(body))
                sys.stdout.flush()
    except CommandRefused as err:
        return _refused(args, err)
    except KeyboardInterrupt:
        if not args.watch:
            raise
    return EXIT_OK


def _num(v, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def format_status(s: dict) -> str:
    """A few readable lines; the daemon's status gets a summary, anything else key: value."""
    if "loop" not in s or "mode" not in s:
        return "\n".join(f"{k:<20} {json.dumps(v)}" for k, v in s.items())
    lines = []
    run = f" ({s['controller']} on {s['path']})" if s.get("path") else ""
    lines.append(f"mode               {s['mode']}{run}")
    ap = s.get("approach")
    if ap:  # the approach phase of PATH (docs/approach.md)
        lines.append(f"phase              approach: {100 * ap['progress']:.0f} % of {ap['duration_s']:.1f} s, from "
                     f"{ap['start_distance_mm']:.0f} mm off{' (stopping)' if ap['stopping'] else ''}")
    elif s.get("phase"):
        lines.append(f"phase              {s['phase']}")
    faults = s.get("faults") or []
    listed = "; ".join(f"{f['code']}: {f['reason']}" for f in faults)
    lines.append("faults             " + (listed or "none"))
    if s["mode"] == "ESTOP":
        lines.append("ESTOP              latched at 0 V: every command but estop and reset is refused; reset to leave")
    if s.get("not_ready"):
        lines.append(f"NOT READY          {s['not_ready']} (start, jog and hold are refused until it clears)")
    lines.append(f"transversal error  {_num(s.get('transversal_error_mm'))} mm    "
                 f"speed {_num(s.get('speed_mm_s'), '{:.1f}')} mm/s (ref {_num(s.get('speed_ref_mm_s'), '{:.0f}')})"
                 + (" at the end of the run" if s.get("path_figures") == "end of run" else ""))
    lp = s["loop"]
    lines.append(f"loop               {lp['rate_hz']:g} Hz, period error p99 "
                 f"{_num(lp.get('period_error_us_p99'), '{:.0f}')} us, exec p99 {_num(lp.get('exec_us_p99'), '{:.0f}')}"
                 f" us, missed {lp.get('missed_cycles')}")
    fw = s.get("firmware") or {}
    lines.append(f"firmware           {fw.get('state')}, faults {', '.join(fw.get('faults') or []) or 'none'}")
    sat = s.get("saturation") or {}
    lines.append(f"saturation         {sat.get('cycles', 0)} cycles")
    return "\n".join(lines)


