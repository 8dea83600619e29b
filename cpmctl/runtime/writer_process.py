"""A writer PROCESS fed through a pipe: the one mechanism behind the telemetry
(:mod:`cpmctl.runtime.telemetry`) and the CAN bus log (:mod:`cpmctl.transport.can_log`).

Parent side: :func:`spawn_writer` makes the data pipe (its kernel buffer grown to the bound the
caller asks for) and a status pipe, starts ``python -c <entry>`` with both read/write ends passed,
waits for the child's one-line ``ok`` (or its error, raised as the caller's error class), and
returns the process and the write end (:class:`PipeFedWriter` keeps them for a writer class);
:func:`stop_writer` waits for it to finish (kills it past
``timeout``). Child side: :func:`report_status` answers the parent, :func:`read_available`
takes what is queued without blocking, :func:`become_background` drops real-time scheduling.

Pure OS plumbing (no formatting, no math); imports nothing from cpmctl, so both packages can
use it without an import cycle.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import subprocess
import sys
import time
from pathlib import Path


def spawn_writer(entry: str, args: list[str], pipe_bytes: int, error: type[Exception], what: str,
                 failed: str, timeout: float = 30.0) -> tuple[subprocess.Popen, int, int]:
    """Start ``python -c entry --fd R --status-fd S *args``; return (process, write fd, pipe bytes).

    ``entry`` is the Python source the child runs (``from m import writer_main; raise
    SystemExit(writer_main())``). Raises ``error(f"{what}: cannot start the writer process: ...")``
    if the process cannot start, ``error(f"{failed}: <its answer>")`` if it does not answer ``ok``
    within ``timeout``; the fds are closed and the child reaped then."""
    r, w = os.pipe()
    sr, sw = os.pipe()
    capacity = size_pipe(w, pipe_bytes)
    argv = [sys.executable, "-c", entry, "--fd", str(r), "--status-fd", str(sw), *args]
    try:
        proc = subprocess.Popen(argv, pass_fds=(r, sw), stdin=subprocess.DEVNULL, close_fds=True)
    except OSError as err:
        for fd in (r, w, sr, sw):
            os.close(fd)
        raise error(f"{what}: cannot start the writer process: {err.strerror or err}") from None
    os.close(r)
    os.close(sw)
    reply = read_status(sr, timeout)
    os.close(sr)
    if reply != "ok":
        os.close(w)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:  # it never answered: do not leave it behind
            proc.kill()
            proc.wait()
        raise error(f"{failed}: {reply or 'the writer process did not answer'}")
    return proc, w, capacity


def stop_writer(proc: subprocess.Popen, timeout: float = 30.0) -> int:
    """Wait for the writer (its pipe already closed) to finish its files; kill it past timeout."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


class PipeFedWriter:
    """The parent side held by a writer class: the process (``_proc``), the write end of its pipe
    (``_fd``, None when closed or never opened) and its ``exit_code`` once it has finished."""

    def __init__(self) -> None:
        self._fd: int | None = None
        self._proc: subprocess.Popen | None = None
        self.exit_code: int | None = None

    def _spawn(self, entry: str, args: list[str], pipe_bytes: int, error: type[Exception], what: str,
               failed: str, timeout: float) -> int:
        """:func:`spawn_writer`, keeping the process and the (blocking) write end; the pipe's bytes."""
        self._proc, self._fd, capacity = spawn_writer(entry, args, pipe_bytes, error, what, failed, timeout)
        return capacity

    def close(self, timeout: float = 30.0) -> int | None:
        """End of stream: the writer drains the pipe, completes its files and exits."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._proc is not None:
            self.exit_code = stop_writer(self._proc, timeout)
            self._proc = None
        return self.exit_code


def size_pipe(fd: int, nbytes: int) -> int:
    """Grow the pipe's buffer to nbytes (as far as /proc/sys/fs/pipe-max-size lets us)."""
    setsz = getattr(fcntl, "F_SETPIPE_SZ", 1031)
    getsz = getattr(fcntl, "F_GETPIPE_SZ", 1032)
    for size in (nbytes, _pipe_max()):
        with contextlib.suppress(OSError):
            fcntl.fcntl(fd, setsz, max(size, 4096))
            break
    try:
        return fcntl.fcntl(fd, getsz)
    except OSError:
        return 65536


def _pipe_max() -> int:
    try:
        return int(Path("/proc/sys/fs/pipe-max-size").read_text())
    except (OSError, ValueError):
        return 1 << 20


def read_status(fd: int, timeout: float) -> str:
    """The child's first line on the status pipe ('' if none within timeout)."""
    deadline = time.monotonic() + timeout
    data = b""
    while b"\n" not in data:
        left = deadline - time.monotonic()
        if left <= 0:
            break
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            break
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        data += chunk
    return data.decode(errors="replace").strip()


# --- the child side -------------------------------------------------------------------------
def report_status(status_fd: int, error: str | None = None) -> None:
    """Tell the parent we are ready (``error`` None) or why not; closes the status pipe."""
    msg = b"ok\n" if error is None else f"{error}\n".encode()
    try:
        os.write(status_fd, msg)
    finally:
        os.close(status_fd)


def read_available(fd: int, buf: bytearray) -> bool:
    """Append to ``buf`` everything queued on the non-blocking ``fd``; True at end of stream."""
    while True:
        try:
            chunk = os.read(fd, 1 << 16)
        except BlockingIOError:
            return False
        if not chunk:
            return True
        buf += chunk


def become_background() -> None:
    """Normal scheduling on every CPU at a lower priority, whatever the parent thread had."""
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    with contextlib.suppress(OSError):
        os.nice(10)
