"""The fixed-rate loop's deadline arithmetic on a simulated clock: absolute deadlines (no drift),
sleep-then-spin, skip-ahead on overrun with the missed cycles counted, consecutive-miss count."""

from __future__ import annotations

from cpmctl.runtime.loop import FixedRateLoop

T = 1_000_000  # 1 ms in ns


class FakeClock:
    """Monotonic ns clock: every read advances 100 ns (so a spin terminates); sleep adds a
    configurable overshoot, like a kernel's timer slack."""

    def __init__(self, start: int = 10**12):
        self.t = start
        self.overshoot = 60_000
        self.sleeps: list[int] = []
        self.extra_sleep: dict[int, int] = {}  # sleep number -> additional delay

    def __call__(self) -> int:
        self.t += 100
        return self.t

    def sleep(self, seconds: float) -> None:
        n = len(self.sleeps)
        d = int(seconds * 1e9)
        self.sleeps.append(d)
        self.t += d + self.overshoot + self.extra_sleep.get(n, 0)


def make(clock, spin_us=200.0):
    return FixedRateLoop(1000.0, spin_us=spin_us, clock=clock, sleep=clock.sleep)


def test_deadlines_are_absolute_and_wakeups_land_on_them():
    clock = FakeClock()
    loop = make(clock)
    start = clock.t
    wakes, deadlines = [], []

    def body(tm):
        wakes.append(tm.wake_ns)
        deadlines.append(tm.deadline_ns)
        clock.t += 300_000  # 0.3 ms of work
        return tm.cycle < 999

    loop.run(body, start_ns=start)
    assert len(deadlines) == 1000
    assert deadlines == [start + (k + 1) * T for k in range(1000)]  # no drift, ever
    # the spin absorbs the sleep overshoot: every wake-up within a few clock reads of its deadline
    assert max(w - d for w, d in zip(wakes, deadlines, strict=True)) < 1_000
    # it slept until 200 us before each deadline: requested sleep = remaining - spin
    assert all(abs(s - (T - 300_000 - 200_000)) < 2_000 for s in clock.sleeps[1:])
    assert loop.timing.missed == 0 and loop.stats.missed_cycles == 0
    assert loop.stats.cycles == 1000


def test_an_overrun_skips_to_the_next_future_deadline_and_counts_the_misses():
    clock = FakeClock()
    loop = make(clock)
    start = clock.t
    seen = []

    def body(tm):
        seen.append((tm.deadline_ns, tm.late_cycles))
        if tm.cycle == 5:
            clock.t += int(2.5 * T)  # runs through 2 later deadlines
        return tm.cycle < 9

    loop.run(body, start_ns=start)
    deadlines = [d for d, _ in seen]
    # cycles 0..5 on deadlines 1..6; deadlines 7 and 8 are skipped; cycle 6 serves deadline 9
    assert deadlines[:6] == [start + k * T for k in range(1, 7)]
    assert deadlines[6] == start + 9 * T
    assert [m for _, m in seen][6] == 1  # the next cycle sees one late cycle (two periods, counted once)
    assert [m for _, m in seen][7] == 0  # an on-time cycle resets the count
    assert loop.timing.missed == 2
    assert loop.stats.missed_cycles == 2 and loop.stats.overruns == 1


def test_late_cycles_accumulate_over_successive_overruns():
    clock = FakeClock()
    loop = make(clock)
    seen = []

    def body(tm):
        seen.append(tm.late_cycles)
        if 3 <= tm.cycle <= 5:
            clock.t += int(1.5 * T)  # each overruns one deadline
        return tm.cycle < 8

    loop.run(body, start_ns=clock.t)
    assert seen[4:7] == [1, 2, 3]
    assert seen[7] == 0
    assert loop.timing.missed == 3


def test_a_late_wakeup_serves_the_latest_deadline():
    clock = FakeClock()
    loop = make(clock)
    start = clock.t
    clock.extra_sleep[3] = int(3.2 * T)  # the 4th sleep oversleeps by 3.2 periods
    seen = []

    def body(tm):
        seen.append((tm.deadline_ns, tm.period_error_ns, tm.missed))
        return tm.cycle < 6

    loop.run(body, start_ns=start)
    d, err, misses = seen[3]
    assert d == start + 7 * T  # deadlines 4, 5, 6 missed
    assert 0 <= err < T  # measured against the deadline it serves
    assert misses == 3
    assert loop.stats.missed_cycles == 3


def test_stop_ends_the_loop_after_the_current_cycle():
    clock = FakeClock()
    loop = make(clock)
    count = []

    def body(tm):
        count.append(1)
        if tm.cycle == 2:
            loop.stop()
        return True

    loop.run(body, start_ns=clock.t)
    assert len(count) == 3


def test_no_sleep_when_the_remaining_time_is_inside_the_spin_window():
    clock = FakeClock()
    loop = make(clock, spin_us=900.0)

    def body(tm):
        clock.t += 200_000  # 0.2 ms of work leaves 0.8 ms < 0.9 ms spin window
        return tm.cycle < 4

    loop.run(body, start_ns=clock.t)
    assert len(clock.sleeps) == 1  # only before the first cycle (1 ms > 0.9 ms)
