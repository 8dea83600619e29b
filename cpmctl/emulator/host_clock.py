"""The emulated firmware's clock: the host's monotonic clock minus the time the emulator process
could not run (its unscheduled gaps). Pure logic; times are passed in. docs/emulator-time.md
explains the design; in short:

The firmware this emulator stands for runs on its own microcontroller, which never stalls with
the host. The emulator is a process on the host: when the host (a VM's hypervisor, the OS
scheduler, SIGSTOP) stops it, the emulated MCU cannot run either. Rather than pretend it ran
(and trip its watchdog, or jump the plant, for a stall the real MCU never has), emulated time
stands still while the process was stopped, like a paused simulator:

* The device loop calls the device at least every ``LOOP_PERIOD`` (the serving loop waits at most
  one control period). A call that comes more than ``GAP_MIN`` after the previous one means the
  process did not run: the excess over ``LOOP_PERIOD`` is a gap, removed from the firmware's
  clock (watchdog, periodic STATUS) and so from the plant's time (which follows that clock).
* VOLTAGE_CMDs found queued after a gap were sent while the MCU "could not run": each of them
  puts one control period back (up to the gap's length) so the queue is answered one plant
  period per command, as the MCU would have, and each feeds the watchdog in its turn.

So, with a 50 ms watchdog: both processes stopped together (a VM stall): a gap, nothing queued,
no emulated time passed, no trip. The emulator alone stopped: a gap, the commands sent meanwhile
are queued and paced, no trip. The controller alone stopped: the emulator kept running, no gap,
no command: the watchdog trips at 50 ms, as on the robot.
"""

from __future__ import annotations

from collections import deque

LOOP_PERIOD = 0.001  # s: the serving loop's longest planned absence (its wait is at most 1 ms)
# s: a call this much later than the previous one is a gap of the process. Well above the loop's
# own wait and work and ordinary scheduling jitter (which the real-time catch-up handles), and
# well below the 50 ms watchdog, so any absence that could trip it is seen.
GAP_MIN = 0.005
# The gaps of at least RECENT_MIN are also kept with the host time they ended at (the last
# RECENT_KEPT of them), so a controller's fault can be matched with a time the emulator itself did
# not run: both processes read the same CLOCK_MONOTONIC (the soak does this, cpmctl/bench/soak.py).
RECENT_MIN = 0.010
RECENT_KEPT = 64


class HostGapClock:
    """``now(wall)`` -> firmware time; ``observe(wall)`` at every call of the device loop, then
    ``credit(n)`` for a batch of n queued VOLTAGE_CMDs."""

    def __init__(self, period: float, detect: bool = True, gap_min: float = GAP_MIN):
        self.period = period
        self.detect = detect  # off: firmware time is the wall clock (in-process, fake-clock users)
        self.gap_min = gap_min
        self.removed = 0.0  # s taken out of the wall clock so far (gaps minus credited periods)
        self.count = 0
        self.longest = 0.0
        self.total = 0.0  # s of gaps seen (before credits)
        self.credited_periods = 0
        self.last_gap_at: float | None = None  # firmware time of the last gap
        self._last_wall: float | None = None
        self.recent: deque[tuple[float, float]] = deque(maxlen=RECENT_KEPT)  # (host time at its end, gap) [s]
        self._credit_left = 0  # periods the current gap may still give back to queued commands

    def now(self, wall: float) -> float:
        """Firmware time for the host clock reading ``wall``."""
        return wall - self.removed

    def observe(self, wall: float) -> float:
        """A call of the device loop at ``wall``. Returns the gap found [s] (0.0 if none). Call it
        before :meth:`now` for this call."""
        gap = 0.0
        last, self._last_wall = self._last_wall, wall
        if self.detect and last is not None and wall - last > self.gap_min:
            gap = wall - last - LOOP_PERIOD
            self.removed += gap
            self.count += 1
            self.total += gap
            self.longest = max(self.longest, gap)
            self.last_gap_at = self.now(wall)
            if gap >= RECENT_MIN:
                self.recent.append((wall, gap))
            self._credit_left = int(gap / self.period + 1e-9)
        return gap

    def credit(self, queued_commands: int) -> int:
        """``queued_commands`` VOLTAGE_CMDs were read together: give back one period for each, within
        what the last gap took (a batch of one ends the backlog). Returns the periods given back."""
        if queued_commands <= 0:
            return 0
        c = min(queued_commands, self._credit_left)
        self._credit_left = self._credit_left - c if queued_commands > 1 else 0
        self.removed -= c * self.period
        self.credited_periods += c
        return c

    def status(self) -> dict:
        return {"detect": self.detect, "count": self.count, "longest_s": self.longest, "total_s": self.total,
                "removed_s": self.removed, "credited_periods": self.credited_periods,
                "last_at_s": self.last_gap_at, "min_gap_s": self.gap_min,
                # [host monotonic time at its end s, length s] of the last gaps >= RECENT_MIN
                "recent": [[round(end, 6), round(gap, 6)] for end, gap in self.recent]}
