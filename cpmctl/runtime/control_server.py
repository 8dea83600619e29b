"""The control socket: JSON lines on a Unix domain socket (mode 0660, no network port), served by
:class:`cpmctl.ipc.JsonLineServer` in its own thread, many clients at once.

Nothing here can block the control loop, and no client can close the operator's path to
``stop`` / ``estop`` (connection cap with shedding, bounded output buffers, bounded parse cost,
rate limits: :class:`cpmctl.ipc.JsonLineServer`, docs/control-socket.md):
  * ``status`` is answered from the copies the loop publishes (~10 Hz, and after every command;
    the dict is built here, in the socket thread: Controller.snapshot)
    plus the loop statistics, both read without a lock. It is serialised once per publication
    (Controller.publication; at least every STATUS_MAX_AGE_S) and reused until the next one: any
    number of clients polling at any rate cost at most ~10 builds a second, each ~150 us of the
    socket thread's GIL time on the 2-core VM, built in steps with the cycle gate between them;
  * every other command is validated HERE, in the socket thread (a bad one gets
    ``{"ok": false, "kind": "invalid", "error": ...}`` naming what was wrong), then posted to the
    loop's queue, which the loop drains at the start of each cycle; the socket thread waits for
    the answer with a timeout. Refusals (e.g. ``start`` in FAULT) come back with ``"kind": "refused"``;
    a command the loop did not take by its deadline is never carried out and comes back with
    ``"kind": "expired"``.

:meth:`ControlServer.alive` is the command path's heartbeat: the daemon feeds the systemd watchdog
only while it is fresh, and makes a controlled stop when it is not.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable

from cpmctl.errors import CommandError
from cpmctl.ipc import JsonLineServer, to_jsonable
from cpmctl.ipc_guard import Limits

STATUS_MAX_AGE_S = 0.5  # s: a serialised status is rebuilt after this long even if the loop published nothing


def _nothing() -> None:
    return None


class ControlServer:
    def __init__(self, controller, path: str, loop_stats=None, extra: Callable[[], dict] | None = None,
                 reply_timeout: float = 0.5, limits: Limits | None = None, heartbeat_timeout: float = 1.0,
                 gate=None):
        self.controller = controller
        self.path = path
        self.loop_stats = loop_stats
        self.extra = extra
        self.reply_timeout = reply_timeout
        self.heartbeat_timeout = heartbeat_timeout
        self.requests = 0
        self._status_bytes: bytes | None = None
        self._status_at = -1.0
        self._status_of: object = None  # the loop's publication the serialised status was built from
        self._server = JsonLineServer(path, self.handle, mode=0o660, limits=limits, gate=gate)

    @classmethod
    def from_config(cls, controller, sock, loop_stats=None, extra: Callable[[], dict] | None = None, gate=None):
        """From config ``socket:`` (:class:`cpmctl.config.runtime.SocketConfig`); ``gate``: a
        threading.Event the loop clears during each cycle (the socket thread waits for it)."""
        return cls(controller, sock.path, loop_stats, extra, reply_timeout=sock.reply_timeout,
                   limits=sock.limits(), heartbeat_timeout=sock.heartbeat_timeout, gate=gate)

    def alive(self, now: float) -> bool:
        """The socket thread turned within heartbeat_timeout of ``now`` (time.monotonic seconds)."""
        return self._server.alive(now, self.heartbeat_timeout)

    def handle(self, req: dict) -> dict:
        self.requests += 1
        ctl = self.controller
        if req.get("cmd") == "status":
            extra = sorted(set(req) - {"cmd"})
            if extra:
                return {"ok": False, "kind": "invalid", "error": f"status: unknown field {extra[0]!r} (allowed: none)"}
            now = time.monotonic()
            published = ctl.publication
            if (self._status_bytes is None or published is not self._status_of
                    or now - self._status_at > STATUS_MAX_AGE_S):
                snap = self.status(between=self._server.wait_gate)
                self._server.wait_gate()
                self._status_bytes = json.dumps({"ok": True, **snap}, default=to_jsonable).encode()
                self._status_at, self._status_of = now, published
            return self._status_bytes
        try:
            cmd = ctl.parser.parse(req)
        except CommandError as err:
            return {"ok": False, "kind": "invalid", "error": str(err)}
        reply = ctl.post(cmd, self.reply_timeout)
        self._status_bytes = None  # a status right after this reply shows its effect
        return reply

    def status(self, between: Callable[[], None] | None = None) -> dict:
        """The status object: the loop's last capture, the loop statistics, the daemon's extras.

        ``between`` is called between those steps. The socket thread passes the gate wait, so
        that no single stretch of GIL-holding work is longer than one step (~20-75 us in-process,
        of a whole build of ~150 us; the quiet window is loop.quiet_us):
        a status request that comes just before a deadline then finishes its current step and
        waits out the cycle, instead of holding the GIL into it (docs/realtime.md, "The GIL")."""
        step = between if between is not None else _nothing
        snap = self.controller.snapshot  # a new dict, built here from the loop's last capture
        if self.loop_stats is not None:
            step()
            snap["loop"] = self.loop_stats.status()
        if self.extra is not None:
            step()
            snap.update(self.extra())
        snap["socket"] = self._server.status()
        return snap

    def start(self) -> ControlServer:
        self._server.start()
        return self

    def close(self) -> None:
        self._server.close()

    def __enter__(self) -> ControlServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
