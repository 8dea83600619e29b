"""The Python client of a running daemon's control socket (the CLI's operator commands use it).

The control socket speaks JSON lines on a Unix socket: one request object per line, one reply
object per line, ``{"ok": true, ...}`` or ``{"ok": false, "kind": "invalid" | "refused",
"error": "..."}``. Units on the wire are SI (m, m/s, rad, rad/s), as in the config.

>>> from cpmctl.client import Client
>>> with Client("/tmp/cpm.sock") as c:                        # doctest: +SKIP
...     c.start(path="paper-fig3", controller="robust", speed=0.1)   # m/s
...     print(c.status()["mode"])
...     c.stop()                                               # ramps to 0, HOLD
...     c.jog(joint=1, velocity=0.1, duration=2.0)             # rad/s, lease renewed for 2 s

Errors (all :class:`cpmctl.errors.CpmError`):

* :class:`CommandInvalid` (also a ``CommandError``): the daemon named what was wrong with the
  request (unknown path, a velocity over its limit);
* :class:`CommandRefused`: a valid command the daemon refused in its present mode (start in FAULT);
* :class:`BadReply`: a reply this client does not understand (not JSON, not an object, no
  boolean ``ok``): never taken for success;
* :class:`cpmctl.ipc.SocketUnavailable` / :class:`cpmctl.errors.TransportError`: no daemon, or no
  answer in time.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from typing import Any, Literal

from cpmctl.control.laws import CLI_CHOICES, DEFAULT
from cpmctl.errors import CommandError, CpmError, TransportError
from cpmctl.ipc import JsonLineClient

DEFAULT_SOCKET = "/run/cpmctl/control.sock"
SOCKET_ENV = "CPMCTL_SOCKET"
JOG_LEASE_S = 0.2  # the daemon ends a jog whose lease is not renewed within this
RENEW_EVERY_S = 0.05  # jog(duration=...) renews its lease this often
CONTROLLERS = CLI_CHOICES  # the control laws' names (cpmctl.control.laws)
AXES = ("x", "y", "z")

Reply = dict[str, Any]
Controller = str  # one of CONTROLLERS
Axis = Literal["x", "y", "z"]


class CommandRefused(CpmError, RuntimeError):
    """The daemon refused a command; ``reply`` is its whole answer, ``kind`` its reason class."""

    def __init__(self, reply: Reply):
        self.reply = reply
        self.kind = str(reply.get("kind", "refused"))
        super().__init__(str(reply.get("error") or "the daemon refused the command"))


class CommandInvalid(CommandRefused, CommandError):
    """The request itself was wrong (``"kind": "invalid"``): the message names what."""


class BadReply(TransportError):
    """A reply that is not a JSON object with a boolean ``ok``."""


def default_socket() -> str:
    """$CPMCTL_SOCKET, else /run/cpmctl/control.sock."""
    return os.environ.get(SOCKET_ENV) or DEFAULT_SOCKET


def check_reply(reply: object, path: str = "control socket") -> Reply:
    """The reply if it says ``"ok": true``; raises CommandInvalid / CommandRefused / BadReply."""
    if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
        raise BadReply(f"{path}: reply not understood (want a JSON object with boolean 'ok'): {reply!r:.200}")
    if reply["ok"]:
        return reply
    if reply.get("kind") == "invalid":
        raise CommandInvalid(reply)
    raise CommandRefused(reply)


class Client:
    """One connection to the control socket, opened on first use and kept (jog renewals and
    ``watch`` reuse it). Use as a context manager, or call :meth:`close`."""

    def __init__(self, socket_path: str | None = None, timeout: float = 2.0):
        self.socket_path = socket_path or default_socket()
        self.timeout = float(timeout)
        self._conn: JsonLineClient | None = None

    # --- plumbing ------------------------------------------------------------------------------
    def request(self, req: dict[str, Any]) -> Reply:
        """Send one raw request; the checked reply (see :func:`check_reply`)."""
        if self._conn is None:
            self._conn = JsonLineClient(self.socket_path, self.timeout)
        try:
            raw = self._conn.request(req)
        except ValueError as err:  # json.JSONDecodeError, UnicodeDecodeError
            self.close()
            raise BadReply(f"{self.socket_path}: reply is not JSON: {err}") from None
        except TransportError:
            self.close()
            raise
        return check_reply(raw, self.socket_path)

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- commands ------------------------------------------------------------------------------
    def status(self) -> Reply:
        """The daemon's status (mode, faults, transversal error, loop timing...), without ``ok``."""
        return {k: v for k, v in self.request({"cmd": "status"}).items() if k != "ok"}

    def start(self, path: str | None = None, controller: Controller = DEFAULT.cli_name,
              speed: float | None = None) -> Reply:
        """Start following ``path`` (a name in controller.yaml; None: the first) with ``controller``
        at ``speed`` m/s along the path (None: the config's)."""
        if controller not in CONTROLLERS:
            raise CommandError(f"controller must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
        req: dict[str, Any] = {"cmd": "start", "controller": controller}
        if path is not None:
            req["path"] = path
        if speed is not None:
            req["speed"] = float(speed)
        return self.request(req)

    def stop(self) -> Reply:
        """Controlled stop: the path speed ramps to 0, then joint hold."""
        return self.request({"cmd": "stop"})

    def hold(self) -> Reply:
        """Joint position hold at the present pose (enables the drives)."""
        return self.request({"cmd": "hold"})

    def estop(self) -> Reply:
        """Emergency stop: 0 V and firmware DISABLE at once."""
        return self.request({"cmd": "estop"})

    def reset(self) -> Reply:
        """Leave FAULT (to DISABLED) and clear the firmware's latched faults."""
        return self.request({"cmd": "reset"})

    def jog(self, *, velocity: float, joint: int | None = None, axis: Axis | None = None,
            duration: float | None = None, renew_every: float = RENEW_EVERY_S,
            sleep: Callable[[float], None] = time.sleep, clock: Callable[[], float] = time.monotonic) -> Reply:
        """Jog one joint (1..4, ``velocity`` rad/s) or the wrist along a base axis (m/s).

        Without ``duration`` it moves for one lease (0.2 s) and returns. With ``duration`` the
        lease is renewed every ``renew_every`` s for that long, then the jog is ended (HOLD) even
        if a renewal failed; the reply returned is the ending one."""
        if (joint is None) == (axis is None):
            raise CommandError("jog: give exactly one of joint or axis")
        if not 0 < renew_every < JOG_LEASE_S:
            raise CommandError(f"jog: renew_every must be in (0, {JOG_LEASE_S}) s, got {renew_every!r}")
        req: dict[str, Any] = {"cmd": "jog", "velocity": float(velocity)}
        if joint is not None:
            req["joint"] = int(joint)
        else:
            req["axis"] = axis
        reply = self.request(req)
        if duration is None:
            return reply
        t_end = clock() + float(duration)
        next_renew = clock() + renew_every
        try:
            while clock() < t_end:
                sleep(max(0.0, min(next_renew, t_end) - clock()))
                if clock() >= t_end:
                    break
                self.request(req)
                next_renew += renew_every
        finally:
            reply = self.request({"cmd": "jog", "stop": True})
        return reply

    def watch(self, interval: float = 0.5, sleep: Callable[[float], None] = time.sleep) -> Iterator[Reply]:
        """Yield :meth:`status` every ``interval`` s, forever (break out of the loop to end)."""
        if not interval > 0:
            raise CommandError(f"watch: interval must be > 0 s, got {interval!r}")
        while True:
            yield self.status()
            sleep(interval)


def dumps(reply: Reply) -> str:
    """One compact JSON line, as ``--json`` prints it."""
    return json.dumps(reply, separators=(",", ":"))
