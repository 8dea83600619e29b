"""`cpmctl foxglove`: a separate process that serves the daemon's state on a Foxglove WebSocket.

The daemon stays free of network sockets and its loop untouched: this process polls the
daemon's status over the control socket (:class:`cpmctl.client.Client`, the snapshot the loop
publishes at ~50 Hz), turns each one into the messages of :mod:`cpmctl.foxglove.channels`, and
serves them with ``foxglove-sdk`` on ``ws://127.0.0.1:8765`` by default. It runs at a lower CPU
priority (nice 10) than the daemon. Once serving it prints exactly one line on stdout::

    foxglove: serving ws://HOST:PORT

If the daemon goes away the bridge keeps serving, logs it on ``/cpm/log`` and reconnects.
Geometry and paths come from the controller.yaml the daemon reports (``--config`` overrides).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from typing import TextIO

from cpmctl.client import BadReply, Client
from cpmctl.errors import CommandError, TransportError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_RATE_HZ = 30.0
SCENE_EVERY = 3  # the scene (the heaviest message) on every 3rd poll
RECONNECT_S = 1.0
ACTIVE = ("HOLD", "JOG", "PATH", "TRAJECTORY", "STOPPING")  # cpmctl.runtime.modes.ACTIVE by name


def load_scene_config(config: str):
    """((d1, a2, a3, a4), {name: CirclePath}) from a controller.yaml and the cpm.yaml it names."""
    from cpmctl.config import load_robot
    from cpmctl.config.controller import load_controller
    from cpmctl.config.yamlio import resolve_relative

    cfg = load_controller(config)
    g = load_robot(resolve_relative(config, cfg.model)).geometry
    return (g.d1, g.a2, g.a3, g.a4), {name: sec.to_path(name) for name, sec in cfg.paths.items()}


class StatusTranslator:
    """Status replies -> Publisher calls; remembers which transitions and faults it has logged."""

    def __init__(self, publisher):
        self.pub = publisher
        self.seen_transitions: set[tuple] = set()
        self.seen_faults: set[tuple] = set()
        self.polls = 0

    def feed(self, st: dict, now_ns: int) -> None:
        if "q" not in st or "mode" not in st:
            raise BadReply("status has no 'q' / 'mode': is this the daemon's socket (not the emulator's)?")
        ctl_time = float(st.get("time") or 0.0)

        def when(t: float) -> int:  # controller clock -> wall clock, via this status's own time
            return now_ns - max(0, int(round((ctl_time - t) * 1e9)))

        for tr in st.get("transitions") or []:
            key = (tr["time"], tr["from"], tr["to"])
            if key not in self.seen_transitions:
                self.seen_transitions.add(key)
                self.pub.mode_change(when(tr["time"]), tr["from"], tr["to"], tr["reason"], tr["from"] in ACTIVE)
        for f in st.get("faults") or []:
            key = (f.get("time"), f["code"])
            if key not in self.seen_faults:
                self.seen_faults.add(key)
                self.pub.log(when(f.get("time") or ctl_time), "error",
                             f"fault {f['code']}: {f['reason']} ({f.get('stop', '?')} stop)", name="cpmctl.supervisor")
        xi = st.get("xi") or [0.0] * 6
        eta = [st.get("arc_m") or 0.0, (st.get("speed_mm_s") or 0.0) * 1e-3]
        dist = st.get("transversal_error_mm")
        self.pub.state(now_ns, st["q"], st.get("qd") or [0.0] * 4, st.get("u") or [0.0] * 4, xi, eta,
                       None if dist is None else dist * 1e-3, st.get("path"),
                       scene=self.polls % SCENE_EVERY == 0)
        self.polls += 1


def serve(socket_path: str, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, rate_hz: float = DEFAULT_RATE_HZ,
          config: str | None = None, out: TextIO = sys.stdout, stop: threading.Event | None = None) -> int:
    """Run the bridge until ``stop`` is set (or SIGTERM / SIGINT in the main thread)."""
    import foxglove

    from cpmctl.foxglove.channels import Publisher

    if not rate_hz > 0:
        raise CommandError(f"--rate must be > 0 Hz, got {rate_hz!r}")
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    with contextlib.suppress(OSError):
        os.nice(10)  # the daemon's loop comes first
    client = Client(socket_path, timeout=2.0)
    first = client.status()  # no daemon: a clear one-line error, before anything is served
    if config is None:
        from cpmctl.config.shipped import default_config

        config = (first.get("daemon") or {}).get("config") or default_config("controller.yaml")
    geometry, paths = load_scene_config(config)
    ctx = foxglove.Context()
    try:
        server = foxglove.start_server(name="cpmctl", host=host, port=port, context=ctx)
    except Exception as err:  # noqa: BLE001 - the SDK raises its own error types
        raise TransportError(f"foxglove: cannot serve on {host}:{port}: {err}") from None
    pub = Publisher(geometry, paths, context=ctx)
    tr = StatusTranslator(pub)
    print(f"foxglove: serving ws://{host}:{server.port}", file=out, flush=True)
    period = 1.0 / rate_hz
    connected = True
    try:
        st = first
        next_t = time.monotonic()
        while not stop.is_set():
            if st is not None:
                tr.feed(st, time.time_ns())
            next_t += period
            stop.wait(max(0.0, next_t - time.monotonic()))
            try:
                st = client.status()
                if not connected:
                    pub.log(time.time_ns(), "info", f"daemon at {socket_path} reachable again", name="cpmctl.foxglove")
                    connected = True
            except TransportError as err:
                st = None
                if connected:
                    pub.log(time.time_ns(), "warning", f"daemon unreachable: {err}", name="cpmctl.foxglove")
                    connected = False
                stop.wait(RECONNECT_S)
                next_t = time.monotonic()
    finally:
        client.close()
        pub.close()
        server.stop()
    return 0
