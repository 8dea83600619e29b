"""`cpmctl daemon --config FILE`: the controller service (see cpmctl.runtime.daemon)."""

from __future__ import annotations

import argparse
import logging


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "daemon",
        help="run the controller service (the real-time loop and the control socket)",
        description="Run the controller: loop, estimator, supervisor, laws, control socket. Transport, "
        "device and socket come from the config; the flags override them.",
    )
    p.add_argument("--config", required=True, metavar="FILE", help="controller.yaml")
    p.add_argument("--transport", choices=("serial", "can"), help="override transport.kind")
    p.add_argument("--port", metavar="DEV", help="serial device or pyserial URL (transport.port)")
    p.add_argument("--can-interface", metavar="NAME", help="python-can interface, e.g. socketcan, slcan")
    p.add_argument("--can-channel", metavar="CH", help="python-can channel, e.g. can0, /dev/ttyACM0")
    p.add_argument("--socket", dest="daemon_socket", metavar="PATH",
                   help="control socket path (socket.path; same as the global --socket)")
    p.add_argument("--state-dir", metavar="DIR", help="flight-recorder dumps and telemetry (state_dir)")
    p.add_argument("--can-log", metavar="FILE", help="record every frame of the link to FILE (python-can's "
                   "writers by extension: .blf .asc .log .csv .trc), off the loop thread")
    p.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from cpmctl.runtime.daemon import Daemon, Overrides
    from cpmctl.runtime.logsetup import setup_logging

    if args.can_log:
        from cpmctl.transport.can_log import check_path

        check_path(args.can_log)  # a bad file name is a usage error, before anything starts
    logs = setup_logging(getattr(logging, args.log_level.upper()))  # journald-aware, off the loop thread
    ov = Overrides(transport=args.transport, port=args.port, can_interface=args.can_interface,
                   can_channel=args.can_channel, socket=args.daemon_socket or args.socket, state_dir=args.state_dir,
                   can_log=args.can_log)
    try:
        return Daemon(args.config, ov).run()
    finally:
        logs.close()
