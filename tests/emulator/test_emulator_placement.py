"""`cpmctl emulator --cpus / --nice / --fifo`: where the serving thread runs (docs/realtime.md)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading

import pytest

from cpmctl.cli import emulator_cmd


@pytest.mark.parametrize(("flag", "value", "text"), [
    ("--nice", "99", "must be an integer in [-20, 19], got 99"),
    ("--nice", "x", "must be an integer in [-20, 19], got 'x'"),
    ("--fifo", "0", "must be an integer in [1, 99], got 0"),
    ("--cpus", "1,x", "must be CPU numbers like '1', '2,3' or '0-3', or 'first' or 'last', got '1,x'"),
])
def test_a_bad_placement_argument_is_a_usage_error_naming_it(flag, value, text):
    r = subprocess.run([sys.executable, "-m", "cpmctl", "emulator", "--config", "config/emulator.yaml",
                        "--link", "/tmp/never-created.tty", flag, value], capture_output=True, text=True,
                       cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))), timeout=60)
    assert r.returncode == 2 and f"argument {flag}: {text}" in r.stderr and "Traceback" not in r.stderr


def test_placement_off_touches_nothing():
    args = argparse.Namespace(cpus="", nice=0, fifo=0)
    before = (os.sched_getaffinity(0), os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))
    assert emulator_cmd._place_loop_thread(args) == ""
    assert (os.sched_getaffinity(0), os.getpriority(os.PRIO_PROCESS, threading.get_native_id())) == before


def test_the_default_placement_pins_the_serving_thread_and_raises_its_priority_in_a_thread_of_its_own():
    # run in a throwaway thread: affinity and nice are per thread on Linux
    seen = {}

    def serving():
        args = argparse.Namespace(cpus=emulator_cmd.DEFAULT_CPUS, nice=emulator_cmd.DEFAULT_NICE, fifo=0)
        seen["note"] = emulator_cmd._place_loop_thread(args)
        seen["cpus"] = os.sched_getaffinity(0)
        seen["nice"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    allowed = sorted(os.sched_getaffinity(0))
    t = threading.Thread(target=serving)
    try:
        t.start()
        t.join()
        assert seen["cpus"] == {allowed[0]} and f"affinity [{allowed[0]}]" in seen["note"]
        if os.geteuid() == 0:  # lowering a nice level needs the privilege
            assert seen["nice"] == emulator_cmd.DEFAULT_NICE and "nice -10" in seen["note"]
        # the process's other threads (here: the test's own) follow it to its CPU: a thread that
        # shares its GIL is never stuck behind the daemon's busy-wait on another CPU
        assert os.sched_getaffinity(0) == {allowed[0]} and "other thread(s) with it" in seen["note"]
    finally:
        os.sched_setaffinity(0, allowed)
