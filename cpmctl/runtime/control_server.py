"""The control socket: JSON lines on a Unix domain socket (mode 0660, no network port), served by
:class:`cpmctl.ipc.JsonLineServer` in its own thread, many clients at once.

Nothing here can block the control loop:
  * ``status`` is answered from the snapshot the loop publishes (~50 Hz) plus the loop statistics,
    both read without a lock;
  * every other command is validated HERE, in the socket thread (a bad one gets
    ``{"ok": false, "kind": "invalid", "error": ...}`` naming what was wrong), then posted to the
    loop's queue, which the loop drains at the start of each cycle; the socket thread waits for
    the answer with a timeout. Refusals (e.g. ``start`` in FAULT) come back with ``"kind": "refused"``.
"""

from __future__ import annotations

from collections.abc import Callable

from cpmctl.errors import CommandError
from cpmctl.ipc import JsonLineServer


class ControlServer:
    def __init__(self, controller, path: str, loop_stats=None, extra: Callable[[], dict] | None = None,
                 reply_timeout: float = 1.0):
        self.controller = controller
        self.path = path
        self.loop_stats = loop_stats
        self.extra = extra
        self.reply_timeout = reply_timeout
        self.requests = 0
        self._server = JsonLineServer(path, self.handle, mode=0o660)

    def handle(self, req: dict) -> dict:
        self.requests += 1
        ctl = self.controller
        if req.get("cmd") == "status":
            extra = sorted(set(req) - {"cmd"})
            if extra:
                return {"ok": False, "kind": "invalid", "error": f"status: unknown field {extra[0]!r} (allowed: none)"}
            return {"ok": True, **self.status()}
        try:
            cmd = ctl.parser.parse(req)
        except CommandError as err:
            return {"ok": False, "kind": "invalid", "error": str(err)}
        return ctl.post(cmd, self.reply_timeout)

    def status(self) -> dict:
        snap = dict(self.controller.snapshot)  # the loop replaces the dict; it never mutates it
        if self.loop_stats is not None:
            snap["loop"] = self.loop_stats.status()
        if self.extra is not None:
            snap.update(self.extra())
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
