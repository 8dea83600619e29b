"""JSON-lines over a Unix domain socket: the daemon's control socket and the emulator's status socket.

One request per line, one reply per line, each a JSON object. Replies carry ``"ok": true`` or
``"ok": false, "error": "..."``. The server runs in its own thread with a selector, serves many
clients at once, and never blocks the caller's real-time loop: the handler it calls must itself
be non-blocking (the daemon's handler reads a published status snapshot, or posts a command to
the loop's queue and waits for the loop's answer with a timeout). Its bounds (connections,
output buffers, line size and shape, rates) are :class:`cpmctl.ipc_guard.Limits`; see
docs/control-socket.md.

No network port is ever opened: only a filesystem socket, mode 0660 by default.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import selectors
import socket
import stat
import threading
import time
from collections.abc import Callable
from typing import Any

from cpmctl.errors import CommandError, TransportError
from cpmctl.ipc_guard import CpuBudget, Limits, TokenBucket, check_line, is_stop_line

log = logging.getLogger("cpmctl.ipc")

Handler = Callable[[dict], "dict | bytes"]  # bytes: a reply already serialised (one JSON object, no newline)
LISTEN_BACKLOG = 128  # pending connects the kernel holds while the thread is busy
ACCEPT_BATCH = 16  # accepts per turn (< max_clients: a new client is read before it could be shed)
ACCEPT_BACKOFF = 0.05  # s: accept paused after an error it could not shed its way out of
HEARTBEAT_EVERY = 0.1  # s: the longest select wait, so the heartbeat moves while idle
GIL_GATE_WAIT = 0.002  # s: the longest wait for the gate (a cycle is ~0.2 ms; a stuck loop must not stop us)
MAX_THROTTLE = 0.01  # s: in CPU debt the thread sleeps up to this per turn (an estop waits at most that)
MIN_PAUSE = 0.01  # s: a rate-paused client is read again no sooner (fewer wake-ups, fewer GIL hand-offs)
LINES_PER_TURN = 4  # lines answered per connection per turn; the rest wait for the next turn
MAX_LINES_PER_TURN = 16  # lines per turn over all connections (each may wait ~1 cycle for the loop),
# so a turn, and a new estop's wait for it, stays short; exact stop / estop lines are not counted


class SocketUnavailable(TransportError):
    """Nothing is listening at the socket path."""


class _Conn:
    """One client: its socket, input and output buffers, rate bucket and bookkeeping."""

    __slots__ = ("sock", "inbuf", "outbuf", "bucket", "opened", "active", "paused_until", "closing", "events")

    def __init__(self, sock: socket.socket, bucket: TokenBucket, now: float):
        self.sock = sock
        self.inbuf = bytearray()
        self.outbuf = bytearray()
        self.bucket = bucket
        self.opened = now
        self.active = now  # last request or connect
        self.paused_until: float | None = None  # reading paused by the rate limit until then
        self.closing = False  # drop once the output is sent
        self.events = 0  # what the selector watches now


class JsonLineServer:
    """Serve ``handler(request) -> reply`` on a Unix socket at ``path``, within ``limits``.

    One thread, one selector, non-blocking sockets both ways. What it guarantees:
      * every exception is contained: per request (an error reply), per connection (that one is
        dropped) and per loop turn (counted in ``errors``, logged, the server goes on);
      * at most ``limits.max_clients`` connections: a new one sheds the oldest idle one, so a new
        ``estop`` always gets in; EMFILE in accept sheds too, or backs off 50 ms, never ends the thread;
      * a reply is queued in a bounded per-client buffer and sent as the client reads: a client
        that never reads is dropped when its buffer is full, and never delays anyone else;
      * each line is checked by :func:`cpmctl.ipc_guard.check_line` before ``json.loads``;
      * a per-connection token bucket: a client over its rate is not read until it has a token
        again (backpressure, not refusal; exact ``estop`` / ``stop`` lines skip it); at most
        LINES_PER_TURN lines per connection and MAX_LINES_PER_TURN in all per turn (a command
        waits about one loop cycle, so a turn stays short); and a CPU budget for the thread (each turn's
        ``thread_time`` is charged): in debt it sleeps up to 10 ms after each turn, so its share of
        the GIL stays near ``limits.cpu_share`` while every client, and a new estop first of all
        (one turn away), is still served;
      * ``heartbeat`` is the monotonic time of the thread's last turn (at least every 0.1 s unless a
        handler is running): :meth:`alive` tells a watchdog whether the command path still turns.
    """

    def __init__(self, path: str, handler: Handler, mode: int = 0o660, limits: Limits | None = None,
                 clock: Callable[[], float] = time.monotonic, cpu_clock: Callable[[], float] = time.thread_time,
                 gate: threading.Event | None = None):
        self.path = path
        self.handler = handler
        self.mode = mode
        self.limits = limits or Limits()
        self.clock = clock
        self.cpu_clock = cpu_clock
        self.gate = gate  # cleared while the caller's real-time cycle runs: work waits for it (GIL_GATE_WAIT)
        self._sel = selectors.DefaultSelector()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop_r, self._stop_w = os.pipe()
        self._conns: dict[socket.socket, _Conn] = {}
        self._paused: set[_Conn] = set()
        self._accept_resume: float | None = None  # accept backed off (EMFILE) until then
        self._stopping = False
        self._turn_lines = 0  # non-stop lines answered in this turn
        self._budget: CpuBudget | None = None
        self.heartbeat = clock()
        self.errors = 0  # handler bugs and contained server errors
        self.counters = {"accepted": 0, "shed": 0, "dropped_slow": 0, "refused_lines": 0, "rate_paused": 0,
                         "accept_errors": 0, "server_errors": 0, "throttled_turns": 0}

    def start(self) -> JsonLineServer:
        if os.path.exists(self.path) or os.path.islink(self.path):
            st = os.lstat(self.path)
            if not stat.S_ISSOCK(st.st_mode):
                raise TransportError(f"{self.path}: exists and is not a socket; refusing to replace it")
            if _is_listening(self.path):
                raise TransportError(f"{self.path}: another process is already serving this socket")
            os.unlink(self.path)  # a stale socket from a dead process
        parent = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(parent):
            raise TransportError(f"{self.path}: directory {parent} does not exist")
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(self.path)
        except OSError as err:
            sock.close()
            raise TransportError(f"{self.path}: cannot bind control socket: {err.strerror}") from None
        os.chmod(self.path, self.mode)
        sock.listen(LISTEN_BACKLOG)
        sock.setblocking(False)
        self._sock = sock
        lim = self.limits
        self._budget = CpuBudget(lim.cpu_share, lim.cpu_burst, self.clock())
        self._sel.register(sock, selectors.EVENT_READ, "accept")
        self._sel.register(self._stop_r, selectors.EVENT_READ, "stop")
        self.heartbeat = self.clock()
        self._thread = threading.Thread(target=self._serve, name=f"ipc:{self.path}", daemon=True)
        self._thread.start()
        return self

    def alive(self, now: float, timeout: float) -> bool:
        """The server thread runs and turned within ``timeout`` s of ``now`` (its clock)."""
        th = self._thread
        return th is not None and th.is_alive() and now - self.heartbeat <= timeout

    def status(self) -> dict:
        return {"clients": len(self._conns), "max_clients": self.limits.max_clients, "errors": self.errors,
                **self.counters}

    def close(self) -> None:
        if self._thread is not None:
            os.write(self._stop_w, b"x")
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            for conn in list(self._conns.values()):
                self._drop(conn)
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(self._sock)
            self._sock.close()
            self._sock = None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
        for fd in (self._stop_r, self._stop_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._sel.close()

    def __enter__(self) -> JsonLineServer:
        return self.start() if self._thread is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the server thread ---------------------------------------------------------------------
    def _serve(self) -> None:
        cpu = self.cpu_clock
        while not self._stopping:
            self.heartbeat = self.clock()
            t_cpu = cpu()
            try:
                self._turn()
                self._throttle(cpu() - t_cpu)
            except Exception:  # noqa: BLE001 - contained: the command path must outlive any bug
                self.errors += 1
                self.counters["server_errors"] += 1
                log.exception("control socket: error in the server loop (contained)")
                time.sleep(0.01)  # no busy loop if it repeats

    def _throttle(self, cost: float) -> None:
        """Charge this turn's CPU time; in debt, give the GIL and the CPU away for a while."""
        budget = self._budget
        budget.charge(cost)
        wait = budget.debt_time(self.clock())
        if wait > 0.0:
            self.counters["throttled_turns"] += 1
            time.sleep(min(wait, MAX_THROTTLE))

    def wait_gate(self) -> None:
        """Wait (without holding the GIL) while the real-time cycle runs or is about to (the loop closes
        the gate loop.quiet_us before each deadline), so this thread does not
        contend for the GIL inside the cycle: it runs in the gaps between cycles. A handler whose
        reply takes several steps calls it between them (ControlServer's status)."""
        gate = self.gate
        if gate is not None and not gate.is_set():
            gate.wait(GIL_GATE_WAIT)

    def _turn(self) -> None:
        self._turn_lines = 0
        now = self.clock()
        timeout = HEARTBEAT_EVERY
        for c in self._paused:
            timeout = min(timeout, max(0.0, c.paused_until - now))
        if self._accept_resume is not None:
            timeout = min(timeout, max(0.0, self._accept_resume - now))
        events = self._sel.select(timeout=timeout)
        self.wait_gate()
        for key, mask in events:
            if key.data == "stop":
                self._stopping = True
                return
            if key.data == "accept":
                self._accept_some()
                continue
            conn: _Conn = key.data
            if conn.sock in self._conns:  # else dropped earlier in this turn
                self._contained(self._on_event, conn, mask)
        now = self.clock()
        if self._accept_resume is not None and now >= self._accept_resume:
            self._accept_resume = None
            self._sel.register(self._sock, selectors.EVENT_READ, "accept")
        for c in [c for c in self._paused if c.paused_until <= now]:
            self._paused.discard(c)
            c.paused_until = None
            if c.sock in self._conns:
                self._contained(self._resume, c)

    def _contained(self, fn, conn: _Conn, *args) -> None:
        """``fn(conn, *args)``; an exception ends that connection only."""
        try:
            fn(conn, *args)
        except Exception:  # noqa: BLE001 - one connection's trouble ends that connection only
            self.errors += 1
            self.counters["server_errors"] += 1
            log.exception("control socket: dropping a client after an error (contained)")
            self._drop(conn)

    def _on_event(self, conn: _Conn, mask: int) -> None:
        if mask & selectors.EVENT_WRITE:
            self._flush(conn)
        if mask & selectors.EVENT_READ and conn.sock in self._conns:
            self._read(conn)

    def _resume(self, conn: _Conn) -> None:
        self._process(conn)
        if conn.sock in self._conns:  # _process may have dropped it
            self._watch(conn)

    def _accept_some(self) -> None:
        assert self._sock is not None
        for _ in range(ACCEPT_BATCH):  # a batch < max_clients: a new client is read before it can be shed
            try:
                sock, _ = self._sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as err:
                self.counters["accept_errors"] += 1
                if err.errno in (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM) and self._shed():
                    continue  # a descriptor is free again: try once more
                log.warning("control socket: accept failed (%s); backing off %g s", err.strerror, ACCEPT_BACKOFF)
                self._sel.unregister(self._sock)
                self._accept_resume = self.clock() + ACCEPT_BACKOFF
                return
            if len(self._conns) >= self.limits.max_clients:
                self._shed()
            now = self.clock()
            sock.setblocking(False)
            lim = self.limits
            conn = _Conn(sock, TokenBucket(lim.client_rate, lim.client_burst, now), now)
            self._conns[sock] = conn
            self.counters["accepted"] += 1
            self._watch(conn)

    def _shed(self) -> bool:
        """Close the least recently active idle connection (or, if none is idle, the least recently
        active one). False if there is none."""
        if not self._conns:
            return False
        conns = list(self._conns.values())
        idle = [c for c in conns if not c.outbuf and not c.inbuf]
        victim = min(idle or conns, key=lambda c: c.active)
        self.counters["shed"] += 1
        self._drop(victim)
        return True

    def _watch(self, conn: _Conn) -> None:
        """Register what the selector must watch for ``conn`` now."""
        ev = 0
        if conn.paused_until is None and not conn.closing:
            ev |= selectors.EVENT_READ
        if conn.outbuf:
            ev |= selectors.EVENT_WRITE
        if ev == conn.events:
            return
        if conn.events == 0:
            self._sel.register(conn.sock, ev, conn)
        elif ev == 0:
            self._sel.unregister(conn.sock)
        else:
            self._sel.modify(conn.sock, ev, conn)
        conn.events = ev

    def _drop(self, conn: _Conn) -> None:
        self._conns.pop(conn.sock, None)
        self._paused.discard(conn)
        if conn.events:
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._sel.unregister(conn.sock)
            conn.events = 0
        with contextlib.suppress(OSError):
            conn.sock.close()

    def _read(self, conn: _Conn) -> None:
        try:
            chunk = conn.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            chunk = b""
        if not chunk:
            self._drop(conn)
            return
        conn.inbuf += chunk
        conn.active = self.clock()
        self._process(conn)
        if conn.sock in self._conns:
            self._watch(conn)

    def _process(self, conn: _Conn) -> None:
        """Answer up to LINES_PER_TURN complete lines of ``conn``'s buffer while its rate allows;
        the rest wait for a later turn (so one turn's work, and an estop's wait, stay bounded)."""
        buf = conn.inbuf
        done = 0
        while conn.sock in self._conns and not conn.closing:
            i = buf.find(b"\n")
            if i < 0:
                if len(buf) > self.limits.max_line:
                    self.counters["refused_lines"] += 1
                    self._send(conn, {"ok": False, "kind": "invalid",
                                      "error": f"request longer than {self.limits.max_line} bytes"})
                    conn.closing = True  # the rest of that line is not worth reading
                    buf.clear()
                    if not conn.outbuf:
                        self._drop(conn)
                return
            now = self.clock()
            if done >= LINES_PER_TURN:
                self._pause(conn, now)  # next turn
                return
            line = bytes(buf[:i])
            self.wait_gate()
            if not is_stop_line(line):
                if self._turn_lines >= MAX_LINES_PER_TURN:
                    self._pause(conn, now)  # this turn is full: next turn
                    return
                if not conn.bucket.available(now):
                    self.counters["rate_paused"] += 1
                    self._pause(conn, max(conn.bucket.ready_at(now), now + MIN_PAUSE))
                    return
                conn.bucket.spend()
                self._turn_lines += 1
            del buf[: i + 1]
            done += 1
            self._send(conn, self._handle_line(line))

    def _pause(self, conn: _Conn, until: float) -> None:
        """Stop reading ``conn`` until ``until`` (its buffered lines are answered then)."""
        conn.paused_until = until
        self._paused.add(conn)

    def _handle_line(self, line: bytes) -> dict | bytes:
        if not line.strip():
            return {"ok": False, "error": "empty request"}
        why = check_line(line, self.limits)
        if why is not None:
            self.counters["refused_lines"] += 1
            return {"ok": False, "kind": "invalid", "error": why}
        try:
            req = json.loads(line)
        except Exception as err:  # noqa: BLE001 - any parse failure is the client's: ValueError, UnicodeError, ...
            return {"ok": False, "error": f"request is not valid JSON: {err}"}
        if not isinstance(req, dict):
            return {"ok": False, "error": "request must be a JSON object"}
        try:
            reply = self.handler(req)
        except CommandError as err:
            return {"ok": False, "error": str(err)}
        except Exception as err:  # noqa: BLE001 - a handler bug must not kill the server
            self.errors += 1
            log.exception("control socket: handler error (contained)")
            return {"ok": False, "error": f"internal error: {type(err).__name__}: {err}"}
        if isinstance(reply, bytes):
            return reply
        reply.setdefault("ok", True)
        return reply

    def _send(self, conn: _Conn, reply: dict | bytes) -> None:
        """Queue one reply; send what the socket takes now; drop a client whose queue is full."""
        try:
            if isinstance(reply, bytes):
                data = reply + b"\n"
            else:
                data = (json.dumps(reply, default=to_jsonable) + "\n").encode()
        except (TypeError, ValueError) as err:
            self.errors += 1
            data = (json.dumps({"ok": False, "error": f"internal error: reply not serialisable: {err}"}) +
                    "\n").encode()
        if len(conn.outbuf) + len(data) > self.limits.max_output:
            self.counters["dropped_slow"] += 1
            self._drop(conn)
            return
        conn.outbuf += data
        self._flush(conn)

    def _flush(self, conn: _Conn) -> None:
        out = conn.outbuf
        while out:
            try:
                n = conn.sock.send(out)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop(conn)
                return
            del out[:n]
        if not out and conn.closing:
            self._drop(conn)
            return
        self._watch(conn)


def to_jsonable(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _is_listening(path: str) -> bool:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.settimeout(0.2)
        s.connect(path)
        return True
    except OSError:
        return False
    finally:
        s.close()


class JsonLineClient:
    """A connection to a JsonLineServer; ``request(obj)`` sends one line and reads one reply."""

    def __init__(self, path: str, timeout: float = 2.0):
        self.path = path
        self.timeout = timeout
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.settimeout(timeout)
        try:
            self._connect(path, timeout)
        except FileNotFoundError:
            self._sock.close()
            raise SocketUnavailable(f"{path}: no such socket (is the daemon or emulator running?)") from None
        except ConnectionRefusedError:
            self._sock.close()
            raise SocketUnavailable(f"{path}: nothing is listening (stale socket?)") from None
        except OSError as err:
            self._sock.close()
            raise SocketUnavailable(f"{path}: cannot connect: {err.strerror or err}") from None
        self._buf = b""

    def _connect(self, path: str, timeout: float) -> None:
        """connect(); a Unix socket whose listen backlog is full answers EAGAIN at once instead of
        waiting (a busy or attacked server): retry until ``timeout``."""
        t_end = time.monotonic() + timeout
        while True:
            try:
                self._sock.connect(path)
                return
            except BlockingIOError:
                if time.monotonic() >= t_end:
                    raise OSError(errno.EAGAIN, f"listen backlog full for {timeout:g} s") from None
                time.sleep(0.005)

    def request(self, obj: dict) -> dict:
        try:
            self._sock.sendall((json.dumps(obj) + "\n").encode())
            while b"\n" not in self._buf:
                chunk = self._sock.recv(65536)
                if not chunk:
                    raise TransportError(f"{self.path}: connection closed by the server")
                self._buf += chunk
        except TimeoutError:
            raise TransportError(f"{self.path}: no reply within {self.timeout:g} s") from None
        except OSError as err:  # ECONNRESET, EPIPE: the server went away mid-request (e.g. it was killed)
            raise TransportError(f"{self.path}: connection lost: {err.strerror or err}") from None
        line, _, self._buf = self._buf.partition(b"\n")
        return json.loads(line)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> JsonLineClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def request(path: str, obj: dict, timeout: float = 2.0) -> dict:
    """One request, one reply, on a fresh connection."""
    with JsonLineClient(path, timeout) as c:
        return c.request(obj)
