"""The fixed-rate loop: absolute deadlines on the monotonic clock, hybrid sleep-then-spin wait.

Deadlines are D_k = t_0 + k T (integer nanoseconds, so they never drift). Before each cycle the
loop sleeps until ``spin`` before the deadline (the kernel's timer slack makes a plain sleep
late by tens of microseconds), then spins on the clock to the deadline itself.

The spin budget is the body's to choose, cycle by cycle: ``timing.spin_ns`` (initially the
loop's ``spin_us``) is read before each wait, so the body can set it for the next cycle (the
daemon spins while a mode drives the motors and only sleeps while nothing is commanded). The
loop knows nothing of modes: it books each cycle under ``stats.spinning`` when it was waited for
with the full ``spin_us`` budget and under ``stats.sleeping`` otherwise, besides the totals.

Overrun policy: a cycle that ends after the next deadline, or a wake-up later than a whole
period, skips ahead to the next deadline still in the future; the deadlines skipped are counted
as missed cycles (``timing.missed``). ``timing.late_cycles`` counts the consecutive cycles that missed a
deadline, each ONCE however many periods it skipped (one long host stall is one late cycle, not
N overruns); the controller FAULTs when ``late_cycles`` reaches ``loop.max_consecutive_misses``.

Each cycle's execution is measured twice: on ``clock`` (wall time, which includes any time the
thread was descheduled) and on ``cpu_clock`` (the thread's own CPU time, what the cycle costs
whatever else the machine runs).

The spin itself is injectable (``spin(deadline_ns) -> now_ns``): the daemon passes
:func:`cpmctl.runtime.spin.gil_free_spin`, which busy-waits without holding the GIL. With a
``gate`` (a ``threading.Event``) the loop also says when the process's other threads may use the
GIL: the gate is set after each cycle and cleared ``gate_guard_us`` before the next deadline, so
a socket thread that checks it before each piece of work (:class:`cpmctl.ipc.JsonLineServer`)
is out of the way when the cycle starts (docs/realtime.md, "The GIL").

Time is injectable (``clock``, ``sleep``, ``cpu_clock``, ``spin``) so the deadline arithmetic is
tested without a real clock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from cpmctl.runtime.stats import LoopStats


class LoopTiming:
    """What the loop knows about the cycle being run (updated in place, never reallocated)."""

    __slots__ = ("cycle", "deadline_ns", "wake_ns", "period_error_ns", "last_exec_ns",
                 "late_cycles", "missed", "spin_ns")

    def __init__(self, spin_ns: int = 0) -> None:
        self.cycle = 0  # cycles run so far (this one excluded)
        self.deadline_ns = 0  # the deadline this cycle serves
        self.wake_ns = 0  # when it woke up
        self.period_error_ns = 0  # wake - deadline, >= 0 except for a clock that steps back
        self.last_exec_ns = 0  # execution time of the previous cycle
        self.late_cycles = 0  # consecutive cycles that missed a deadline (each once)
        self.missed = 0  # missed cycles in total
        self.spin_ns = spin_ns  # spin budget of the NEXT wait [ns]; the body may change it


class FixedRateLoop:
    """Run ``body(timing) -> bool`` at ``rate_hz`` until it returns False or :meth:`stop` is called."""

    def __init__(
        self,
        rate_hz: float,
        spin_us: float = 200.0,
        stats: LoopStats | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
        cpu_clock: Callable[[], int] = time.thread_time_ns,
        spin: Callable[[int], int] | None = None,
        gate: threading.Event | None = None,
        gate_guard_us: float = 0.0,
    ):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.period_ns = int(round(1e9 / rate_hz))
        self.spin_ns = int(spin_us * 1e3)
        self.stats = stats if stats is not None else LoopStats(rate_hz)
        self.clock = clock
        self.sleep = sleep
        self.cpu_clock = cpu_clock
        self.spin = spin  # None: spin on ``clock`` in Python
        self.gate = gate
        self.gate_guard_ns = int(gate_guard_us * 1e3)
        self.timing = LoopTiming(self.spin_ns)
        self._running = False

    @property
    def period(self) -> float:
        """Period [s]."""
        return self.period_ns * 1e-9

    def stop(self) -> None:
        """Make :meth:`run` return after the current cycle (safe from a signal handler)."""
        self._running = False

    def wait_until(self, deadline_ns: int, spin_ns: int | None = None) -> int:
        """Sleep, then spin the last ``spin_ns`` (default: the loop's spin_us), until
        ``deadline_ns``; returns the wake-up time."""
        clock = self.clock
        spin = self.spin_ns if spin_ns is None else spin_ns
        remaining = deadline_ns - clock()
        if remaining > spin:
            self.sleep((remaining - spin) * 1e-9)
        gate = self.gate
        if gate is not None:  # the other threads' time ends gate_guard before the deadline
            self._spin_to(deadline_ns - self.gate_guard_ns)
            gate.clear()
        return self._spin_to(deadline_ns)

    def _spin_to(self, deadline_ns: int) -> int:
        if self.spin is not None:
            return self.spin(deadline_ns)
        clock = self.clock
        now = clock()
        while now < deadline_ns:
            now = clock()
        return now

    def run(self, body: Callable[[LoopTiming], bool], start_ns: int | None = None) -> None:
        """The loop. The first deadline is one period after ``start_ns`` (default: now)."""
        T = self.period_ns
        tm = self.timing
        stats = self.stats
        clock = self.clock
        cpu_clock = self.cpu_clock
        deadline = (clock() if start_ns is None else start_ns) + T
        self._running = True
        full_spin = self.spin_ns
        while self._running:
            spin = tm.spin_ns
            wake = self.wait_until(deadline, spin)
            late = wake - deadline
            was_late = late >= T
            if was_late:  # woke up after one or more later deadlines: serve the latest
                skipped = late // T
                deadline += skipped * T
                self._missed(skipped)
            tm.deadline_ns = deadline
            tm.wake_ns = wake
            tm.period_error_ns = wake - deadline
            cpu0 = cpu_clock()
            keep = body(tm)
            cpu_ns = cpu_clock() - cpu0
            end = clock()
            if self.gate is not None:
                self.gate.set()  # until gate_guard before the next deadline
            exec_ns = end - wake
            stats.add_cycle(tm.period_error_ns, exec_ns, spin >= full_spin, cpu_ns)
            tm.last_exec_ns = exec_ns
            tm.cycle += 1
            deadline += T
            if end >= deadline:  # overran the next deadline: skip to the next one in the future
                skipped = (end - deadline) // T + 1
                deadline += skipped * T
                self._missed(skipped)
                was_late = True
            tm.late_cycles = tm.late_cycles + 1 if was_late else 0
            if not keep:
                self._running = False

    def _missed(self, n: int) -> None:
        self.timing.missed += n
        self.stats.add_missed(n)
