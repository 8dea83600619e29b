"""What this machine adds to any live cycle, whatever its code: the floor under ``exec_us``.

The daemon's cycle is compiled kernels, Python around them, and per cycle one write(2) of a frame to
the link and non-blocking read(2)s of it. This measures, in the bench's own process, the parts no
rewrite of the cycle could remove, each at the loop's rate, after the loop's own wait (the GIL-free
spin of :mod:`cpmctl.runtime.spin`, busy-waiting ``spin_us`` before each deadline), pinned to the
CPU the daemon's loop takes (``loop.realtime.cpus``):

* ``work``: a fixed compiled workload (``WORK_ITERATIONS`` of scalar arithmetic, no allocation, no
  I/O, the size of the in-process control cycle on the project's VMs, ~40 us). It does exactly
  the same work every cycle, so its p99 over its p50 is what the machine (caches after the wait,
  interrupts, a hypervisor taking the vCPU) makes of a cycle of that length;
* ``write``: one write(2) of a 20-byte frame to a pty whose other end another process drains, as
  the emulator drains the daemon's serial link;
* ``poll``: one non-blocking read(2) of that pty with nothing waiting (VMIN = 1, as
  :class:`~cpmctl.transport.serial_link.SerialLink` sets it): the poll that ends each cycle's read.

``cycle_floor_us_p99`` is the p99 of the three together, cycle by cycle: a cycle that does this much
cannot have a smaller ``exec_us_p99`` on this machine at this moment (docs/realtime.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import tty

import numpy as np

from cpmctl.transport.serial_link import set_one_byte_minimum

WORK_ITERATIONS = 4000  # ~40 us of the workload below on the project's 2-core VMs
FRAME = bytes(range(1, 21))  # 20 bytes: a serial-framed VOLTAGE_CMD is 16
# the other end: drain the pty master until it is closed (EIO when the slave side goes)
_READER = """
import os, sys
fd = int(sys.argv[1])
while True:
    try:
        if not os.read(fd, 4096):
            break
    except OSError:
        break
"""


def _workload():
    from numba import njit

    @njit(cache=False)
    def work(n):
        x = 0.0
        for i in range(n):
            x += np.sin(i * 1e-3)
        return x

    work(10)  # compile now, not in the first measured cycle
    return work


def _percentiles(samples_ns: np.ndarray) -> tuple[float, float]:
    us = samples_ns / 1e3
    return round(float(np.median(us)), 1), round(float(np.percentile(us, 99)), 1)


def measure_cycle_floor(seconds: float, rate_hz: float, spin_us: float, cpus: set[int] | None = None) -> dict:
    """``seconds`` of the fixed cycle at ``rate_hz``, waited for as the daemon's loop waits."""
    from cpmctl.runtime.loop import FixedRateLoop
    from cpmctl.runtime.spin import gil_free_spin

    work = _workload()
    n = max(1, int(round(seconds * rate_hz)))
    t = np.zeros((n, 3), dtype=np.int64)
    master, slave = os.openpty()
    reader = None
    before = os.sched_getaffinity(0)
    try:
        tty.setraw(slave)
        set_one_byte_minimum(slave)  # the tty as the serial link polls it
        os.set_blocking(slave, False)
        reader = subprocess.Popen([sys.executable, "-c", _READER, str(master)], pass_fds=(master,))
        os.close(master)
        master = -1
        if cpus:
            os.sched_setaffinity(0, cpus)
        clock = time.perf_counter_ns

        def body(tm) -> bool:
            k = tm.cycle
            t0 = clock()
            work(WORK_ITERATIONS)
            t1 = clock()
            os.write(slave, FRAME)
            t2 = clock()
            try:
                os.read(slave, 4096)
            except BlockingIOError:
                pass
            t3 = clock()
            row = t[k]
            row[0] = t1 - t0
            row[1] = t2 - t1
            row[2] = t3 - t2
            return k + 1 < n

        FixedRateLoop(rate_hz, spin_us, spin=gil_free_spin()).run(body)
    finally:
        os.sched_setaffinity(0, before)
        if master >= 0:
            os.close(master)
        os.close(slave)  # the reader sees EIO and ends
        if reader is not None:
            try:
                reader.wait(5.0)
            except subprocess.TimeoutExpired:
                reader.kill()
                reader.wait()
    work_p50, work_p99 = _percentiles(t[:, 0])
    write_p50, write_p99 = _percentiles(t[:, 1])
    poll_p50, poll_p99 = _percentiles(t[:, 2])
    total_p50, total_p99 = _percentiles(t.sum(axis=1))
    return {
        "cycle_floor_work_us_p50": work_p50,
        "cycle_floor_work_us_p99": work_p99,
        "cycle_floor_write_us_p50": write_p50,
        "cycle_floor_write_us_p99": write_p99,
        "cycle_floor_poll_us_p50": poll_p50,
        "cycle_floor_poll_us_p99": poll_p99,
        "cycle_floor_us_p50": total_p50,
        "cycle_floor_us_p99": total_p99,
        "cycle_floor_cycles": n,
        "cycle_floor_cpus": sorted(cpus) if cpus else sorted(before),
    }
