"""The README topology for the benchmarks: ``cpmctl emulator --clock realtime`` and ``cpmctl
daemon`` as two separate processes on a pty (serial protocol, or an slcan adapter), the daemon
started the way systemd starts it (READY=1 on a notify socket).

:class:`Topology` is a context manager: on entry both processes run and the daemon is READY;
on exit both get SIGTERM (the daemon's controlled stop), then SIGKILL if they hang.
:func:`cpu_seconds` reads a process's CPU time from ``/proc/PID/stat`` (utime + stime).
No control math here, and no timing logic beyond waiting for the processes to come up.
"""

from __future__ import annotations

import os
import socket
import statistics
from pathlib import Path

from cpmctl.bench.cycle import BenchUnavailable, _log
from cpmctl.cli.children import Child, ChildFailed, wait_notify_ready, wait_until
from cpmctl.transport.kinds import CROSS_PROCESS

_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
TRANSPORTS = CROSS_PROCESS  # the links a separate emulator process is reached over (transport/kinds.py)


def check_transport(transport: str, runs: int = 1) -> None:
    """ValueError unless ``transport`` is one of :data:`TRANSPORTS` and ``runs`` >= 1."""
    if transport not in TRANSPORTS:
        raise ValueError(f"transport must be serial or slcan, got {transport!r}")
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")


def median_of(values) -> float | None:
    """The median of the values that are not None (None if there are none): a figure over runs."""
    vals = [v for v in values if v is not None]
    return float(statistics.median(vals)) if vals else None


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time [s] of process ``pid`` so far, or None if it is gone.

    /proc/PID/stat fields 14 and 15 (utime, stime) in clock ticks; the command name (field 2)
    may hold spaces and parentheses, so the fields are counted after its closing ')'."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK  # fields[0] is field 3 (state)


class Topology:
    """Emulator + daemon processes under ``tmp`` (a fresh directory: pty, sockets, state, logs)."""

    def __init__(self, tmp: str, controller_config: str, emulator_config: str, transport: str = "serial", *,
                 emulator_fifo_priority: int | None = None, emulator_busy_poll: bool = False,
                 ready_timeout: float = 180.0, what: str = "realtime"):
        check_transport(transport)
        self.tmp = tmp
        self.what = what
        self.link = f"{tmp}/dev"
        self.emu_sock = f"{tmp}/emu.sock"
        self.ctl_sock = f"{tmp}/ctl.sock"
        self._args = (controller_config, emulator_config, transport, emulator_fifo_priority, emulator_busy_poll)
        self.ready_timeout = ready_timeout
        self.procs: list[_Proc] = []
        self.emulator: _Proc | None = None
        self.daemon: _Proc | None = None

    def __enter__(self) -> Topology:
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self) -> None:
        ctl_path, emu_path, transport, fifo, busy_poll = self._args
        tmp = self.tmp
        os.makedirs(tmp)
        link_args = ["--transport", "serial", "--port", self.link]
        if transport == "slcan":
            link_args = ["--transport", "can", "--can-interface", "slcan", "--can-channel", self.link]
        self.emulator = _Proc(["emulator", "--config", emu_path, "--transport", transport, "--link", self.link,
                               "--socket", self.emu_sock, "--clock", "realtime",
                               *(["--busy-poll"] if busy_poll else [])],
                              {}, f"{tmp}/emulator.log", "the emulator", self.what)
        self.procs.append(self.emulator)
        if fifo is not None:  # the emulator stands in for firmware: it must not be starved either
            _set_fifo(self.emulator.pid, fifo)
        self.emulator.wait_for(lambda: os.path.exists(self.link) and os.path.exists(self.emu_sock), 60.0)
        _log(f"emulator up on {transport}; starting the daemon")
        notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            notify.bind(f"{tmp}/notify")
            self.daemon = _Proc(["daemon", "--config", ctl_path, *link_args, "--socket", self.ctl_sock,
                                 "--state-dir", f"{tmp}/state"],
                                {"NOTIFY_SOCKET": f"{tmp}/notify"}, f"{tmp}/daemon.log", "the daemon",
                                self.what)
            self.procs.append(self.daemon)
            self.daemon.wait_ready(notify, self.ready_timeout)
        finally:
            notify.close()

    def close(self) -> None:
        for p in reversed(self.procs):
            p.terminate()
        self.procs.clear()


def _set_fifo(pid: int, priority: int) -> None:
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as err:
        _log(f"emulator left at normal scheduling: {err.strerror or err}")


class _Proc:
    """One ``cpmctl`` subcommand as a child process (:class:`cpmctl.cli.children.Child`: output
    in a log file, its own session, SIGTERM if the bench dies), its failures as BenchUnavailable."""

    def __init__(self, argv: list[str], env: dict, log_path: str, what: str, bench: str = "realtime"):
        """``argv``: after ``python -m cpmctl``; ``env``: added to ours, systemd's variables removed."""
        self.what = what
        self.bench = bench
        self.child = Child(what, argv, log_path, env)
        self.popen = self.child.popen

    @property
    def pid(self) -> int:
        return self.child.pid

    def _unavailable(self, fn, *args):
        try:
            return fn(*args)
        except ChildFailed as err:
            raise BenchUnavailable(f"{self.bench}: {err}") from None

    def check(self) -> None:
        self._unavailable(self.child.check)

    def terminate(self) -> None:
        self.child.end(15.0)

    def wait_for(self, ok, timeout: float) -> None:
        self._unavailable(wait_until, ok, self.child, timeout, "come up", lambda: False)

    def wait_ready(self, notify: socket.socket, timeout: float) -> None:
        """Play systemd: wait for READY=1 on the notify socket."""
        self._unavailable(wait_notify_ready, notify, self.child, timeout, lambda elapsed: None, lambda: False)
