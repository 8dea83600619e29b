"""The loop's gate and injected spin (docs/realtime.md, "The GIL"), on a simulated clock: the
gate is open (set) from the end of each cycle until quiet_us before the next deadline and
closed during the cycle; the injected spin is what waits; the daemon's GIL-free spin keeps
time.monotonic_ns's clock and lets another Python thread run while it spins."""

from __future__ import annotations

import sys
import threading
import time

import pytest
from test_runtime_loop import FakeClock

from cpmctl.errors import ConfigError
from cpmctl.runtime.loop import FixedRateLoop
from cpmctl.runtime.spin import gil_free_spin

T = 1_000_000  # ns


class RecordingGate(threading.Event):
    def __init__(self, clock):
        super().__init__()
        self.clock = clock
        self.events: list[tuple[str, int]] = []

    def set(self):
        self.events.append(("set", self.clock.t))
        super().set()

    def clear(self):
        self.events.append(("clear", self.clock.t))
        super().clear()


def test_the_gate_is_closed_quiet_us_before_each_deadline_and_through_the_cycle():
    clock = FakeClock()
    gate = RecordingGate(clock)
    loop = FixedRateLoop(1000.0, spin_us=950.0, clock=clock, sleep=clock.sleep, gate=gate, gate_guard_us=300.0)
    seen = []

    def body(tm):
        seen.append((gate.is_set(), tm.deadline_ns))
        clock.t += 100_000
        return tm.cycle < 9

    loop.run(body, start_ns=clock.t)
    assert [s for s, _ in seen] == [False] * 10  # closed during every cycle
    clears = [t for e, t in gate.events if e == "clear"]
    sets = [t for e, t in gate.events if e == "set"]
    assert len(clears) == 10 and len(sets) == 10
    for (_, deadline), closed in zip(seen, clears, strict=True):
        assert deadline - 300_000 <= closed <= deadline - 299_000  # quiet_us before the deadline
    for (_, deadline), opened in zip(seen, sets, strict=True):
        assert deadline + 100_000 <= opened <= deadline + 101_000  # when the cycle's work ended


def test_the_injected_spin_does_the_waiting():
    clock = FakeClock()
    calls = []

    def spin(deadline_ns):
        calls.append(deadline_ns)
        clock.t = max(clock.t, deadline_ns)
        return clock.t

    loop = FixedRateLoop(1000.0, spin_us=950.0, clock=clock, sleep=clock.sleep, spin=spin)
    loop.run(lambda tm: tm.cycle < 4, start_ns=clock.t)
    assert len(calls) == 5 and all(b - a == T for a, b in zip(calls, calls[1:], strict=False))
    assert loop.stats.spinning[0].max_us < 1.0  # each cycle woke on its deadline


def test_quiet_us_must_be_shorter_than_the_period():
    from cpmctl.config.runtime import LoopConfig
    from cpmctl.config.schema import build

    with pytest.raises(ConfigError, match="quiet_us"):
        build(LoopConfig, {"rate_hz": 1000.0, "quiet_us": 1000.0}, "controller.yaml")


def test_the_gil_free_spin_keeps_the_monotonic_clock_and_lets_another_thread_run():
    spin = gil_free_spin()
    if spin is None:
        pytest.skip("no GIL-free spin on this platform (numba or clock_gettime missing)")
    deadline = time.monotonic_ns() + 2_000_000
    now = spin(deadline)
    after = time.monotonic_ns()
    assert deadline <= now <= after  # the same clock as the loop's deadlines
    # While this thread spins 200 ms in compiled code, another Python thread keeps running. With a
    # switch interval of 0.5 s, a spin that held the GIL would stop it for the whole 200 ms: the
    # largest gap between its steps inside the window would be ~200 ms, not a scheduling blip.
    # (The interval is also how long this thread then waits for the GIL back from the busy other
    # thread, twice: 10 s made this test take 20 s.)
    progress = []
    stop = threading.Event()

    def other():
        while not stop.is_set():
            progress.append(time.monotonic_ns())

    t = threading.Thread(target=other)
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.5)
    try:
        t.start()
        while not progress:
            time.sleep(0.001)
        start = time.monotonic_ns()
        end = spin(start + 200_000_000)
    finally:
        stop.set()
        t.join()
        sys.setswitchinterval(old)
    inside = [p for p in progress if start <= p <= end]
    steps = [start, *inside, end]
    largest_gap = max(b - a for a, b in zip(steps, steps[1:], strict=False))
    assert len(inside) > 1000 and largest_gap < 100_000_000, (len(inside), largest_gap)
