"""Child processes of a CLI command (``cpmctl demo``): start, watch, end. Process I/O only.

Each :class:`Child` runs ``python -m cpmctl ...`` with stdout and stderr in a log file (a pipe
nobody reads would stall it), in its own session so that the terminal's Ctrl-C reaches the
parent only (the parent then stops the arm in order), and with the kernel's parent-death
signal set to SIGTERM (Linux ``PR_SET_PDEATHSIG``): if the parent itself is killed, the daemon
still gets SIGTERM and does its own controlled stop to 0 V, and nothing is left running.

:func:`wait_notify_ready` plays systemd's part for ``Type=notify``: it waits for ``READY=1`` on
a datagram socket the child was given as ``$NOTIFY_SOCKET``.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from cpmctl.errors import CpmError

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
SYSTEMD_VARS = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")


class ChildFailed(CpmError, RuntimeError):
    """A child process exited, or did not come up in time."""


def _child_setup(parent_pid: int) -> Callable[[], None]:
    prctl = None
    with contextlib.suppress(OSError, AttributeError):  # not Linux: no parent-death signal
        prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up before fork, called after

    def setup() -> None:  # runs in the child between fork and exec
        if prctl is not None:
            prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent_pid:  # the parent died before prctl took effect
            os._exit(1)

    return setup


def describe_exit(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"killed by {signal.Signals(-code).name}"
        return f"killed by signal {-code}"
    return f"exit status {code}"


class Child:
    """One ``cpmctl`` subcommand as a child process; ``what`` names it in messages."""

    def __init__(self, what: str, argv: list[str], log_path: str | os.PathLike, env: dict | None = None):
        self.what = what
        self.log_path = Path(log_path)
        full_env = {k: v for k, v in os.environ.items() if k not in SYSTEMD_VARS}
        full_env["PYTHONUNBUFFERED"] = "1"
        full_env.update(env or {})
        with open(self.log_path, "wb") as log:
            self.popen = subprocess.Popen(
                [sys.executable, "-m", "cpmctl", *argv], stdin=subprocess.DEVNULL, stdout=log,
                stderr=subprocess.STDOUT, env=full_env, start_new_session=True,
                preexec_fn=_child_setup(os.getpid()),
            )
        self.pid = self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def check(self) -> None:
        """Raise :class:`ChildFailed` if the child has exited."""
        code = self.popen.poll()
        if code is not None:
            raise ChildFailed(f"{self.what} (pid {self.pid}) exited unexpectedly: {describe_exit(code)}; "
                              f"its last output: {self.last_line() or '(none)'}")

    def lines(self) -> list[str]:
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return []
        return [ln for ln in text.splitlines() if ln.strip()]

    def last_line(self) -> str:
        lines = self.lines()
        return lines[-1].strip() if lines else ""

    def end(self, timeout: float) -> int:
        """SIGTERM, then SIGKILL after ``timeout`` s; the exit code (negative: the signal)."""
        p = self.popen
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                p.wait()
        return p.returncode


def pid_running(pid: int) -> bool:
    """True while a process with this pid exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def notify_socket(path: str) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    return sock


def drain(sock: socket.socket) -> list[str]:
    """Read every datagram waiting on ``sock`` without blocking (so a sender never finds it full)."""
    got = []
    sock.setblocking(False)
    try:
        while True:
            try:
                got.append(sock.recv(4096).decode(errors="replace"))
            except (BlockingIOError, InterruptedError):
                return got
    finally:
        sock.setblocking(True)


def wait_notify_ready(sock: socket.socket, child: Child, timeout: float,
                      progress: Callable[[float], None], should_stop: Callable[[], bool]) -> bool:
    """Wait for READY=1 from ``child``; ``progress(elapsed_s)`` is called about twice a second.
    Returns False if ``should_stop()`` became true first; raises ChildFailed if the child exits or
    is not ready within ``timeout`` s."""
    t0 = time.monotonic()
    sock.settimeout(0.5)
    while True:
        elapsed = time.monotonic() - t0
        if should_stop():
            return False
        child.check()
        if elapsed > timeout:
            raise ChildFailed(f"{child.what} (pid {child.pid}) was not ready within {timeout:g} s; "
                              f"its last output: {child.last_line() or '(none)'}")
        progress(elapsed)
        try:
            msg = sock.recv(4096).decode(errors="replace")
        except (TimeoutError, InterruptedError):
            continue
        if "READY=1" in msg.split("\n"):
            return True


def wait_until(pred: Callable[[], bool], child: Child, timeout: float, what: str,
               should_stop: Callable[[], bool]) -> bool:
    """Poll ``pred`` until true (True), ``should_stop()`` (False), the child exits or the timeout."""
    deadline = time.monotonic() + timeout
    while not pred():
        if should_stop():
            return False
        child.check()
        if time.monotonic() > deadline:
            raise ChildFailed(f"{child.what} (pid {child.pid}) did not {what} within {timeout:g} s; "
                              f"its last output: {child.last_line() or '(none)'}")
        time.sleep(0.1)
    return True
