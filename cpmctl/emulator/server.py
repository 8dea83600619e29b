"""Serving the emulated CPM to another process: the firmware's end of a serial or slcan pty, or a
python-can virtual bus channel, plus the JSON-lines status socket.

    serial   COBS + CRC frames on a new pty (PtyLink); the daemon opens SerialLink(PATH)
    slcan    an slcan USB-CAN adapter on a new pty (SlcanPtyAdapter); the daemon opens
             python-can's own slcan interface, CanLink("slcan", PATH)
    virtual  a python-can virtual bus channel named PATH (same process only)

For the ptys, PATH becomes a symlink to the pty's slave, like socat's ``pty,link=``; it is
removed on exit. An existing PATH is replaced only if it is a stale symlink (its target is gone).

One loop thread owns the device: it waits for frames until the next plant period (real time)
or timer check (lock-step), or with ``busy_poll`` polls without sleeping (a microcontroller
never sleeps; on a VM a sleeping process wakes hundreds of microseconds late), feeds them to
:class:`~cpmctl.emulator.device.EmulatedDevice`, and sends what comes out. The status socket
(its own thread, :mod:`cpmctl.ipc`) reads a status snapshot and schedules faults under the same
lock; it never feeds the watchdog.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time

from cpmctl.config.emulator import EmulatorConfig, FaultSpec
from cpmctl.config.schema import build
from cpmctl.emulator.choices import TRANSPORTS
from cpmctl.emulator.device import CLOCKS, LOCKSTEP, EmulatedDevice
from cpmctl.emulator.outlets import make_outlet
from cpmctl.errors import CommandError, ConfigError, TransportError
from cpmctl.ipc import JsonLineServer
from cpmctl.ipc_guard import Limits
from cpmctl.transport.kinds import KINDS

TIMER_PERIOD = 0.001  # s: lock-step timer checks (watchdog on the wall clock, periodic STATUS)
# The status socket's bounds under the lock-step clock. There the experiment runner reads the
# plant's truth through it once per control cycle, as fast as the simulation runs, and no
# real-time thread shares the process: a per-second request rate and a 2 % CPU share (the bounds
# that keep an operator's client from starving a real-time firmware loop) would only pace the
# simulation (they made a 2.5 s serial experiment take 60 s). The line-size and client bounds stay.
LOCKSTEP_LIMITS = Limits(client_rate=1e6, client_burst=1e6, cpu_share=1.0, cpu_burst=1.0)
MAX_FRAMES_PER_PASS = 256


def check_link_path(path: str) -> None:
    """Raise CommandError unless ``path`` may become our symlink (absent, or a stale symlink)."""
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise CommandError(f"--link {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise CommandError(f"--link {path}: directory {parent} is not writable")
    if os.path.islink(path):
        target = os.readlink(path)
        if os.path.exists(path):
            raise CommandError(f"--link {path}: exists and points to {target}, which exists (another "
                               "emulator?); refusing to replace it")
    elif os.path.exists(path):
        raise CommandError(f"--link {path}: exists and is not a symlink; refusing to replace it")


def make_symlink(target: str, path: str) -> None:
    """Point ``path`` at ``target`` atomically (replacing a stale symlink)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)
    os.symlink(target, tmp)
    os.replace(tmp, path)


class EmulatorServer:
    """``start()``, then ``serve(stop)`` in the thread that owns the device, then ``close()``."""

    def __init__(self, cfg: EmulatorConfig, transport: str, link: str, socket_path: str | None = None,
                 clock: str = LOCKSTEP, busy_poll: bool = False):
        if transport not in TRANSPORTS:
            raise CommandError(f"--transport must be one of {', '.join(TRANSPORTS)}, got {transport!r}")
        if clock not in CLOCKS:
            raise CommandError(f"--clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        self.cfg = cfg
        self.transport = transport
        self.link_path = link
        self.socket_path = socket_path
        self.busy_poll = busy_poll  # poll the link without sleeping (a firmware never sleeps)
        # the firmware clock leaves out the time this process could not run (host_clock.py)
        self.device = EmulatedDevice(cfg, clock, detect_host_gaps=True)
        self.lock = threading.Lock()
        self.counters = {"link_errors": 0, "tx_dropped": 0}
        self.last_link_error = ""
        self.slave_path: str | None = None
        self._link = None
        self._outlet = None
        self._ipc: JsonLineServer | None = None
        self._own_symlink = False

    # --- life cycle ------------------------------------------------------------------------------
    def start(self) -> EmulatorServer:
        kind = KINDS[self.transport]
        if kind.pty:
            check_link_path(self.link_path)
        try:
            # a pty kind makes a new pty (its path is linked below); a bus kind joins channel PATH
            self._link = kind.open_device(None if kind.pty else self.link_path)
            self._outlet = make_outlet(kind.medium, self._link)
            if kind.pty:
                self.slave_path = self._link.slave_path
                make_symlink(self.slave_path, self.link_path)
                self._own_symlink = True
            if self.socket_path:
                limits = LOCKSTEP_LIMITS if self.device.clock == LOCKSTEP else None
                self._ipc = JsonLineServer(self.socket_path, self.handle_request, limits=limits).start()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        with self.lock:
            self.device.power_off()  # the amplifiers go off with the process
        if self._ipc is not None:
            self._ipc.close()
            self._ipc = None
        if self._own_symlink:
            with contextlib.suppress(FileNotFoundError):
                if os.path.islink(self.link_path) and os.readlink(self.link_path) == self.slave_path:
                    os.unlink(self.link_path)
            self._own_symlink = False
        if self._link is not None:
            self._link.close()
            self._link = None

    def __enter__(self) -> EmulatorServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- the loop --------------------------------------------------------------------------------
    def serve(self, stop: threading.Event) -> None:
        """Run until ``stop`` is set."""
        dev = self.device
        busy = self.busy_poll
        while not stop.is_set():
            now = time.monotonic()
            wait = dev.next_deadline(now) - now if dev.clock != LOCKSTEP else TIMER_PERIOD
            frame = self._recv(0.0 if busy else max(0.0, min(wait, TIMER_PERIOD)))
            frames = []
            while frame is not None:
                frames.append(frame)
                if len(frames) >= MAX_FRAMES_PER_PASS:  # let the timers run; the rest waits in the link
                    break
                frame = self._recv(0.0)
            with self.lock:
                if frames:
                    self._send(dev.receive_batch(frames, time.monotonic()))
                self._send(dev.update(time.monotonic()))

    def _recv(self, timeout: float):
        try:
            return self._link.recv(timeout)
        except TransportError as err:
            self.counters["link_errors"] += 1
            self.last_link_error = str(err)
            return None

    def _send(self, items) -> None:
        if not items:
            return
        try:
            self._outlet.send(items)
        except TransportError as err:  # the host stopped reading (e.g. it was killed)
            self.counters["tx_dropped"] += 1
            self.last_link_error = str(err)

    # --- the status socket -----------------------------------------------------------------------
    def handle_request(self, req: dict) -> dict:
        cmd = req.get("cmd")
        if cmd == "status":
            with self.lock:
                st = self.device.status(time.monotonic())
            st["transport"] = {"kind": self.transport, "link": self.link_path, "device": self.slave_path,
                               "link_counters": self._link.counters if self._link else {}, **self.counters,
                               "last_error": self.last_link_error}
            st["scenario"] = self.cfg.source
            return st
        if cmd == "inject":
            spec = fault_from_request(req)
            with self.lock:
                return {"injection": self.device.inject(spec)}
        if cmd == "clear_injections":
            with self.lock:
                self._send(self.device.clear_injections())
            return {}
        raise CommandError(f"unknown command {cmd!r} (expected status, inject, clear_injections)")


def fault_from_request(req: dict) -> FaultSpec:
    """A FaultSpec from an ``inject`` request; starts now unless it names at_cycle or at_time."""
    body = {k: v for k, v in req.items() if k != "cmd"}
    if "at_cycle" not in body and "at_time" not in body:
        body["at_cycle"] = 0  # a start in the past means now
    try:
        return build(FaultSpec, body, "inject")
    except ConfigError as err:
        raise CommandError(str(err)) from None
