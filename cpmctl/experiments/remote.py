"""Experiment runs across processes: the emulator as its own process on a pty (serial or slcan),
the daemon's Controller in this one, still lock-step (the emulator advances one period per
voltage command, so the result is as deterministic as the in-process run).

The true state comes from the emulator's status socket after each cycle.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

from cpmctl.errors import CpmError, TransportError
from cpmctl.ipc import JsonLineClient
from cpmctl.transport import CanLink, Link, SerialLink
from firmware_protocol import Frame, MsgId

ENCODER_IDS = (int(MsgId.ENCODER_A), int(MsgId.ENCODER_B))


class AwaitingLink(Link):
    """Wraps a link so that, in lock-step, the caller can wait for a whole encoder cycle
    (ENCODER_A and ENCODER_B) before the Controller's non-blocking receive drains it."""

    def __init__(self, inner: Link):
        super().__init__(f"await:{inner.name}")
        self.inner = inner
        self._buf: collections.deque[Frame] = collections.deque()

    def _open_impl(self) -> None:
        self.inner.open()

    def _close_impl(self) -> None:
        self.inner.close()

    def _send_impl(self, frame: Frame) -> None:
        self.inner.send(frame)

    def _recv_impl(self, timeout):
        if self._buf:
            return self._buf.popleft()
        return self.inner.recv(timeout)

    def await_cycle(self, timeout: float = 2.0) -> None:
        seen: set[int] = set()
        deadline = time.monotonic() + timeout
        while len(seen) < 2:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TransportError(f"{self.inner.name}: no encoder cycle from the emulator within {timeout:g} s")
            frame = self.inner.recv(left)
            if frame is None:
                continue
            self._buf.append(frame)
            if frame.can_id in ENCODER_IDS:
                seen.add(frame.can_id)


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if not f.metadata.get("internal")}
    if isinstance(obj, (tuple, list)):
        return [_plain(x) for x in obj]
    if hasattr(obj, "items"):
        return {k: _plain(v) for k, v in obj.items()}
    return obj


def write_scenario(emu_cfg, folder: str) -> str:
    """Write a scenario (and the true robot it is built on) as YAML files the emulator CLI reads."""
    robot_path = os.path.join(folder, "robot.yaml")
    with open(robot_path, "w") as fh:
        yaml.safe_dump(_plain(emu_cfg.robot), fh, sort_keys=False)
    data = _plain(emu_cfg)
    data["plant"]["model"] = "robot.yaml"
    if not data.get("faults"):
        data.pop("faults", None)
    path = os.path.join(folder, "scenario.yaml")
    with open(path, "w") as fh:
        yaml.safe_dump(data, fh, sort_keys=False)
    return path


class RemoteEmulator:
    """`cpmctl emulator --clock lockstep` in a child process, with a controller-side link."""

    def __init__(self, emu_cfg, transport: str):
        if transport not in ("serial", "slcan"):
            raise CpmError(f"remote transport must be serial or slcan, got {transport!r}")
        self.transport = transport
        self._tmp = tempfile.TemporaryDirectory(prefix="cpmctl-exp-")
        d = self._tmp.name
        self.link_path = os.path.join(d, "dev")
        self.socket_path = os.path.join(d, "emu.sock")
        scenario = write_scenario(emu_cfg, d)
        self._log = open(os.path.join(d, "emulator.log"), "w+")
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "cpmctl",
                "emulator",
                "--config",
                scenario,
                "--transport",
                transport,
                "--link",
                self.link_path,
                "--socket",
                self.socket_path,
                "--clock",
                "lockstep",
            ],
            stdout=subprocess.DEVNULL,
            stderr=self._log,
            stdin=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 60.0
        while not (os.path.exists(self.link_path) and os.path.exists(self.socket_path)):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self._log.seek(0)
                self.close()
                raise CpmError(f"the emulator did not start: {self._log.read().strip()[-500:]}")
            time.sleep(0.05)
        inner = (
            SerialLink(self.link_path)
            if transport == "serial"
            else CanLink("slcan", self.link_path, bitrate=1_000_000, sleep_after_open=0.0)
        )
        self.host_link = AwaitingLink(inner).open()
        self.status_client = JsonLineClient(self.socket_path, timeout=5.0)

    def read(self):
        s = self.status_client.request({"cmd": "status"})
        return np.asarray(s["q"]), np.asarray(s["qd"]), np.asarray(s["applied_voltage_V"])

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.status_client.close()
        with contextlib.suppress(Exception):
            self.host_link.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        self._tmp.cleanup()
