"""Opt-in real-time set-up for the loop thread: SCHED_FIFO or a nice level, CPU affinity, mlockall.

Nothing here runs unless asked for (config ``loop.realtime``): a spinning SCHED_FIFO thread can
starve a small development machine, and the tests never enable it. Each request that the
kernel refuses becomes a clear warning (returned in the report and logged), not an error: the
daemon still runs, only with worse timing.

* SCHED_FIFO and affinity apply to the CALLING THREAD (Linux schedules threads): call
  :func:`apply` from the loop thread itself, after start-up (JIT compilation, telemetry writer)
  so that no helper thread or process inherits them.
* mlockall(MCL_CURRENT | MCL_FUTURE) applies to the whole process; with MCL_FUTURE every later
  allocation is locked too, so LimitMEMLOCK must be large (the unit sets infinity).

Unprivileged processes need RLIMIT_RTPRIO >= priority (systemd: LimitRTPRIO=) for SCHED_FIFO,
and RLIMIT_MEMLOCK (LimitMEMLOCK=) for mlockall; root or CAP_SYS_NICE / CAP_IPC_LOCK bypass them.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import gc
import logging
import os
import platform
import resource
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field

from cpmctl.config.cpus import parse_cpus as _parse_cpus
from cpmctl.errors import ConfigError

log = logging.getLogger("cpmctl.rtsched")

FIFO_PRIORITY_MIN, FIFO_PRIORITY_MAX = 1, 99
NICE_MIN, NICE_MAX = -20, 19
THROTTLE_MARGIN = 0.10  # the loop's own work comes on top of its busy-wait share

# mlockall flags from <sys/mman.h>: 1, 2 on x86, arm, riscv; other values on powerpc, sparc, alpha.
_MCL = {"ppc": (0x2000, 0x4000), "sparc": (0x2000, 0x4000), "alpha": (0x2000, 0x4000)}


def _mcl_flags() -> int:
    machine = platform.machine().lower()
    for prefix, (cur, fut) in _MCL.items():
        if machine.startswith(prefix):
            return cur | fut
    return 1 | 2  # MCL_CURRENT | MCL_FUTURE


@dataclass
class RealtimeReport:
    """What :func:`apply` did: ``applied`` settings and ``warnings`` for those refused."""

    applied: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.warnings

    def as_dict(self) -> dict:
        return {"applied": list(self.applied), "warnings": list(self.warnings)}


class _Syscalls:
    """The kernel calls, behind one seam so tests can stand in for a refusing kernel."""

    def set_fifo(self, priority: int) -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))

    def set_nice(self, nice: int) -> None:
        # Linux keeps a nice value per thread: PRIO_PROCESS with the thread's id sets this thread's
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)

    def set_affinity(self, cpus: set[int], tid: int = 0) -> None:
        os.sched_setaffinity(tid, cpus)

    def allowed_cpus(self) -> set[int]:
        return set(os.sched_getaffinity(0))

    def mlockall(self) -> None:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.mlockall(ctypes.c_int(_mcl_flags())) != 0:
            err = ctypes.get_errno()
            raise OSError(err, os.strerror(err))

    def rlimit(self, which: int) -> tuple[int, int]:
        return resource.getrlimit(which)

    def rt_throttle(self) -> tuple[int, int] | None:
        """(sched_rt_runtime_us, sched_rt_period_us), or None if unthrottled (-1) or unknown."""
        try:
            with open("/proc/sys/kernel/sched_rt_runtime_us") as a, open("/proc/sys/kernel/sched_rt_period_us") as b:
                runtime, period = int(a.read()), int(b.read())
        except (OSError, ValueError):
            return None
        return None if runtime < 0 or period <= 0 else (runtime, period)


def parse_cpus(cpus: str | Iterable[int] | None, *, source: str = "realtime", key: str = "cpus",
               allowed: Iterable[int] | None = None) -> set[int]:
    """'' / None / [] -> empty (leave affinity alone); '1', '2,3', '0-3', 'first', 'last', or ints ->
    a set of CPUs (:func:`cpmctl.config.cpus.parse_cpus`; the words resolve against ``allowed``,
    default the CPUs this process may use). Raises ConfigError naming ``source`` and ``key``."""
    try:
        return _parse_cpus(cpus, os.sched_getaffinity(0) if allowed is None else allowed)
    except ValueError as err:
        raise ConfigError(source, key, str(err)) from None


def apply(
    sched_fifo: bool = False,
    priority: int = 80,
    cpus: str | Iterable[int] | None = None,
    mlockall: bool = False,
    nice: int = 0,
    *,
    others: Iterable[int] = (),
    others_follow: bool = False,
    busy_fraction: float = 0.0,
    source: str = "realtime",
    key_prefix: str = "loop.realtime",
    _sys: _Syscalls | None = None,
) -> RealtimeReport:
    """Apply the requested real-time settings to the calling thread (and mlockall to the process).

    Arguments mirror config ``loop.realtime``: ``sched_fifo`` with ``priority`` (1..99), ``cpus``
    (see :func:`parse_cpus`; empty = unchanged), ``mlockall``, ``nice`` (-20..19, the thread's
    nice level under normal scheduling; ignored with SCHED_FIFO, which is above every nice level).
    ``others``: the native ids of the process's other threads (the socket thread): with ``cpus``
    they are moved to the remaining CPUs, so that the CPU of the loop is the loop's alone; with
    ``others_follow`` they are pinned to the loop's CPUs instead (``cpmctl emulator``: a thread of
    the process that holds the GIL on a CPU where another process's loop busy-waits at a higher
    priority waits there for its turn, and the GIL, with it, for tens of milliseconds; on its own
    process's CPU it runs as soon as the GIL's owner blocks, docs/realtime.md).
    ``busy_fraction``: the share of
    each period the loop busy-waits (loop.spin_us / period); a SCHED_FIFO thread that spins
    close to the kernel's real-time share (sched_rt_runtime_us / sched_rt_period_us) is stopped
    by the kernel for the rest of each period of that throttle, which is warned about. Invalid arguments raise
    :class:`~cpmctl.errors.ConfigError` naming ``source`` and the key; refusals by the kernel
    become warnings in the returned report (also logged). Nothing requested -> nothing done.
    """
    key = key_prefix
    if not isinstance(sched_fifo, bool) or not isinstance(mlockall, bool):
        raise ConfigError(source, key, "sched_fifo and mlockall must be true or false")
    if sched_fifo and (
        isinstance(priority, bool)
        or not isinstance(priority, int)
        or not FIFO_PRIORITY_MIN <= priority <= FIFO_PRIORITY_MAX
    ):
        raise ConfigError(
            source,
            f"{key}.priority",
            f"must be an integer in [{FIFO_PRIORITY_MIN}, {FIFO_PRIORITY_MAX}], got {priority!r}",
        )
    if isinstance(nice, bool) or not isinstance(nice, int) or not NICE_MIN <= nice <= NICE_MAX:
        raise ConfigError(source, f"{key}.nice", f"must be an integer in [{NICE_MIN}, {NICE_MAX}], got {nice!r}")
    sysc = _sys or _Syscalls()
    allowed = sysc.allowed_cpus() if cpus else set()
    cpu_set = parse_cpus(cpus, source=source, key=f"{key}.cpus", allowed=allowed) if cpus else set()
    report = RealtimeReport()

    if cpu_set:
        try:
            if not cpu_set <= allowed:
                missing = sorted(cpu_set - allowed)
                raise OSError(errno.EINVAL, f"CPU {missing} not available (this process may use {sorted(allowed)})")
            sysc.set_affinity(cpu_set)
            report.applied.append(f"affinity {sorted(cpu_set)}")
            target = cpu_set if others_follow else allowed - cpu_set  # empty on one CPU: left alone
            moved = [tid for tid in others if target and _moved(sysc, tid, target)]
            if moved:
                report.applied.append(f"{len(moved)} other thread(s) with it" if others_follow
                                      else f"{len(moved)} other thread(s) kept off it, on {sorted(target)}")
        except OSError as err:
            report.warnings.append(f"CPU affinity {sorted(cpu_set)} not applied: {err.strerror or err}")

    if nice and not sched_fifo:  # a SCHED_FIFO thread is above every nice level anyway
        try:
            sysc.set_nice(nice)
            report.applied.append(f"nice {nice}")
        except OSError as err:
            hint = ""
            if err.errno in (errno.EPERM, errno.EACCES):
                soft, _ = sysc.rlimit(resource.RLIMIT_NICE)
                hint = (f" (RLIMIT_NICE is {_lim(soft)}: set LimitNICE={nice} or lower in the unit,"
                        " or grant CAP_SYS_NICE)")
            report.warnings.append(f"nice {nice} not permitted: {err.strerror or err}{hint}; running at the "
                                   "default priority, expect larger period errors on a busy machine")

    if sched_fifo:
        try:
            sysc.set_fifo(priority)
            report.applied.append(f"SCHED_FIFO priority {priority}")
            throttle = sysc.rt_throttle()
            if throttle is not None and busy_fraction >= throttle[0] / throttle[1] - THROTTLE_MARGIN:
                runtime, period = throttle
                report.warnings.append(
                    f"SCHED_FIFO with a loop that busy-waits {busy_fraction:.0%} of each period: the kernel "
                    f"lets real-time threads run {runtime} of every {period} us "
                    f"(kernel.sched_rt_runtime_us), so it will stop the loop for about "
                    f"{(period - runtime) / 1e3:g} ms each {period / 1e6:g} s; lower loop.spin_us (e.g. 200) "
                    "or set kernel.sched_rt_runtime_us = -1 with the loop on an isolated CPU"
                )
        except OSError as err:
            hint = ""
            if err.errno == errno.EPERM:
                soft, _ = sysc.rlimit(resource.RLIMIT_RTPRIO)
                hint = (
                    f" (RLIMIT_RTPRIO is {_lim(soft)}: set LimitRTPRIO={priority} or more in the unit,"
                    " or grant CAP_SYS_NICE)"
                )
            report.warnings.append(
                f"SCHED_FIFO priority {priority} not permitted: {err.strerror or err}{hint};"
                " running with normal scheduling, expect larger period errors"
            )

    if mlockall:
        try:
            sysc.mlockall()
            report.applied.append("mlockall(MCL_CURRENT|MCL_FUTURE)")
        except OSError as err:
            hint = ""
            if err.errno in (errno.EPERM, errno.ENOMEM):
                soft, _ = sysc.rlimit(resource.RLIMIT_MEMLOCK)
                hint = (
                    f" (RLIMIT_MEMLOCK is {_lim(soft)}: set LimitMEMLOCK=infinity in the unit, or grant CAP_IPC_LOCK)"
                )
            report.warnings.append(f"mlockall not permitted: {err.strerror or err}{hint}; pages may be swapped out")

    for text in report.applied:
        log.info("real-time: %s", text)
    for text in report.warnings:
        log.warning("real-time: %s", text)
    return report


def freeze_heap() -> int:
    """Collect once, then move every object alive now out of the collector's reach
    (``gc.freeze``). Called once a real-time process has started up, before its loop: a full
    collection then scans only what was allocated since, instead of the whole start-up heap
    (numba's dispatchers, numpy, python-can: ~10^5 objects). Unfrozen, the emulator's occasional
    full collection took 109 ms (measured over slcan), a silence the daemon rightly judged as
    ENCODER_STALE. Returns the number of objects frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def other_threads() -> list[int]:
    """Native ids of this process's Python threads other than the calling one (``apply``'s ``others``)."""
    me = threading.get_native_id()
    return [t.native_id for t in threading.enumerate() if t.native_id not in (None, me)]


def other_tasks() -> list[int]:
    """Native ids of every thread of this process but the calling one, Python's or a library's
    (``/proc/self/task``; on a system without it, :func:`other_threads`)."""
    me = threading.get_native_id()
    try:
        return [int(t) for t in os.listdir("/proc/self/task") if int(t) != me]
    except OSError:
        return other_threads()


def _moved(sysc: _Syscalls, tid: int, cpus: set[int]) -> bool:
    try:
        sysc.set_affinity(cpus, tid)
    except OSError:  # the thread ended meanwhile: nothing to keep off
        return False
    return True


def _lim(v: int) -> str:
    return "unlimited" if v == resource.RLIM_INFINITY else str(v)


def current() -> dict:
    """The calling thread's scheduling as status facts: policy, priority, affinity, RT limits."""
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "other", os.SCHED_FIFO: "fifo", os.SCHED_RR: "rr"}
    for extra in ("SCHED_BATCH", "SCHED_IDLE"):
        if hasattr(os, extra):
            names[getattr(os, extra)] = extra[6:].lower()
    return {
        "policy": names.get(policy, str(policy)),
        "priority": os.sched_getparam(0).sched_priority,
        "cpus": sorted(os.sched_getaffinity(0)),
        "rlimit_rtprio": _lim(resource.getrlimit(resource.RLIMIT_RTPRIO)[0]),
        "rlimit_memlock": _lim(resource.getrlimit(resource.RLIMIT_MEMLOCK)[0]),
    }
