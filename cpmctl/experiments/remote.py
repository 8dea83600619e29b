"""Experiment runs across processes: the emulator as its own process on a pty (serial or slcan),
the daemon's Controller in this one, still lock-step (the emulator advances one period per
voltage command, so the result is as deterministic as the in-process run).

The true state comes from the emulator's status socket after each cycle.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

from cpmctl.errors import CpmError
from cpmctl.ipc import JsonLineClient
from cpmctl.transport.kinds import CROSS_PROCESS, kind_of
from firmware_protocol import MsgId

ENCODER_IDS = (int(MsgId.ENCODER_A), int(MsgId.ENCODER_B))
REPLY_TIMEOUT_S = 2.0  # the emulator process answers a cycle's command within this [s]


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
    """`cpmctl emulator --clock lockstep` in a child process; ``host_link`` is the controller's
    end from the transport table (SerialLink, or CanLink on python-can's slcan)."""

    def __init__(self, emu_cfg, transport: str):
        try:
            kind = kind_of(transport, CROSS_PROCESS, "remote transport")
        except ValueError as err:
            raise CpmError(str(err)) from None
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
        self.host_link = kind.open_host(self.link_path)
        self.status_client = JsonLineClient(self.socket_path, timeout=5.0)

    def await_cycle(self) -> None:
        """Lock-step: block until the emulator's reply to this cycle's command (ENCODER_A and B)
        is on the host link, for the controller's next non-blocking receive."""
        self.host_link.await_frames(ENCODER_IDS, REPLY_TIMEOUT_S)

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
