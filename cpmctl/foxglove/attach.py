"""``cpmctl bench --foxglove``: a `cpmctl foxglove` process attached to a daemon for the length
of a measurement, with a WebSocket client subscribed to every channel (when the ``websockets``
package is there), so that the loop's timing is measured with the bridge really serving."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import threading

from cpmctl.errors import CpmError


class BridgeAttached:
    def __init__(self) -> None:
        self.url: str | None = None
        self.messages = 0  # data messages the client received
        self.client = False  # a subscribed client was attached


@contextlib.contextmanager
def attach_foxglove(socket_path: str, log_path: str, timeout: float = 60.0):
    """Run the bridge (and a subscriber) inside the ``with``; yields a :class:`BridgeAttached`."""
    out = BridgeAttached()
    log = open(log_path, "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen([sys.executable, "-m", "cpmctl", "foxglove", "--socket", socket_path, "--port", "0"],
                            stdout=subprocess.PIPE, stderr=log, text=True)
    stop = threading.Event()
    th = None
    try:
        line = proc.stdout.readline().strip()
        if not line.startswith("foxglove: serving ws://"):
            raise CpmError(f"cpmctl foxglove did not start (see {log_path}): {line!r}")
        out.url = line.rsplit(" ", 1)[-1]
        try:
            from websockets.sync.client import connect
        except ImportError:
            connect = None
        if connect is not None:
            th = threading.Thread(target=_subscribe_all, args=(connect, out, stop, timeout), daemon=True)
            th.start()
        yield out
    finally:
        stop.set()
        if th is not None:
            th.join(5.0)
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


def _subscribe_all(connect, out: BridgeAttached, stop: threading.Event, timeout: float) -> None:
    with contextlib.suppress(Exception), connect(out.url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                                 open_timeout=timeout, max_size=None) as ws:
        while not stop.is_set():
            try:
                msg = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(msg, str):
                obj = json.loads(msg)
                if obj.get("op") == "advertise":
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": i + 1, "channelId": ch["id"]} for i, ch in enumerate(obj["channels"])]}))
                    out.client = True
            elif msg[:1] == b"\x01":
                out.messages += 1
