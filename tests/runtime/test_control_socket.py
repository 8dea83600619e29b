"""Issue 11, the control socket (items 1, 3, 4, 8): no input, number of clients or client behaviour
kills the server, delays another client's estop, or gets an unbounded parse. Each test says what
it reproduces; each failed on the code before the fix (the server thread died, blocked, or the
keyword arguments for limits and a fake clock did not exist)."""

from __future__ import annotations

import errno
import json
import socket
import threading
import time

import pytest

from cpmctl import ipc
from cpmctl.errors import CommandError
from cpmctl.ipc import JsonLineClient, JsonLineServer, request
from cpmctl.ipc_guard import Limits, TokenBucket, check_line, is_stop_line

BIG = 100_000  # bytes of a "big" reply


def handler(req):
    cmd = req.get("cmd")
    if cmd in ("estop", "stop", "status"):
        return {"cmd": cmd}
    if cmd == "big":
        return {"pad": "x" * BIG}
    if cmd == "deep":
        raise RecursionError("maximum recursion depth exceeded")
    raise CommandError(f"unknown command {cmd!r}")


class FakeClock:
    """The server's clock, frozen unless the test moves it (the rate limits become exact)."""

    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def raw(path: str) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(path)  # blocking: waits while the listen backlog is full
    s.settimeout(5.0)
    return s


def read_lines(s: socket.socket, n: int, timeout: float = 5.0) -> list[dict]:
    s.settimeout(timeout)
    data = b""
    while data.count(b"\n") < n:
        chunk = s.recv(65536)
        if not chunk:
            break
        data += chunk
    return [json.loads(x) for x in data.splitlines()[:n]]


def replies_within(s: socket.socket, wait: float) -> int:
    """How many reply lines arrive on ``s`` within ``wait`` s."""
    s.settimeout(0.05)
    data = b""
    t_end = time.monotonic() + wait
    while time.monotonic() < t_end:
        try:
            chunk = s.recv(65536)
        except TimeoutError:
            continue
        if not chunk:
            break
        data += chunk
    return data.count(b"\n")


# --- the pre-parse bounds (pure) -----------------------------------------------------------------
def test_check_line_bounds_length_brackets_and_digits_but_passes_real_requests():
    lim = Limits()
    for ok in (b'{"cmd": "status"}', b'{"cmd":"start","path":"paper-fig4","speed":0.1}',
               b'{"cmd": "jog", "joint": 2, "velocity": -0.123456789012345678}',
               b'{"cmd": "start", "path": "[[[[[[[[[[[[[[[[[[[[[[[[[[[[["}'):  # brackets inside a string
        assert check_line(ok, lim) is None, ok
    assert "longer than 4096" in check_line(b"[" * 60000, lim)
    assert "nesting bound" in check_line(b"[" * 4000, lim)
    assert "401 digits" in check_line(b'{"cmd": "start", "speed": 1' + b"0" * 400 + b"}", lim)
    assert is_stop_line(b'{"cmd": "estop"}') and is_stop_line(b' { "cmd" :"stop" } ')
    assert not is_stop_line(b'{"cmd": "estop", "x": 1}') and not is_stop_line(b'{"cmd": "status"}')


def test_token_bucket_gives_burst_then_rate():
    b = TokenBucket(rate=10.0, burst=3.0, now=0.0)
    assert [b.take(0.0) for _ in range(4)] == [True, True, True, False]
    assert b.ready_at(0.0) == pytest.approx(0.1)
    assert b.take(0.1) and not b.take(0.1)


# --- item 1: nothing a client sends kills the server -----------------------------------------------
def test_item1_a_deeply_nested_line_no_longer_kills_the_server_thread(tmp_path):
    """Reproduces issue 11 item 1: the line '[' * 60000 raised RecursionError in json.loads and the
    server thread died silently, so stop and estop got no reply. Now the line is refused before
    parsing, a handler's RecursionError is an error reply, and estop is answered."""
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler) as srv:
        with raw(path) as s:
            s.sendall(b"[" * 60000 + b"\n")
            (r,) = read_lines(s, 1)
            assert r["ok"] is False and "longer than 4096 bytes" in r["error"]
        with raw(path) as s:
            s.sendall(b"[" * 4000 + b"\n" + b'{"cmd": "deep"}\n')
            r1, r2 = read_lines(s, 2)
            assert "nesting bound" in r1["error"]
            assert r2["ok"] is False and "RecursionError" in r2["error"]
        assert request(path, {"cmd": "estop"}, timeout=5.0) == {"cmd": "estop", "ok": True}
        assert srv.alive(time.monotonic(), 1.0)


def test_item1_an_error_inside_the_server_loop_is_contained(tmp_path, monkeypatch):
    """A bug in the connection code (here: recv raising an unexpected error) drops that client only;
    the thread keeps serving the others (before, any exception escaped _serve and ended it)."""
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler) as srv:
        real = srv._process
        calls = []

        def broken(conn):
            calls.append(1)
            if len(calls) == 1:
                raise KeyError("a bug")
            return real(conn)

        monkeypatch.setattr(srv, "_process", broken)
        with raw(path) as s:
            s.sendall(b'{"cmd": "status"}\n')
            assert s.recv(100) == b""  # that client was dropped
        assert request(path, {"cmd": "estop"}, timeout=5.0)["ok"] is True
        assert srv.counters["server_errors"] == 1


class _AcceptFails:
    """The listening socket, whose accept() fails with EMFILE ``n`` times (descriptors exhausted)."""

    def __init__(self, sock, n):
        self.sock, self.n = sock, n

    def fileno(self):
        return self.sock.fileno()

    def accept(self):
        if self.n > 0:
            self.n -= 1
            raise OSError(errno.EMFILE, "Too many open files")
        return self.sock.accept()

    def close(self):
        self.sock.close()


def test_item1_emfile_in_accept_backs_off_and_the_server_recovers(tmp_path):
    """Reproduces item 1's second half: OSError(EMFILE) in accept killed the thread for good. Now
    the server sheds a connection (or backs off 50 ms) and the next client is served."""
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler) as srv:
        srv._sock = _AcceptFails(srv._sock, 3)
        assert request(path, {"cmd": "estop"}, timeout=5.0)["ok"] is True
        assert srv.counters["accept_errors"] == 3
        assert srv.alive(time.monotonic(), 1.0)


def test_item1_connections_beyond_the_cap_shed_the_oldest_idle_so_estop_gets_in(tmp_path):
    """300 idle connections against max_clients=32: the server holds at most 32 (so it never runs
    out of descriptors) and a new client's estop is answered; a client that spoke after the older
    ones survives fewer than 32 newer connections."""
    path = str(tmp_path / "s.sock")

    def wait_accepted(srv, n):
        deadline = time.monotonic() + 10.0
        while srv.counters["accepted"] < n and time.monotonic() < deadline:
            time.sleep(0.01)
        assert srv.counters["accepted"] == n

    with JsonLineServer(path, handler, limits=Limits(max_clients=32)) as srv:
        active = JsonLineClient(path, timeout=5.0)
        idle = []
        try:
            idle += [raw(path) for _ in range(300)]
            assert request(path, {"cmd": "estop"}, timeout=5.0)["ok"] is True
            wait_accepted(srv, 302)
            st = srv.status()
            assert st["clients"] <= 32 and st["shed"] >= 302 - 32
            with pytest.raises((OSError, ipc.TransportError)):
                active.request({"cmd": "status"})  # it had been idle longest: shed
            active.close()
            active = JsonLineClient(path, timeout=5.0)
            assert active.request({"cmd": "status"})["ok"]  # now the most recently active
            idle += [raw(path) for _ in range(20)]
            wait_accepted(srv, 323)
            assert active.request({"cmd": "status"})["ok"]
        finally:
            active.close()
            for s in idle:
                s.close()


# --- item 4: a client that never reads --------------------------------------------------------------
def test_item4_clients_that_never_read_are_dropped_and_never_delay_estop(tmp_path):
    """Reproduces item 4: _reply did a blocking sendall with a 1 s timeout on the one server
    thread, so with 5 clients that never read, estop took 5.2 s. Now replies are queued per client
    (bounded) and sent as the client reads; a full queue drops that client."""
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler) as srv:  # default limits: max_output 256 KiB, ~2.5 big replies
        hogs = [raw(path) for _ in range(5)]
        try:
            for h in hogs:
                h.sendall(b'{"cmd": "big"}\n' * 20)  # 2 MB of replies each; they never read
            t0 = time.monotonic()
            assert request(path, {"cmd": "estop"}, timeout=2.5)["ok"] is True  # before: 5 s and more
            assert time.monotonic() - t0 < 2.5
            deadline = time.monotonic() + 10.0
            while srv.counters["dropped_slow"] < 5 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert srv.counters["dropped_slow"] == 5
        finally:
            for h in hogs:
                h.close()


def test_a_client_that_reads_slowly_gets_every_reply(tmp_path):
    """The output queue is not a drop-on-first-EAGAIN: a reader that keeps up gets all replies."""
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler) as srv, raw(path) as s:
        s.sendall(b'{"cmd": "big"}\n' * 2)  # 200 kB, more than a socket buffer, under max_output
        time.sleep(0.2)
        r = read_lines(s, 2)
        assert len(r) == 2 and all(len(x["pad"]) == BIG for x in r)
        assert srv.counters["dropped_slow"] == 0


# --- item 3: parse cost and rate are bounded ------------------------------------------------------
def test_item3_a_big_number_line_is_refused_without_being_parsed(tmp_path, monkeypatch):
    """Reproduces item 3's mechanism: json.loads of a 64 KB line of big integers held the GIL for
    1.9 ms. Now such a line never reaches json.loads (counted here), and gets a typed error."""
    parsed = []

    class CountingJson:  # the server module's json, counting parses (the test's own json is untouched)
        dumps = staticmethod(json.dumps)

        @staticmethod
        def loads(b, *a, **k):
            parsed.append(len(b))
            return json.loads(b, *a, **k)

    monkeypatch.setattr(ipc, "json", CountingJson)
    path = str(tmp_path / "s.sock")
    line = b"[" + b",".join([b"9" * 400] * 9) + b"]\n"  # 3.6 kB: under max_line, all big integers
    with JsonLineServer(path, handler), raw(path) as s:
        s.sendall(line)
        (r,) = read_lines(s, 1)
        assert r == {"ok": False, "kind": "invalid", "error": "request has a number of 400 digits; at most 20 are "
                     "accepted"}
        assert parsed == []
        s.sendall(b'{"cmd": "status"}\n')
        assert read_lines(s, 1)[0]["ok"] is True and parsed == [17]


def test_item3_a_flood_is_read_at_the_per_client_rate(tmp_path):
    """Reproduces item 3's flood: ~5000 status requests a second were all parsed and answered on
    the loop's GIL. On a frozen clock the server answers exactly client_burst lines of each flood,
    then stops reading that client (backpressure) until tokens come: client_rate * dt more each."""
    clock = FakeClock()
    lim = Limits(client_rate=100.0, client_burst=10.0)
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler, limits=lim, clock=clock, cpu_clock=lambda: 0.0) as srv:
        flood = [raw(path) for _ in range(3)]
        try:
            for s in flood:
                s.sendall(b'{"cmd": "status"}\n' * 500)
            assert [replies_within(s, 0.5) for s in flood] == [10, 10, 10]
            clock.t += 0.05  # 5 more tokens per client
            assert [replies_within(s, 0.5) for s in flood] == [5, 5, 5]
            assert srv.counters["rate_paused"] >= 6
        finally:
            for s in flood:
                s.close()


class FakeCpu:
    """thread_time() of a server whose every turn costs ``step`` s of CPU (a flood it cannot keep up with)."""

    def __init__(self, step):
        self.t, self.step = 0.0, step

    def __call__(self):
        self.t += self.step  # called at the start and the end of each turn: each turn costs step
        return self.t


def test_item3_in_cpu_debt_the_thread_slows_down_but_serves_everyone_and_estop_first(tmp_path):
    """The CPU budget bounds the socket thread's share of the GIL whatever the request mix: once its
    turns have cost more than cpu_burst beyond cpu_share, it sleeps 10 ms after each turn, so a
    client's 400 lines (4 per turn) take at least 1 s; an estop on a new connection is one turn
    away; every line is still answered."""
    lim = Limits(cpu_share=0.05, cpu_burst=0.02, client_rate=10000.0, client_burst=10000.0)
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler, limits=lim, cpu_clock=FakeCpu(0.01)) as srv:
        deadline = time.monotonic() + 5.0
        while srv.counters["throttled_turns"] == 0 and time.monotonic() < deadline:
            time.sleep(0.01)  # idle turns of 10 ms "CPU" each: in debt after a few
        assert srv.counters["throttled_turns"] > 0
        with raw(path) as busy, raw(path) as op:
            busy.sendall(b'{"cmd": "status"}\n' * 400)
            time.sleep(0.05)
            op.sendall(b'{"cmd": "estop"}\n')
            assert read_lines(op, 1, timeout=5.0) == [{"cmd": "estop", "ok": True}]
            early = replies_within(busy, 0.5)
            assert early <= 4 * (0.55 / 0.01 + 2)  # one turn per 10 ms at most
            rest = replies_within(busy, 10.0 if early < 400 else 0.1)
            assert early + rest == 400


# --- item 8 at the socket ---------------------------------------------------------------------------
def test_item8_speed_10_to_the_400_is_a_typed_error_at_the_socket(tmp_path):
    """Reproduces item 8: '"speed": 10**400' answered 'internal error: OverflowError'."""
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler), raw(path) as s:
        s.sendall(b'{"cmd": "start", "speed": 1' + b"0" * 400 + b"}\n")
        (r,) = read_lines(s, 1)
        assert r["ok"] is False and r["kind"] == "invalid" and "internal" not in r["error"]
        assert "401 digits" in r["error"]


def test_heartbeat_moves_while_idle_and_stops_when_the_thread_ends(tmp_path):
    path = str(tmp_path / "s.sock")
    srv = JsonLineServer(path, handler).start()
    try:
        first = srv.heartbeat
        deadline = time.monotonic() + 5.0
        while srv.heartbeat == first and time.monotonic() < deadline:
            time.sleep(0.02)
        assert srv.heartbeat > first and srv.alive(time.monotonic(), 1.0)
        th = srv._thread
    finally:
        srv.close()
    assert not th.is_alive() and not srv.alive(time.monotonic(), 1.0)


def test_many_threads_of_clients_all_get_answers(tmp_path):
    """Concurrency smoke: 8 threads x 20 requests, every reply matches its request."""
    path = str(tmp_path / "s.sock")
    errors = []

    def worker():
        try:
            with JsonLineClient(path, timeout=10.0) as c:
                for _ in range(20):
                    assert c.request({"cmd": "status"}) == {"cmd": "status", "ok": True}
        except Exception as err:  # noqa: BLE001 - reported below
            errors.append(err)

    with JsonLineServer(path, handler):
        ths = [threading.Thread(target=worker) for _ in range(8)]
        for t in ths:
            t.start()
        for t in ths:
            t.join(30.0)
    assert errors == []


def test_a_flood_of_commands_that_wait_for_the_loop_does_not_hold_a_new_estop_back(tmp_path):
    """Each command waits about one loop cycle in the handler (here 5 ms). With 10 clients sending
    20 each, a turn used to answer every ready line (4 per client, 40) before reading anything new;
    now a turn answers at most MAX_LINES_PER_TURN non-stop lines, so a new estop waits for at most
    two turns of those."""
    order = []
    started = threading.Event()

    def slow_handler(req):
        if req.get("cmd") == "hold":
            started.set()
            time.sleep(0.005)
        order.append(req["cmd"])
        return {"cmd": req["cmd"]}

    lim = Limits(client_rate=10000.0, client_burst=10000.0)
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, slow_handler, limits=lim, cpu_clock=lambda: 0.0):
        floods = [raw(path) for _ in range(10)]
        try:
            for f in floods:
                f.sendall(b'{"cmd": "hold"}\n' * 20)
            assert started.wait(5.0)
            with raw(path) as op:
                before = len(order)
                op.sendall(b'{"cmd": "estop"}\n')
                assert read_lines(op, 1, timeout=10.0) == [{"cmd": "estop", "ok": True}]
            i = order.index("estop")
            # the turn in progress, and at most one more whose events the selector lists first
            assert i - before <= 2 * ipc.MAX_LINES_PER_TURN + 1, (before, i)  # before: 40 lines a turn
        finally:
            for f in floods:
                f.close()
