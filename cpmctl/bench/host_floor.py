"""What this machine lets any 1 kHz loop do, measured beside the daemon's real-time run.

Two measurements in the bench's own process, no I/O and no daemon:

* the loop alone: :class:`~cpmctl.runtime.loop.FixedRateLoop` with an empty body, at the
  daemon's rate and ``spin_us``: its ``period_error_us_p99`` and missed cycles are the floor
  under the daemon's (whatever the cycle costs comes on top);
* CPU availability: a tight loop reading ``perf_counter_ns`` (monotonic). A gap between two readings longer
  than ``GAP_US`` is time this process did not run (the OS or, on a VM, the hypervisor took the
  CPU). Their rate and the longest one say how often, and for how long, a loop on this machine
  is stopped no matter how it waits. (The C equivalent sees the same on this project's VMs.)
"""

from __future__ import annotations

import time

GAP_US = 100.0  # a gap longer than this is the loop's budget for lateness (the period-error goal)


def measure_host_floor(seconds: float, rate_hz: float, spin_us: float) -> dict:
    """``seconds`` of the empty loop, then ``seconds`` of the clock-reading spin."""
    from cpmctl.runtime.loop import FixedRateLoop

    loop = FixedRateLoop(rate_hz, spin_us)
    cycles = max(1, int(round(seconds * rate_hz)))

    def empty(tm) -> bool:
        return tm.cycle + 1 < cycles

    loop.run(empty)
    st = loop.stats.status()

    clock = time.perf_counter_ns
    limit_ns = int(GAP_US * 1e3)
    end = clock() + int(seconds * 1e9)
    last = clock()
    gaps = 0
    lost_ns = 0
    longest = 0
    while last < end:
        now = clock()
        gap = now - last
        if gap > limit_ns:
            gaps += 1
            lost_ns += gap
            if gap > longest:
                longest = gap
        last = now
    return {
        "floor_period_error_us_p99": float(st["period_error_us_p99"]),
        "floor_missed_cycles": int(st["missed_cycles"]),
        "floor_spin_us": float(spin_us),
        "host_gaps_over_100us_per_s": round(gaps / seconds, 1),
        "host_gap_max_us": round(longest / 1e3, 1),
        "host_time_lost_fraction": round(lost_ns / (seconds * 1e9), 4),
        "host_floor_seconds": float(seconds),
    }
