"""A busy-wait that does not hold the GIL: the loop thread spins in compiled code, so the
daemon's other thread (the control socket) runs at full speed between cycles instead of
trading the GIL with the spinning loop every switch interval (docs/realtime.md, "The GIL").

The spin of :func:`gil_free_spin` reads CLOCK_MONOTONIC, the clock of ``time.monotonic_ns`` and of the loop's
deadlines, through libc's ``clock_gettime``. That is the vDSO, so there is no system call. The
reading happens in a numba function compiled with ``nogil=True``. It is compiled when first
asked for, not cached (numba cannot cache a function that calls through a ctypes pointer) and
takes well under a second.

Where numba or libc's clock_gettime is missing, :func:`gil_free_spin` returns None and the loop
spins in Python, as before.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import sys
import time
from collections.abc import Callable

import numpy as np

log = logging.getLogger("cpmctl.spin")

CLOCK_MONOTONIC = 1  # <linux/time.h>


def gil_free_spin() -> Callable[[int], int] | None:
    """``spin(deadline_ns) -> now_ns`` that busy-waits without the GIL, or None if unavailable."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import numba as nb

        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        clock_gettime = libc.clock_gettime
        clock_gettime.argtypes = [ctypes.c_int, ctypes.c_void_p]
        clock_gettime.restype = ctypes.c_int
        if ctypes.sizeof(ctypes.c_long) != 8:  # struct timespec as two int64 below
            return None

        @nb.njit(nogil=True, cache=False)
        def spin_k(deadline_ns, ts):
            ptr = ts.ctypes.data
            while True:
                clock_gettime(CLOCK_MONOTONIC, ptr)
                now = ts[0] * 1_000_000_000 + ts[1]
                if now >= deadline_ns:
                    return now

        buf = np.zeros(2, dtype=np.int64)  # struct timespec {tv_sec, tv_nsec}
        spin_k(0, buf)  # compile now, not inside the first cycle
        probe = spin_k(0, buf)
        ref = time.monotonic_ns()
        if abs(ref - probe) > 50_000_000:  # not the clock of time.monotonic_ns: do not use it
            log.warning("GIL-free spin disabled: its clock differs from time.monotonic_ns by %d ns", ref - probe)
            return None
    except Exception as err:  # noqa: BLE001 - any failure means: spin in Python
        log.warning("GIL-free spin unavailable (%s); the loop spins in Python", err)
        return None

    def spin(deadline_ns: int) -> int:
        return int(spin_k(deadline_ns, buf))

    return spin
