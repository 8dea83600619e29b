"""sd_notify over a real AF_UNIX datagram socket, as systemd binds it."""

from __future__ import annotations

import os
import socket

import pytest

from cpmctl.runtime import sdnotify
from cpmctl.runtime.sdnotify import Notifier, WatchdogPinger, watchdog_interval


@pytest.fixture()
def manager(tmp_path):
    """A stand-in for systemd's notify socket: a bound datagram socket and its path."""
    path = str(tmp_path / "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()


def _recv(sock) -> bytes:
    return sock.recv(4096)


def test_ready_status_watchdog_stopping_arrive_as_datagrams(manager):
    sock, path = manager
    n = Notifier(path)
    assert n.enabled
    assert n.ready()
    assert _recv(sock) == b"READY=1"
    assert n.status("mode HOLD")
    assert _recv(sock) == b"STATUS=mode HOLD"
    assert n.watchdog()
    assert _recv(sock) == b"WATCHDOG=1"
    assert n.stopping("controlled stop")
    assert _recv(sock) == b"STOPPING=1\nSTATUS=controlled stop"
    assert n.extend_timeout(2.5)
    assert _recv(sock) == b"EXTEND_TIMEOUT_USEC=2500000"
    assert n.ready("mode DISABLED")
    assert _recv(sock) == b"READY=1\nSTATUS=mode DISABLED"
    assert (n.sent, n.errors) == (6, 0)
    n.close()


def test_status_text_is_one_line(manager):
    sock, path = manager
    n = Notifier(path)
    n.status("FAULT\nSTALE_ENCODER:   no frame\tfor 5 cycles")
    assert _recv(sock) == b"STATUS=FAULT STALE_ENCODER: no frame for 5 cycles"


def test_notify_socket_from_environment(manager):
    sock, path = manager
    n = Notifier(environ={"NOTIFY_SOCKET": path})
    assert n.notify("READY=1\nSTATUS=up")
    assert _recv(sock) == b"READY=1\nSTATUS=up"


def test_abstract_socket_name():
    name = f"cpmctl-test-notify-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        n = Notifier("@" + name)
        assert n.watchdog()
        assert sock.recv(64) == b"WATCHDOG=1"
    finally:
        sock.close()


def test_without_notify_socket_everything_is_a_quiet_no_op(clean_env):
    n = Notifier()
    assert not n.enabled
    assert not n.ready() and not n.watchdog() and not n.status("x") and not n.stopping()
    assert (n.sent, n.errors) == (0, 0)


def test_module_level_functions_use_the_environment(manager, monkeypatch):
    sock, path = manager
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    monkeypatch.setattr(sdnotify, "_default", None)
    assert sdnotify.ready()
    assert _recv(sock) == b"READY=1"
    assert sdnotify.status("x") and _recv(sock) == b"STATUS=x"
    monkeypatch.setattr(sdnotify, "_default", None)


def test_a_vanished_manager_is_counted_not_raised(tmp_path):
    n = Notifier(str(tmp_path / "nobody-listens"))
    assert n.enabled
    assert n.ready() is False
    assert n.watchdog() is False
    assert n.errors == 2 and n.sent == 0
    assert "nobody-listens" in n.last_error


def test_unusable_socket_value_disables_with_an_error_count():
    n = Notifier("vsock:2:1234")
    assert not n.enabled and n.errors == 1
    assert n.ready() is False


@pytest.mark.parametrize(
    ("env", "pid", "expected"),
    [
        ({}, None, None),
        ({"WATCHDOG_USEC": "1000000"}, None, 1.0),
        ({"WATCHDOG_USEC": "250000", "WATCHDOG_PID": "4242"}, 4242, 0.25),
        ({"WATCHDOG_USEC": "250000", "WATCHDOG_PID": "4242"}, 4243, None),  # meant for another process
        ({"WATCHDOG_USEC": "0"}, None, None),
        ({"WATCHDOG_USEC": "-5"}, None, None),
        ({"WATCHDOG_USEC": "soon"}, None, None),
        ({"WATCHDOG_USEC": "1000", "WATCHDOG_PID": "me"}, None, None),
    ],
)
def test_watchdog_interval(env, pid, expected):
    assert watchdog_interval(env, pid) == expected


def test_watchdog_interval_defaults_to_our_pid():
    assert watchdog_interval({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid())}) == 0.5


def test_pinger_sends_every_half_interval_only_while_healthy(manager):
    sock, path = manager
    sock.setblocking(False)
    p = WatchdogPinger(Notifier(path), interval=1.0)
    assert p.active
    sent_at = []
    for k in range(0, 3 * 1024 + 1):  # 3 s of ~1 ms cycles (1/1024 s: exact in binary)
        now = k / 1024
        if p.maybe_ping(now, healthy=not 1.2 <= now < 2.3):  # the loop is unhealthy 1.2 .. 2.3 s
            sent_at.append(now)
    assert sent_at == [0.0, 0.5, 1.0, 2.5, 3.0]  # 1.5 s and 2.0 s were due while unhealthy
    got = []
    while True:
        try:
            got.append(sock.recv(64))
        except BlockingIOError:
            break
    assert got == [b"WATCHDOG=1"] * len(sent_at)
    assert p.withheld == 2


def test_pinger_without_watchdog_never_sends(manager):
    sock, path = manager
    p = WatchdogPinger(Notifier(path), interval=None)
    assert not p.active
    assert not any(p.maybe_ping(k * 0.1, True) for k in range(50))
