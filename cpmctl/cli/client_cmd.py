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
import os
import sys
import time

from cpmctl.ipc import JsonLineClient, request

DEFAULT_SOCKET = "/run/cpmctl/control.sock"
RENEW_EVERY = 0.05  # s: jog --for renews its lease this often (the lease is 0.2 s)
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def socket_path(args: argparse.Namespace) -> str:
    return args.socket or os.environ.get("CPMCTL_SOCKET") or DEFAULT_SOCKET


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("status", help="show the daemon's (or the emulator's) status")
    p.add_argument("--json", action="store_true", help="print the status as one JSON object")
    p.add_argument("--watch", action="store_true", help="repeat until interrupted")
    p.add_argument("--interval", type=_positive, default=0.5, metavar="S", help="--watch period (default 0.5 s)")
    p.set_defaults(run=run_status)

    p = sub.add_parser("start", help="start path following (or the PID baseline) on a named path")
    p.add_argument("--path", metavar="NAME", help="a path named in controller.yaml (default: the first)")
    p.add_argument("--controller", choices=("robust", "state-feedback", "pid"), default="robust",
                   help="robust TFL (27), plain state feedback, or PID trajectory tracking")
    p.add_argument("--speed", type=_finite, metavar="MM_S", help="speed along the path in mm/s (default from config)")
    p.set_defaults(run=run_start)

    for name, text in (
        ("stop", "controlled stop: the path speed ramps to 0, then joint hold"),
        ("estop", "emergency stop: 0 V and firmware DISABLE at once"),
        ("reset", "leave FAULT (to DISABLED) and clear the firmware's latched faults"),
        ("hold", "joint position hold at the current pose (enables the drives)"),
    ):
        p = sub.add_parser(name, help=text)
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
def _result(reply: dict) -> int:
    if reply.get("ok"):
        mode = reply.get("mode")
        if mode:
            print(f"ok: mode {mode}")
        return EXIT_OK
    text = reply.get("error", "the daemon refused the command")
    print(f"cpmctl: error: {text}", file=sys.stderr)
    return EXIT_USAGE if reply.get("kind") == "invalid" else EXIT_FAILED


def run_simple(args: argparse.Namespace) -> int:
    return _result(request(socket_path(args), {"cmd": args.command_name}))


def run_start(args: argparse.Namespace) -> int:
    req: dict = {"cmd": "start", "controller": args.controller}
    if args.path is not None:
        req["path"] = args.path
    if args.speed is not None:
        req["speed"] = args.speed * 1e-3  # mm/s -> m/s
    return _result(request(socket_path(args), req))


def run_jog(args: argparse.Namespace) -> int:
    req: dict = {"cmd": "jog", "velocity": args.velocity}
    if args.joint is not None:
        req["joint"] = args.joint
    else:
        req["axis"] = args.axis
        req["velocity"] = args.velocity * 1e-3  # mm/s -> m/s
    path = socket_path(args)
    if args.duration is None:
        return _result(request(path, req))
    with JsonLineClient(path) as client:
        reply = client.request(req)
        if not reply.get("ok"):
            return _result(reply)
        t_end = time.monotonic() + args.duration
        next_renew = time.monotonic() + RENEW_EVERY
        try:
            while time.monotonic() < t_end:
                time.sleep(max(0.0, min(next_renew, t_end) - time.monotonic()))
                if time.monotonic() >= t_end:
                    break
                reply = client.request(req)
                next_renew += RENEW_EVERY
                if not reply.get("ok"):
                    return _result(reply)
        finally:
            reply = client.request({"cmd": "jog", "stop": True})
    return _result(reply)


# --- status ---------------------------------------------------------------------------------------
def run_status(args: argparse.Namespace) -> int:
    path = socket_path(args)
    if not args.watch:
        return _show(request(path, {"cmd": "status"}), args.json)
    try:
        with JsonLineClient(path) as client:
            while True:
                code = _show(client.request({"cmd": "status"}), args.json)
                if code != EXIT_OK:
                    return code
                sys.stdout.flush()
                time.sleep(args.interval)
    except KeyboardInterrupt:
        return EXIT_OK


def _show(reply: dict, as_json: bool) -> int:
    if not reply.get("ok", False):
        return _result(reply)
    body = {k: v for k, v in reply.items() if k != "ok"}
    if as_json:
        print(json.dumps(body, separators=(",", ":")))
    else:
        print(format_status(body))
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
    faults = s.get("faults") or []
    listed = "; ".join(f"{f['code']}: {f['reason']}" for f in faults)
    lines.append("faults             " + (listed or "none"))
    if s.get("not_ready"):
        lines.append(f"NOT READY          {s['not_ready']} (start, jog and hold are refused until it clears)")
    lines.append(f"transversal error  {_num(s.get('transversal_error_mm'))} mm    "
                 f"speed {_num(s.get('speed_mm_s'), '{:.1f}')} mm/s (ref {_num(s.get('speed_ref_mm_s'), '{:.0f}')})")
    lp = s["loop"]
    lines.append(f"loop               {lp['rate_hz']:g} Hz, period error p99 "
                 f"{_num(lp.get('period_error_us_p99'), '{:.0f}')} us, exec p99 {_num(lp.get('exec_us_p99'), '{:.0f}')}"
                 f" us, missed {lp.get('missed_cycles')}")
    fw = s.get("firmware") or {}
    lines.append(f"firmware           {fw.get('state')}, faults {', '.join(fw.get('faults') or []) or 'none'}")
    sat = s.get("saturation") or {}
    lines.append(f"saturation         {sat.get('cycles', 0)} cycles")
    return "\n".join(lines)


