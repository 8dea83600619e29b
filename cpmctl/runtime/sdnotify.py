"""sd_notify(3) without libsystemd: datagrams to $NOTIFY_SOCKET.

systemd starts a ``Type=notify`` service with ``NOTIFY_SOCKET`` set to an AF_UNIX datagram
socket: a filesystem path (``/run/systemd/notify``) or an abstract name (``@/org/...``, the
``@`` standing for a leading NUL byte). Each datagram is newline-separated ``KEY=VALUE``
assignments: ``READY=1``, ``WATCHDOG=1``, ``STATUS=...``, ``STOPPING=1``,
``EXTEND_TIMEOUT_USEC=...``.

Everything here is safe to call from the control loop: with no NOTIFY_SOCKET it does nothing;
the socket is non-blocking; a failed send is counted (``Notifier.errors``) and logged once,
never raised.

The watchdog: with ``WatchdogSec=`` systemd sets ``WATCHDOG_USEC`` (and ``WATCHDOG_PID``, the
pid it expects the pings from). :func:`watchdog_interval` reads them; ping at least every half
of it, and only while the loop is healthy (:class:`WatchdogPinger`).
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger("cpmctl.sdnotify")

MAX_STATUS_LEN = 1024  # keep STATUS= lines short (systemctl status shows one line)


def _address(value: str) -> str | bytes | None:
    """The sendto() address of a NOTIFY_SOCKET value, or None if we cannot use it."""
    if value.startswith("@"):
        return b"\0" + value[1:].encode()  # abstract namespace
    if value.startswith("/"):
        return value
    return None  # e.g. "vsock:..." (a VM's host): not supported here


class Notifier:
    """A connection to the service manager's notification socket (or a no-op without one).

    ``Notifier()`` reads NOTIFY_SOCKET from the environment; ``Notifier(path)`` uses ``path``;
    ``Notifier("")`` is disabled. Every method returns True when the datagram was sent.
    """

    def __init__(self, socket_path: str | None = None, *, environ: Mapping[str, str] | None = None):
        env = os.environ if environ is None else environ
        value = env.get("NOTIFY_SOCKET", "") if socket_path is None else socket_path
        self.socket_path = value
        self.sent = 0
        self.errors = 0
        self.last_error = ""
        self._sock: socket.socket | None = None
        self._addr = _address(value) if value else None
        if value and self._addr is None:
            self._fail(f"NOTIFY_SOCKET={value!r} is not a path or an abstract (@) socket name; not notifying")

    @property
    def enabled(self) -> bool:
        return self._addr is not None

    def notify(self, message: str) -> bool:
        """Send one datagram of newline-separated ``KEY=VALUE`` assignments."""
        if self._addr is None:
            return False
        try:
            if self._sock is None:
                sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                sock.setblocking(False)
                self._sock = sock
            self._sock.sendto(message.encode("utf-8", "replace"), self._addr)
        except OSError as err:
            self._fail(f"sd_notify to {self.socket_path}: {err.strerror or err}")
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """READY=1: start-up is complete (optionally with a STATUS= line)."""
        return self.notify("READY=1" if status is None else f"READY=1\nSTATUS={_one_line(status)}")

    def watchdog(self) -> bool:
        """WATCHDOG=1: we are alive and healthy."""
        return self.notify("WATCHDOG=1")

    def watchdog_trigger(self) -> bool:
        """WATCHDOG=trigger: ask systemd to act as if the watchdog timed out (a fatal self-check)."""
        return self.notify("WATCHDOG=trigger")

    def status(self, text: str) -> bool:
        """STATUS=...: one line shown by ``systemctl status``."""
        return self.notify(f"STATUS={_one_line(text)}")

    def stopping(self, status: str | None = None) -> bool:
        """STOPPING=1: the controlled stop has begun."""
        return self.notify("STOPPING=1" if status is None else f"STOPPING=1\nSTATUS={_one_line(status)}")

    def extend_timeout(self, seconds: float) -> bool:
        """EXTEND_TIMEOUT_USEC: start-up (or stop) needs up to ``seconds`` more (e.g. a cold JIT)."""
        return self.notify(f"EXTEND_TIMEOUT_USEC={max(0, int(seconds * 1e6))}")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> Notifier:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _fail(self, text: str) -> None:
        self.errors += 1
        if self.errors == 1 or text != self.last_error:
            log.warning("%s", text)
        self.last_error = text


def _one_line(text: str) -> str:
    text = " ".join(str(text).split())
    return text[:MAX_STATUS_LEN]


def watchdog_interval(environ: Mapping[str, str] | None = None, pid: int | None = None) -> float | None:
    """The watchdog timeout [s] that systemd expects pings within, or None if not armed for us.

    None when WATCHDOG_USEC is unset, not a positive integer, or when WATCHDOG_PID is set and is
    not ``pid`` (default: this process). Ping at least every half of the returned value.
    """
    env = os.environ if environ is None else environ
    usec = env.get("WATCHDOG_USEC", "").strip()
    if not usec:
        return None
    try:
        value = int(usec)
    except ValueError:
        log.warning("WATCHDOG_USEC=%r is not an integer; watchdog pings disabled", usec)
        return None
    if value <= 0:
        return None
    wpid = env.get("WATCHDOG_PID", "").strip()
    if wpid:
        try:
            if int(wpid) != (os.getpid() if pid is None else pid):
                return None  # the watchdog is meant for another process (e.g. our parent)
        except ValueError:
            log.warning("WATCHDOG_PID=%r is not an integer; watchdog pings disabled", wpid)
            return None
    return value / 1e6


class WatchdogPinger:
    """Rate-limits WATCHDOG=1 to every ``interval / 2`` and only while the caller says healthy.

    ``maybe_ping(now, healthy)`` is cheap enough for the control loop (one comparison per call;
    a datagram every half interval). ``now`` is any monotonic time in seconds.
    """

    def __init__(self, notifier: Notifier, interval: float | None):
        self.notifier = notifier
        self.period = None if not interval else interval / 2.0
        self._next = -float("inf")
        self.pings = 0
        self.withheld = 0  # pings due but not sent because the loop was not healthy

    @property
    def active(self) -> bool:
        return self.period is not None and self.notifier.enabled

    def maybe_ping(self, now: float, healthy: bool) -> bool:
        if self.period is None or now < self._next:
            return False
        if not healthy:
            self.withheld += 1
            self._next = now + self.period  # count once per due ping, not every cycle
            return False
        self._next = now + self.period
        if self.notifier.watchdog():
            self.pings += 1
            return True
        return False


# --- module-level convenience over one process-wide Notifier ----------------------------------
_default: Notifier | None = None


def default_notifier() -> Notifier:
    """The process-wide Notifier built from the environment on first use."""
    global _default
    if _default is None:
        _default = Notifier()
    return _default


def notify(message: str) -> bool:
    return default_notifier().notify(message)


def ready(status: str | None = None) -> bool:
    return default_notifier().ready(status)


def watchdog() -> bool:
    return default_notifier().watchdog()


def status(text: str) -> bool:
    return default_notifier().status(text)


def stopping(status: str | None = None) -> bool:
    return default_notifier().stopping(status)
