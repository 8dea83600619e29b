"""Real-time set-up: the disabled path, refusals as warnings, argument validation. Never enables RT."""

from __future__ import annotations

import errno
import os
import resource

import pytest

from cpmctl.errors import ConfigError
from cpmctl.runtime import rtsched


class FakeKernel:
    """Stands in for the kernel calls; records them and refuses the ones named in ``refuse``."""

    def __init__(self, refuse=(), allowed=(0, 1), rtprio=0, memlock=65536, throttle=None):
        self.throttle = throttle
        self.refuse = set(refuse)
        self.allowed = set(allowed)
        self.calls = []
        self.limits = {resource.RLIMIT_RTPRIO: (rtprio, rtprio), resource.RLIMIT_MEMLOCK: (memlock, memlock),
                       resource.RLIMIT_NICE: (0, 0)}

    def _maybe_refuse(self, what, code=errno.EPERM):
        self.calls.append(what)
        if what[0] in self.refuse:
            raise OSError(code, os.strerror(code))

    def set_fifo(self, priority):
        self._maybe_refuse(("fifo", priority))

    def set_affinity(self, cpus, tid=0):
        self._maybe_refuse(("affinity", tuple(sorted(cpus))) if tid == 0 else ("affinity_of", tid, tuple(sorted(cpus))))

    def set_nice(self, nice):
        self._maybe_refuse(("nice", nice))

    def allowed_cpus(self):
        return set(self.allowed)

    def mlockall(self):
        self._maybe_refuse(("mlockall",), errno.ENOMEM)

    def rlimit(self, which):
        return self.limits[which]

    def rt_throttle(self):
        return self.throttle


def test_nothing_requested_does_nothing():
    k = FakeKernel()
    rep = rtsched.apply(_sys=k)
    assert k.calls == [] and rep.applied == [] and rep.warnings == [] and rep.ok


def test_granted_requests_are_reported_applied():
    k = FakeKernel()
    rep = rtsched.apply(sched_fifo=True, priority=70, cpus="1", mlockall=True, _sys=k)
    assert k.calls == [("affinity", (1,)), ("fifo", 70), ("mlockall",)]
    assert rep.ok and rep.applied == ["affinity [1]", "SCHED_FIFO priority 70", "mlockall(MCL_CURRENT|MCL_FUTURE)"]


def test_refusals_become_clear_warnings_naming_the_unit_limits(caplog):
    k = FakeKernel(refuse={"fifo", "mlockall"}, rtprio=0, memlock=8 << 20)
    with caplog.at_level("WARNING", logger="cpmctl.rtsched"):
        rep = rtsched.apply(sched_fifo=True, priority=80, mlockall=True, _sys=k)
    assert not rep.ok and rep.applied == []
    fifo, mlock = rep.warnings
    assert "SCHED_FIFO priority 80 not permitted" in fifo and "LimitRTPRIO=80" in fifo and "RLIMIT_RTPRIO is 0" in fifo
    assert "mlockall not permitted" in mlock and "LimitMEMLOCK=infinity" in mlock and str(8 << 20) in mlock
    assert [r.getMessage() for r in caplog.records] == [f"real-time: {w}" for w in rep.warnings]


@pytest.mark.parametrize(("busy", "throttle", "warned"), [
    (0.95, (950_000, 1_000_000), True),  # the shipped busy-wait under Linux's default RT throttle
    (0.20, (950_000, 1_000_000), False),  # a 200 us spin leaves the kernel's share alone
    (0.95, None, False),  # kernel.sched_rt_runtime_us = -1: no throttle
])
def test_a_busy_waiting_fifo_loop_under_the_rt_throttle_is_warned_about(busy, throttle, warned):
    """Measured here: SCHED_FIFO with spin_us 950 under the default throttle stopped the loop for
    ~50 ms each second (exec max 60 ms, LOOP_OVERRUN); the warning says so and what to change."""
    k = FakeKernel(throttle=throttle)
    rep = rtsched.apply(sched_fifo=True, priority=80, busy_fraction=busy, _sys=k)
    assert rep.applied == ["SCHED_FIFO priority 80"]
    if warned:
        (w,) = rep.warnings
        assert "busy-waits 95% of each period" in w and "950000 of every 1000000 us" in w
        assert "about 50 ms each 1 s" in w and "loop.spin_us" in w and "sched_rt_runtime_us = -1" in w
    else:
        assert rep.warnings == []


def test_affinity_to_a_cpu_we_may_not_use_is_a_warning():
    k = FakeKernel(allowed={0, 1})
    rep = rtsched.apply(cpus=[1, 5], _sys=k)
    assert k.calls == []  # never asked the kernel for an impossible set
    assert len(rep.warnings) == 1 and "CPU [5] not available" in rep.warnings[0]


@pytest.mark.parametrize(
    ("kwargs", "key", "text"),
    [
        ({"sched_fifo": True, "priority": 0}, "loop.realtime.priority", "[1, 99]"),
        ({"sched_fifo": True, "priority": 100}, "loop.realtime.priority", "got 100"),
        ({"sched_fifo": True, "priority": 50.5}, "loop.realtime.priority", "got 50.5"),
        ({"sched_fifo": True, "priority": True}, "loop.realtime.priority", "got True"),
        ({"cpus": "1,x"}, "loop.realtime.cpus", "got '1,x'"),
        ({"cpus": "3-1"}, "loop.realtime.cpus", "empty"),
        ({"cpus": [-1]}, "loop.realtime.cpus", "got -1"),
        ({"sched_fifo": "yes"}, "loop.realtime", "true or false"),
    ],
)
def test_invalid_arguments_name_the_key(kwargs, key, text):
    k = FakeKernel()
    with pytest.raises(ConfigError) as ei:
        rtsched.apply(source="controller.yaml", _sys=k, **kwargs)
    assert ei.value.file == "controller.yaml" and ei.value.key_path == key and text in str(ei.value)
    assert k.calls == []


@pytest.mark.parametrize(
    ("text", "cpus"), [("", set()), (None, set()), ("1", {1}), ("2,3", {2, 3}), ("0-2, 5", {0, 1, 2, 5}), ((1, 1), {1})]
)
def test_parse_cpus(text, cpus):
    assert rtsched.parse_cpus(text) == cpus


@pytest.mark.parametrize(("word", "allowed", "cpus"), [("first", {2, 5, 7}, {2}), ("last", {2, 5, 7}, {7}),
                                                        ("last", {0}, {0}), (" first ", {0, 1}, {0})])
def test_the_words_first_and_last_name_the_ends_of_the_usable_cpus(word, allowed, cpus):
    assert rtsched.parse_cpus(word, allowed=allowed) == cpus


def test_the_loop_cpu_is_its_own_the_other_threads_move_to_the_rest():
    k = FakeKernel(allowed=(0, 1, 2))
    report = rtsched.apply(cpus="last", others=[101, 102], _sys=k)
    assert k.calls == [("affinity", (2,)), ("affinity_of", 101, (0, 1)), ("affinity_of", 102, (0, 1))]
    assert report.ok and "2 other thread(s) kept off it, on [0, 1]" in report.applied


def test_the_emulators_other_threads_follow_its_loop_to_its_cpu():
    k = FakeKernel(allowed=(0, 1))
    report = rtsched.apply(cpus="first", others=[101, 102], others_follow=True, _sys=k)
    assert k.calls == [("affinity", (0,)), ("affinity_of", 101, (0,)), ("affinity_of", 102, (0,))]
    assert report.ok and "2 other thread(s) with it" in report.applied


def test_other_tasks_lists_every_thread_of_the_process_but_the_caller():
    import threading

    started, stop = threading.Event(), threading.Event()

    def worker():
        started.set()
        stop.wait(5.0)

    t = threading.Thread(target=worker)
    t.start()
    try:
        started.wait(5.0)
        tasks = rtsched.other_tasks()
        assert t.native_id in tasks and threading.get_native_id() not in tasks
    finally:
        stop.set()
        t.join()


def test_on_one_cpu_the_other_threads_stay_where_they_are():
    k = FakeKernel(allowed=(0,))
    report = rtsched.apply(cpus="last", others=[101], _sys=k)
    assert k.calls == [("affinity", (0,))] and report.ok


def test_nice_is_applied_to_the_thread_and_a_refusal_names_the_limit():
    k = FakeKernel()
    assert rtsched.apply(nice=-10, _sys=k).applied == ["nice -10"] and k.calls == [("nice", -10)]
    k = FakeKernel(refuse={"nice"})
    report = rtsched.apply(nice=-10, _sys=k)
    assert not report.ok and "LimitNICE=-10" in report.warnings[0] and "RLIMIT_NICE is 0" in report.warnings[0]


def test_nice_is_not_set_under_sched_fifo_which_is_above_every_nice_level():
    k = FakeKernel(rtprio=99)
    rtsched.apply(sched_fifo=True, priority=50, nice=-10, _sys=k)
    assert ("nice", -10) not in k.calls and ("fifo", 50) in k.calls


@pytest.mark.parametrize("nice", [-21, 20, 1.5, True])
def test_an_invalid_nice_names_the_key(nice):
    with pytest.raises(ConfigError) as ei:
        rtsched.apply(nice=nice, source="controller.yaml", _sys=FakeKernel())
    assert ei.value.key_path == "loop.realtime.nice"


def test_the_real_nice_call_sets_this_thread_only():
    import threading

    seen = {}
    mine = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    def worker():
        rtsched._Syscalls().set_nice(19)  # a nice level is absolute; raising it to 19 is always permitted
        seen["worker"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen["worker"] == 19
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == mine  # this thread's is unchanged


def test_freeze_heap_takes_the_start_up_heap_out_of_every_later_collection():
    """After freeze_heap, a full collection scans only what was allocated since: the objects alive
    at the freeze are in no generation (gc.get_objects() does not list them) and stay alive."""
    import gc

    class Node:
        pass

    keep = [Node() for _ in range(1000)]
    assert any(o is keep for o in gc.get_objects())
    try:
        n = rtsched.freeze_heap()
        assert n == gc.get_freeze_count() and n >= 1000
        assert not any(o is keep for o in gc.get_objects())  # out of the collector's reach
        later = [Node()]
        gc.collect()
        assert any(o is later for o in gc.get_objects()) and len(keep) == 1000
    finally:
        gc.unfreeze()
