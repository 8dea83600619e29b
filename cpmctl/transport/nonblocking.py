"""Writing to a non-blocking descriptor (a pty master, a serial port opened O_NONBLOCK): the one
write loop of the byte-stream transports. No framing."""

from __future__ import annotations

import os
import select
import time


def write_all(fd: int, data: bytes, timeout: float) -> int:
    """Write ``data`` to ``fd``, waiting up to ``timeout`` s (from the first short write) for room.
    Returns the number of bytes NOT written (0: all). A peer that stops reading fills the buffer
    (~20 KB for a pty on Linux); the write then gives up rather than block the caller's loop.
    OSError other than "would block" propagates."""
    view = memoryview(data)
    deadline = None
    while view:
        try:
            n = os.write(fd, view)
        except BlockingIOError:
            n = 0
        view = view[n:]
        if not view:
            break
        if deadline is None:
            deadline = time.monotonic() + timeout
        remaining = deadline - time.monotonic()
        if remaining <= 0.0 or not select.select([], [fd], [], remaining)[1]:
            break
    return len(view)
