"""JSON-lines over a Unix domain socket: the daemon's control socket and the emulator's status socket.

One request per line, one reply per line, each a JSON object. Replies carry ``"ok": true`` or
``"ok": false, "error": "..."``. The server runs in its own thread with a selector, serves many
clients at once, and never blocks the caller's real-time loop: the handler it calls must itself
be non-blocking (the daemon's handler reads a published status snapshot, or posts a command to
the loop's queue and waits for the loop's answer with a timeout).

No network port is ever opened: only a filesystem socket, mode 0660 by default.
"""

from __future__ import annotations

import contextlib
import json
import os
import selectors
import socket
import stat
import threading
from collections.abc import Callable
from typing import Any

from cpmctl.errors import CommandError, TransportError

Handler = Callable[[dict], dict]
MAX_LINE = 64 * 1024  # a request longer than this is refused and the connection closed


class SocketUnavailable(TransportError):
    """Nothing is listening at the socket path."""


class JsonLineServer:
    """Serve ``handler(request) -> reply`` on a Unix socket at ``path``."""

    def __init__(self, path: str, handler: Handler, mode: int = 0o660):
        self.path = path
        self.handler = handler
        self.mode = mode
        self._sel = selectors.DefaultSelector()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop_r, self._stop_w = os.pipe()
        self._bufs: dict[socket.socket, bytearray] = {}
        self.errors = 0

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
        sock.listen(16)
        sock.setblocking(False)
        self._sock = sock
        self._sel.register(sock, selectors.EVENT_READ, "accept")
        self._sel.register(self._stop_r, selectors.EVENT_READ, "stop")
        self._thread = threading.Thread(target=self._serve, name=f"ipc:{self.path}", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._thread is not None:
            os.write(self._stop_w, b"x")
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            for conn in list(self._bufs):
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
        while True:
            for key, _ in self._sel.select(timeout=1.0):
                if key.data == "stop":
                    return
                if key.data == "accept":
                    self._accept()
                else:
                    self._read(key.fileobj)  # type: ignore[arg-type]

    def _accept(self) -> None:
        assert self._sock is not None
        try:
            conn, _ = self._sock.accept()
        except BlockingIOError:
            return
        conn.setblocking(False)
        self._bufs[conn] = bytearray()
        self._sel.register(conn, selectors.EVENT_READ, "conn")

    def _drop(self, conn: socket.socket) -> None:
        self._bufs.pop(conn, None)
        with contextlib.suppress(KeyError, ValueError):
            self._sel.unregister(conn)
        conn.close()

    def _read(self, conn: socket.socket) -> None:
        try:
            chunk = conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            chunk = b""
        if not chunk:
            self._drop(conn)
            return
        buf = self._bufs[conn]
        buf.extend(chunk)
        while b"\n" in buf:
            line, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            self._reply(conn, self._handle_line(line))
        if len(buf) > MAX_LINE:
            self._reply(conn, {"ok": False, "error": f"request longer than {MAX_LINE} bytes"})
            self._drop(conn)

    def _handle_line(self, line: bytes) -> dict:
        if not line.strip():
            return {"ok": False, "error": "empty request"}
        try:
            req = json.loads(line)
        except (ValueError, UnicodeDecodeError) as err:
            return {"ok": False, "error": f"request is not valid JSON: {err}"}
        if not isinstance(req, dict):
            return {"ok": False, "error": "request must be a JSON object"}
        try:
            reply = self.handler(req)
        except CommandError as err:
            return {"ok": False, "error": str(err)}
        except Exception as err:  # noqa: BLE001 - a handler bug must not kill the server
            self.errors += 1
            return {"ok": False, "error": f"internal error: {type(err).__name__}: {err}"}
        reply.setdefault("ok", True)
        return reply

    def _reply(self, conn: socket.socket, reply: dict) -> None:
        data = (json.dumps(reply, default=_jsonable) + "\n").encode()
        try:
            conn.setblocking(True)
            conn.settimeout(1.0)
            conn.sendall(data)
        except OSError:
            self._drop(conn)
            return
        with contextlib.suppress(OSError):
            conn.setblocking(False)


def _jsonable(o: Any) -> Any:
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
            self._sock.connect(path)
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
