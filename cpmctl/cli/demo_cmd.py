"""`cpmctl demo`: the main job in one command -- the emulator and the daemon as child processes,
path following live, then a clean stop.

    cpmctl demo [--path paper-fig3|paper-fig4|NAME] [--controller robust|state-feedback|pid]
                [--speed MM_S] [--transport serial|slcan] [--duration S] [--foxglove] [--json]

It runs exactly the README's quick start: ``cpmctl emulator --config config/emulator.yaml``
(the uncertain plant, real time, on a pty) and ``cpmctl daemon --config config/controller.yaml``
on that pty (serial, or python-can's slcan interface), with every pty, socket, state directory
and log in a private ``mkdtemp`` directory. It waits for the daemon's READY=1 (the first start
compiles the kernels: tens of seconds, shown on stderr), starts the path and shows the daemon's
status live. Ctrl-C, SIGTERM, SIGHUP or the end of ``--duration``: ``stop`` (the path speed ramps
to 0), wait for HOLD, ``disable`` (0 V, firmware DISABLE), check on the emulator that the plant
sees 0 V, end the children (SIGTERM, then SIGKILL), remove the directory, exit 0. A second Ctrl-C
cuts the stop short with ``estop``.

A FAULT: its code and reason, the flight-recorder dump's path; the directory is then kept with
only the dump and the children's logs (evidence), and the exit code is 1. A child that exits on
its own: a message naming it and how it ended, exit 1. Bad arguments: one line, exit 2, before
any child starts. ``--json`` prints a summary object on stdout (the view then goes to stderr):
the children's PIDs and exit codes, the last status, the fault, the plant at the end.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from cpmctl.cli.children import (
    Child,
    ChildFailed,
    describe_exit,
    drain,
    notify_socket,
    pid_running,
    wait_notify_ready,
    wait_until,
)
from cpmctl.cli.client_cmd import CONTROLLER_CHOICES, CONTROLLER_HELP
from cpmctl.cli.demo_view import StatusView, fault_text
from cpmctl.errors import CommandError, TransportError

EXIT_OK, EXIT_FAILED = 0, 1
READY_TIMEOUT = 600.0  # s: a cold numba cache on a loaded 2-core machine compiles for minutes
EMULATOR_TIMEOUT = 120.0  # s: the emulator's pty and status socket
FOXGLOVE_TIMEOUT = 60.0  # s: until the bridge prints its address
END_TIMEOUT = 15.0  # s: SIGTERM, then SIGKILL
POLL = 0.5  # s between status requests (the daemon's socket thread shares the GIL with its loop)
DUMP_WAIT = 5.0  # s: the recorder writes its dump off the loop's thread
SUN_PATH_MAX = 107  # bytes of a Unix socket path (sockaddr_un.sun_path, less the NUL)
SERVING = re.compile(r"foxglove: serving (ws://\S+)")


def shipped_config(name: str) -> Path:
    """The one place the demo finds a shipped config: ``config/NAME`` under the working directory
    (as the README's commands name them), else the copy shipped in the package."""
    from cpmctl.config.shipped import default_config

    return Path(default_config(name))


def foxglove_available() -> bool:
    """Whether this build has ``cpmctl foxglove`` (registered in cpmctl.cli.COMMANDS)."""
    from cpmctl import cli

    mod = cli.COMMANDS.get("foxglove")
    return mod is not None and importlib.util.find_spec(f"cpmctl.cli.{mod}") is not None


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="run the emulator and the daemon, follow a path live, stop cleanly (Ctrl-C)",
        description="Start the emulator (config/emulator.yaml) and the daemon (config/controller.yaml) as the "
        "README's quick start does, follow a path and show the status live. Ctrl-C, SIGTERM or --duration: "
        "stop on the path, hold, disable (0 V), end both, remove the temporary files.",
    )
    p.add_argument("--path", metavar="NAME", help="a path of config/controller.yaml: paper-fig3, paper-fig4, "
                   "vertical-ellipse, ... (default: the first)")
    p.add_argument("--controller", choices=CONTROLLER_CHOICES, default=CONTROLLER_CHOICES[0], help=CONTROLLER_HELP)
    p.add_argument("--speed", type=float, metavar="MM_S", help="speed along the path in mm/s (default from config)")
    p.add_argument("--transport", choices=("serial", "slcan"), default="serial",
                   help="serial: the framed serial link; slcan: an slcan USB-CAN adapter (python-can)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after this many seconds on the path "
                   "(default: until Ctrl-C)")
    p.add_argument("--foxglove", action="store_true", help="also serve the status to Foxglove (cpmctl foxglove)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout at the end")
    p.set_defaults(run=run)


@dataclass(frozen=True)
class Plan:
    controller_config: str
    emulator_config: str
    path: str
    controller: str
    speed: float  # m/s
    transport: str
    duration: float | None
    foxglove: bool
    deceleration: float  # m/s^2, stop.deceleration
    stop_timeout: float  # s, stop.timeout


def plan_from_args(args: argparse.Namespace) -> Plan:
    """Validate everything before any child starts; a bad argument is a CommandError."""
    from cpmctl.config.controller import load_controller
    from cpmctl.emulator.stability import load_checked

    ctl_path, emu_path = shipped_config("controller.yaml"), shipped_config("emulator.yaml")
    cfg = load_controller(str(ctl_path))
    load_checked(str(emu_path))
    path = args.path if args.path is not None else next(iter(cfg.paths))
    if path not in cfg.paths:
        raise CommandError(f"demo: --path: unknown path {path!r} (known in {ctl_path}: {', '.join(cfg.paths)})")
    limit = cfg.safety.max_path_speed
    if args.speed is None:
        speed = cfg.controllers.tangential.speed_ref
    else:
        if not math.isfinite(args.speed) or args.speed == 0.0:
            raise CommandError(f"demo: --speed must be a finite, non-zero speed in mm/s, got {args.speed:g}")
        speed = args.speed * 1e-3  # mm/s -> m/s
        if abs(speed) > limit:
            raise CommandError(f"demo: --speed {args.speed:g} mm/s exceeds safety.max_path_speed "
                               f"{limit * 1e3:g} mm/s of {ctl_path}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CommandError(f"demo: --duration must be a positive number of seconds, got {args.duration:g}")
    if args.foxglove and not foxglove_available():
        raise CommandError("demo: --foxglove: this build has no 'cpmctl foxglove' command")
    return Plan(str(ctl_path), str(emu_path), path, args.controller, float(speed), args.transport, args.duration,
                bool(args.foxglove), cfg.stop.deceleration, cfg.stop.timeout)


def run(args: argparse.Namespace) -> int:
    plan = plan_from_args(args)
    view_out = sys.stderr if args.json else sys.stdout
    demo = Demo(plan, StatusView(view_out, view_out.isatty()))
    code = demo.run()
    if args.json:
        print(json.dumps(demo.summary(code), separators=(",", ":")))
    return code


def _log(text: str) -> None:
    print(f"demo: {text}", file=sys.stderr, flush=True)


class Demo:
    """One demo run: the children, the run on the path, the orderly end (see the module doc)."""

    def __init__(self, plan: Plan, view: StatusView):
        self.plan = plan
        self.view = view
        self.signals: list[str] = []  # appended by the signal handler (no lock may be taken there)
        self.children: dict[str, Child] = {}
        self.tmp: str | None = None
        self.tmp_removed = False
        self.kept: str | None = None
        self.reason = "duration"
        self.last_status: dict = {}
        self.fault: dict | None = None
        self.dump: str | None = None
        self.plant_at_end: dict | None = None
        self.foxglove_url: str | None = None
        self.t_path: float | None = None
        self.exits: dict[str, str] = {}
        self.daemon: Child | None = None
        self.ctl_sock = self.emu_sock = ""
        self.notify = None

    # --- signals -----------------------------------------------------------------------------
    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        # Only a list append: a handler that took a lock (threading.Event.set) would deadlock
        # when the signal lands while the main thread holds that same lock.
        self.signals.append(signal.Signals(signum).name)

    def _stopping(self) -> bool:
        return bool(self.signals)

    def _sleep(self, seconds: float) -> None:
        """Sleep, but wake within 50 ms of a signal."""
        end = time.monotonic() + seconds
        while not self.signals and (left := end - time.monotonic()) > 0:
            time.sleep(min(left, 0.05))

    # --- the run -----------------------------------------------------------------------------
    def run(self) -> int:
        handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
        previous = {s: signal.signal(s, self._on_signal) for s in handled}
        self.tmp = tempfile.mkdtemp(prefix="cpmctl-demo-")
        code = EXIT_FAILED
        try:
            code = self._run()
        except ChildFailed as err:
            self.reason = "child exited"
            _log(str(err))
        except (TransportError, CommandError) as err:
            self.reason = "error"
            _log(f"error: {err}")
        finally:
            self._end_children()
            if self.notify is not None:
                self.notify.close()
            self._clean_up()
            for s, handler in previous.items():
                signal.signal(s, handler)
        left = self.children_left()
        if left:
            _log(f"ERROR: still running: {', '.join(map(str, left))}")
            code = EXIT_FAILED
        return code

    def _run(self) -> int:
        p, tmp = self.plan, self.tmp
        link, emu_sock, ctl_sock = f"{tmp}/cpm-tty", f"{tmp}/emu.sock", f"{tmp}/cpm.sock"
        self.ctl_sock, self.emu_sock = ctl_sock, emu_sock
        if len(ctl_sock.encode()) > SUN_PATH_MAX:
            raise CommandError(f"the temporary directory {tmp} is too deep for a Unix socket path "
                               f"(at most {SUN_PATH_MAX} bytes); set TMPDIR to a shorter one")
        _log(f"files in {tmp}")
        if not self._warm_up():
            return self._interrupted()
        emu = self._spawn("emulator", ["emulator", "--config", p.emulator_config, "--transport", p.transport,
                                       "--link", link, "--socket", emu_sock, "--clock", "realtime"])
        if not wait_until(lambda: os.path.exists(link) and _status_ok(emu_sock), emu, EMULATOR_TIMEOUT,
                          f"serve {link}", self._stopping):
            return self._interrupted()
        link_args = ["--port", link] if p.transport == "serial" else \
            ["--transport", "can", "--can-interface", "slcan", "--can-channel", link]
        # open until the daemon has ended, as systemd's: its later STATUS= messages must not fail
        self.notify = notify_socket(f"{tmp}/notify")
        daemon = self._spawn("daemon", ["daemon", "--config", p.controller_config, *link_args, "--socket",
                                        ctl_sock, "--state-dir", f"{tmp}/state"],
                             env={"NOTIFY_SOCKET": f"{tmp}/notify"})
        self.daemon = daemon
        try:
            ready = wait_notify_ready(self.notify, daemon, READY_TIMEOUT, self._progress, self._stopping)
        finally:
            self._progress_done()
        if not ready:
            return self._interrupted()
        _log(f"daemon ready ({p.transport}); pids: emulator {emu.pid}, daemon {daemon.pid}")
        if p.foxglove:
            fox = self._spawn("foxglove", ["foxglove", "--socket", ctl_sock])
            if not wait_until(lambda: _serving(fox) is not None, fox, FOXGLOVE_TIMEOUT, "print its address",
                              self._stopping):
                return self._interrupted()
            self.foxglove_url = _serving(fox)
            _log(f"foxglove: open {self.foxglove_url} (pid {fox.pid})")
        req = {"cmd": "start", "path": p.path, "controller": p.controller, "speed": p.speed}
        reply = self._request(req)
        if not reply.get("ok"):
            st = self._status()
            if st.get("mode") == "FAULT":
                return self._on_fault(st)
            _log(f"the daemon refused start: {reply.get('error')}")
            self.reason = "start refused"
            return EXIT_FAILED
        self.t_path = time.monotonic()
        hint = "" if p.duration is None else f" for {p.duration:g} s"
        _log(f"following {p.path} with {p.controller} at {p.speed * 1e3:g} mm/s{hint}; Ctrl-C stops")
        while True:
            st = self._status()
            elapsed = time.monotonic() - self.t_path
            if st.get("mode") == "FAULT":
                return self._on_fault(st)
            self.view.show(st, elapsed, self._header(elapsed))
            if self._stopping():
                self.reason = self.signals[0]
                break
            if p.duration is not None and elapsed >= p.duration:
                break
            wait = POLL if p.duration is None else min(POLL, max(0.0, p.duration - elapsed))
            self._sleep(wait)
        return self._orderly_stop()

    def _warm_up(self) -> bool:
        """Compile the daemon's kernels into numba's on-disk cache here, before the emulator starts:
        a cold first compile takes tens of seconds, and the plant, disabled under gravity all that
        time, sags out of the soft joint limits (the daemon then refuses ``start``). The daemon
        then loads them from the cache in a second. False if interrupted."""
        from cpmctl.config.control import load_control
        from cpmctl.runtime.warmup import warm_up

        failure: list[BaseException] = []

        def work() -> None:
            try:
                warm_up(load_control(self.plan.controller_config))
            except BaseException as err:  # noqa: BLE001 - reported by the main thread
                failure.append(err)

        worker = threading.Thread(target=work, name="demo-warm-up", daemon=True)
        t0 = time.monotonic()
        worker.start()
        try:
            while worker.is_alive():
                worker.join(0.5)
                if self._stopping():
                    return False
                if worker.is_alive():
                    self._progress(time.monotonic() - t0, "compiling the controller's kernels (first run only)")
        finally:
            self._progress_done()
        if failure:
            raise failure[0]
        return True

    def _header(self, elapsed: float) -> str:
        p = self.plan
        of = "" if p.duration is None else f" of {p.duration:g}"
        return (f"cpmctl demo: {p.controller} on {p.path} at {p.speed * 1e3:g} mm/s, {p.transport}, "
                f"{elapsed:.0f}{of} s (Ctrl-C stops)")

    def _interrupted(self) -> int:
        self.reason = self.signals[0] if self.signals else "interrupted"
        _log(f"{self.reason} before the path started; ending")
        return EXIT_OK

    # --- the end -------------------------------------------------------------------------------
    def _orderly_stop(self) -> int:
        """stop -> HOLD -> disable -> DISABLED, then the plant must see 0 V."""
        p = self.plan
        self.view.release()
        _log(f"{self.reason}: stopping on the path")
        st = self._status()
        if st.get("mode") in ("PATH", "TRAJECTORY", "STOPPING", "JOG"):
            self._request({"cmd": "stop"})
            budget = abs(p.speed) / p.deceleration + p.stop_timeout + 5.0
            st = self._wait_mode(("HOLD", "DISABLED", "FAULT", "ESTOP"), budget)
            if st.get("mode") == "FAULT":
                return self._on_fault(st)
            if st.get("mode") not in ("HOLD", "DISABLED", "ESTOP"):
                _log(f"no HOLD within {budget:g} s (mode {st.get('mode')}); estop")
                self._request({"cmd": "estop"})
        if st.get("mode") not in ("DISABLED", "ESTOP"):  # ESTOP: 0 V already, latched
            reply = self._request({"cmd": "disable"})
            if not reply.get("ok"):
                _log(f"disable refused: {reply.get('error')}; estop")
                self._request({"cmd": "estop"})
            st = self._wait_mode(("DISABLED", "FAULT", "ESTOP"), 5.0)
        self.last_status = st
        if st.get("mode") == "FAULT":
            return self._on_fault(st)
        self.view.final(st, time.monotonic() - (self.t_path or time.monotonic()))
        return EXIT_OK if self._plant_at_zero() else EXIT_FAILED

    def _wait_mode(self, modes: tuple[str, ...], timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        st = self._status()
        while st.get("mode") not in modes and time.monotonic() < deadline:
            if len(self.signals) >= 2 and st.get("mode") not in ("DISABLED", "ESTOP"):  # a second Ctrl-C: estop now
                self._request({"cmd": "estop"})
                _log(f"second {self.signals[-1]}: estop")
            time.sleep(0.1)
            st = self._status()
        return st

    def _plant_at_zero(self) -> bool:
        """The emulator's own view: firmware state and the voltage it applies (the plant's truth)."""
        from cpmctl import ipc

        deadline = time.monotonic() + 2.0
        while True:
            try:
                emu = ipc.request(self.emu_sock, {"cmd": "status"})
            except TransportError as err:
                _log(f"cannot ask the emulator for the plant's voltages: {err}")
                return False
            volts = emu.get("applied_voltage_V") or []
            self.plant_at_end = {"state": emu.get("state"), "applied_voltage_V": volts}
            if volts and all(v == 0.0 for v in volts):
                _log(f"plant: firmware {emu.get('state')}, applied voltage 0 V on all {len(volts)} motors")
                return True
            if time.monotonic() > deadline:
                _log(f"ERROR: the plant still sees {volts} V (firmware {emu.get('state')})")
                return False
            time.sleep(0.1)

    def _on_fault(self, st: dict) -> int:
        self.reason = "fault"
        self.fault = {"faults": st.get("faults") or [], "mode": st.get("mode")}
        self.view.release()
        _log(f"FAULT: {fault_text(st)}")
        deadline = time.monotonic() + DUMP_WAIT
        while True:
            rec = (st.get("daemon") or {}).get("recorder") or {}
            if rec.get("last_dump") or time.monotonic() > deadline or not (self.daemon and self.daemon.alive()):
                break
            time.sleep(0.2)
            with contextlib.suppress(TransportError):
                st = self._status()
        self.last_status = st
        self.dump = rec.get("last_dump")
        if self.dump:
            _log(f"flight-recorder dump: {self.dump}")
            self.kept = self.tmp
        else:
            _log(f"no flight-recorder dump was written ({rec.get('last_error') or 'recorder: ' + json.dumps(rec)})")
        self._plant_at_zero()
        return EXIT_FAILED

    def _end_children(self) -> None:
        for name in ("foxglove", "daemon", "emulator"):  # clients first, the plant last
            child = self.children.get(name)
            if child is not None:
                was_alive = child.alive()
                code = child.end(END_TIMEOUT)
                self.exits[name] = describe_exit(code) + ("" if was_alive else " (before the demo ended it)")
        if self.children:
            _log("ended " + ", ".join(f"{n} (pid {c.pid}): {self.exits[n]}" for n, c in self.children.items()))

    def _clean_up(self) -> None:
        tmp = self.tmp
        if tmp is None:
            return
        if self.kept:
            # keep the evidence of a fault (the dump and the logs), nothing else
            for entry in Path(tmp).iterdir():
                if entry.name not in ("state", "daemon.log", "emulator.log", "foxglove.log"):
                    _remove(entry)
            _log(f"kept {tmp} (flight-recorder dump and logs): cpmctl recorder --state-dir {tmp}/state list; "
                 f"remove with rm -r {tmp}")
            return
        shutil.rmtree(tmp, ignore_errors=True)
        self.tmp_removed = not os.path.exists(tmp)
        _log(f"removed {tmp}" if self.tmp_removed else f"ERROR: could not remove {tmp}")

    def children_left(self) -> list[int]:
        return [c.pid for c in self.children.values() if pid_running(c.pid)]

    def summary(self, code: int) -> dict:
        st = self.last_status
        keep = ("mode", "faults", "path", "controller", "transversal_error_mm", "speed_mm_s", "speed_ref_mm_s",
                "loop", "firmware", "path_check_armed", "phase", "approach")
        return {
            "exit_code": code, "reason": self.reason, "signals": self.signals,
            "path": self.plan.path, "controller": self.plan.controller, "speed_mm_s": self.plan.speed * 1e3,
            "transport": self.plan.transport,
            "seconds_on_path": None if self.t_path is None else round(time.monotonic() - self.t_path, 3),
            "children": {n: {"pid": c.pid, "exit": self.exits.get(n)} for n, c in self.children.items()},
            "children_left": self.children_left(),
            "tmpdir": self.tmp, "tmpdir_removed": self.tmp_removed, "kept": self.kept,
            "fault": self.fault, "flight_dump": self.dump, "plant_at_end": self.plant_at_end,
            "foxglove": self.foxglove_url,
            "last_status": {k: st[k] for k in keep if k in st},
        }

    # --- helpers ---------------------------------------------------------------------------------
    def _spawn(self, name: str, argv: list[str], env: dict | None = None) -> Child:
        child = Child(f"the {name}", argv, f"{self.tmp}/{name}.log", env)
        self.children[name] = child
        _log(f"started the {name}, pid {child.pid}")
        return child

    def _request(self, req: dict) -> dict:
        from cpmctl import ipc

        try:
            return ipc.request(self.ctl_sock, req, timeout=5.0)
        except TransportError:
            if self.daemon is not None:
                self.daemon.check()  # a dead daemon is the real news
            raise

    def _status(self) -> dict:
        if self.notify is not None:
            drain(self.notify)
        for attempt in range(3):
            try:
                return self._request({"cmd": "status"})
            except TransportError:
                if attempt == 2:
                    raise
                time.sleep(0.2)
        raise AssertionError("unreachable")

    _progress_last = -1e9
    _progress_tty = False

    def _progress(self, elapsed: float, what: str | None = None) -> None:
        tty = sys.stderr.isatty()
        if not tty and 0.0 <= elapsed - self._progress_last < 5.0:
            return
        self._progress_last = elapsed
        if what is None:
            what = "waiting for the daemon to be ready"
            if self.daemon is not None and self.daemon.last_line():
                what += ": " + self.daemon.last_line()[-80:]
        text = f"demo: [{elapsed:3.0f} s] {what}"
        if tty:
            self._progress_tty = True
            sys.stderr.write("\r\x1b[2K" + text)
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def _progress_done(self) -> None:
        self._progress_last = -1e9
        if self._progress_tty:
            sys.stderr.write("\r\x1b[2K")
            sys.stderr.flush()


def _remove(entry: Path) -> None:
    with contextlib.suppress(OSError):
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def _status_ok(sock: str) -> bool:
    from cpmctl import ipc

    if not os.path.exists(sock):
        return False
    try:
        return bool(ipc.request(sock, {"cmd": "status"}).get("ok"))
    except TransportError:
        return False


def _serving(child: Child) -> str | None:
    """The address in the bridge's ``foxglove: serving ws://HOST:PORT`` line, once printed."""
    for ln in child.lines():
        m = SERVING.search(ln)
        if m:
            return m.group(1)
    return None
