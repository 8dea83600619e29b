"""Control-socket commands: validation of JSON requests into typed :class:`Command` objects.

Requests are ``{"cmd": NAME, ...}`` with SI values (speed in m/s, joint velocity in rad/s,
Cartesian velocity in m/s). Validation is pure (it reads only the immutable config), so the
socket thread runs it and the control loop receives ready-made commands -- including the law's
preallocated arrays for ``start`` -- and never waits on anything. A bad request raises
:class:`~cpmctl.errors.CommandError` naming the command, the field and the value.

    status                                         the latest status snapshot
    start   [path NAME] [controller LAW] [speed M_S]  LAW: a name of cpmctl.control.laws
            [trajectory_start ARC_M]               trajectory tracking only: the reference's arc
                                                   position at t = 0
    stop                                           controlled stop (speed ramps to 0, then HOLD)
    estop                                          0 V and firmware DISABLE, this cycle; latches ESTOP
    reset                                          leave FAULT or ESTOP (-> DISABLED), clear firmware faults
    hold                                           joint position hold (enables from DISABLED)
    disable                                        0 V and DISABLE (not an emergency)
    jog     joint 1..4 | axis x|y|z, velocity V    start or renew a jog lease
    jog     stop: true                             end the jog (-> HOLD)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cpmctl.control import laws
from cpmctl.control.laws import Law
from cpmctl.errors import CommandError, CpmError

CONTROLLERS = {name: law.name for name, law in laws.BY_CLI_NAME.items()}  # what `start` accepts -> law
ALLOWED_KEYS: dict[str, frozenset[str]] = {
    "status": frozenset(),
    "start": frozenset({"path", "controller", "speed", "trajectory_start"}),
    "stop": frozenset(),
    "estop": frozenset(),
    "reset": frozenset(),
    "hold": frozenset(),
    "disable": frozenset(),
    "jog": frozenset({"joint", "axis", "velocity", "stop"}),
}


@dataclass(frozen=True)
class PreparedRun:
    """A validated ``start``: the law holder with its own arrays, ready for the loop. Its speed
    reference eta_2^2ref [m/s] is held once, in the holder's packed gains: ``holder.speed_ref``."""

    path: str
    controller: str  # the law's canonical name (cpmctl.control.laws)
    holder: Any  # the law's kernel holder (PathFollower | PidTracker)
    law: Law  # its registry entry: the mode it runs in, its speed index, ...


@dataclass(frozen=True)
class Command:
    name: str
    run: PreparedRun | None = None
    jog: tuple[str, int, float] | None = None  # (kind, index, velocity) from Jog.validate
    jog_stop: bool = False


def _short(v: Any, n: int = 40) -> str:
    """repr of a bad value, cut to ``n`` characters (an int of 400 digits is not worth echoing)."""
    try:
        r = repr(v)
    except ValueError:  # int too large to convert to str
        r = f"an integer of {v.bit_length()} bits"
    return r if len(r) <= n else f"{r[:n]}... ({len(r)} characters)"


def _is_finite_number(v: Any) -> bool:
    """A JSON number that is a finite float: not a bool, not inf/nan, not an int beyond float range
    (``math.isfinite(10**400)`` raises OverflowError; that is a bad request, not a server error)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


class CommandParser:
    """Turns requests into Commands against one controller config (thread-safe: read-only)."""

    def __init__(self, control, jog_validator, max_speed: float):
        self.control = control  # cpmctl.config.control.ControlConfig
        self.jog_validator = jog_validator  # Jog.validate(joint, axis, velocity)
        self.max_speed = max_speed
        self.default_path = next(iter(control.paths))

    def parse(self, req: Mapping[str, Any]) -> Command:
        name = req.get("cmd")
        if not isinstance(name, str):
            raise CommandError(f"request needs a string 'cmd' (one of {', '.join(ALLOWED_KEYS)}), got {name!r}")
        if name not in ALLOWED_KEYS:
            raise CommandError(f"unknown command {name!r} (expected one of {', '.join(ALLOWED_KEYS)})")
        extra = sorted(set(req) - {"cmd"} - ALLOWED_KEYS[name])
        if extra:
            allowed = ", ".join(sorted(ALLOWED_KEYS[name])) or "none"
            raise CommandError(f"{name}: unknown field {extra[0]!r} (allowed: {allowed})")
        if name == "start":
            return Command(name, run=self._start(req))
        if name == "jog":
            if req.get("stop", False) is True:
                if len(set(req) - {"cmd", "stop"}):
                    raise CommandError("jog: 'stop' takes no other fields")
                return Command(name, jog_stop=True)
            if "stop" in req and req["stop"] is not False:
                raise CommandError(f"jog: 'stop' must be true or false, got {req['stop']!r}")
            if "velocity" not in req:
                raise CommandError("jog: missing field 'velocity'")
            if not _is_finite_number(req["velocity"]):
                raise CommandError(f"jog: 'velocity' must be a finite number, got {_short(req['velocity'])}")
            return Command(name, jog=self.jog_validator(req.get("joint"), req.get("axis"), req["velocity"]))
        return Command(name)

    def _start(self, req: Mapping[str, Any]) -> PreparedRun:
        path_name = req.get("path", self.default_path)
        if not isinstance(path_name, str):
            raise CommandError(f"start: 'path' must be a path name, got {path_name!r}")
        if path_name not in self.control.paths:
            raise CommandError(f"start: unknown path {path_name!r} (known: {', '.join(self.control.paths)})")
        name = req.get("controller", laws.DEFAULT.cli_name)
        if not isinstance(name, str) or name not in laws.BY_CLI_NAME:
            names = f"{', '.join(laws.CLI_CHOICES[:-1])} or {laws.CLI_CHOICES[-1]}"
            raise CommandError(f"start: 'controller' must be {names}, got {_short(name)}")
        law = laws.BY_CLI_NAME[name]
        speed = req.get("speed", self.control.controllers.tangential.speed_ref)
        if not _is_finite_number(speed):
            raise CommandError(f"start: 'speed' must be a finite number in m/s, got {_short(speed)}")
        if abs(speed) > self.max_speed:
            raise CommandError(f"start: speed {speed * 1e3:g} mm/s exceeds the limit {self.max_speed * 1e3:g} mm/s")
        path = self.control.paths[path_name]
        arc0 = req.get("trajectory_start")
        if arc0 is not None:
            if law.follows_path:
                raise CommandError(f"start: 'trajectory_start' applies to trajectory tracking only, not to "
                                   f"{law.cli_name} (path following has no time parametrisation)")
            if not _is_finite_number(arc0):
                raise CommandError(f"start: 'trajectory_start' must be a finite arc position in m, got {_short(arc0)}")
        try:
            holder = law.build(self.control, path, float(speed))
            if arc0 is not None:
                holder.start_at(float(arc0))  # a time-indexed trajectory starts at sigma(arc0)
        except CpmError as err:
            raise CommandError(f"start: {err}") from None
        return PreparedRun(path_name, law.name, holder, law)
