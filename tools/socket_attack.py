"""A hostile local client of the daemon's control socket (issue 11), run as its own process:

    python tools/socket_attack.py --socket /run/cpmctl/control.sock --seconds 4

For ``--seconds`` it does all of these at once, then prints one JSON line of what it sent:
  * 5 clients that flood ``status`` requests and never read a reply;
  * one deeply nested line, ``"[" * 60000`` (the line that killed the server thread);
  * 1100 idle connections (RLIMIT_NOFILE of THIS process is raised for them; the daemon keeps its own);
  * a flood of big-integer lines: just under 4 KiB of 400-digit integers each, as fast as it can,
    plus 64 KiB lines of digits on fresh connections.

Used by tools/attack_bench.py and tests/e2e/test_e2e_socket_attack.py. It never stops or resets the
arm itself; every request it sends is status or garbage.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import signal
import socket
import threading
import time

BIGINT_LINE = b"[" + b",".join([b"9" * 400] * 9) + b"]\n"  # 3.6 kB of big integers
HUGE_LINE = b"9" * 65536 + b"\n"  # over any max_line: refused, connection closed


def _connect(path: str) -> socket.socket | None:
    """A blocking connect (it waits while the server's listen backlog is full)."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.connect(path)
    except OSError:
        s.close()
        return None
    s.settimeout(2.0)
    return s


class Attack:
    def __init__(self, path: str, idle: int = 1100, never_readers: int = 5, flooders: int = 2):
        self.path = path
        self.n_idle = idle
        self.n_never = never_readers
        self.n_flood = flooders
        self.stop = threading.Event()
        self.counts = {"idle_connected": 0, "idle_closed_by_server": 0, "never_reader_lines": 0,
                       "never_readers_dropped": 0, "bigint_lines": 0, "bigint_replies": 0, "huge_lines": 0,
                       "nested_reply": None, "reconnects": 0}
        self._threads: list[threading.Thread] = []
        self._idle: list[socket.socket] = []

    def start(self) -> Attack:
        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        want = min(hard, max(soft, self.n_idle + 256))
        if want > soft:
            resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
        targets = [self._nested, self._idle_conns, *[self._never_reader] * self.n_never,
                   *[self._bigint_flood] * self.n_flood, self._huge_lines]
        for t in targets:
            th = threading.Thread(target=t, daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def close(self) -> dict:
        self.stop.set()
        for th in self._threads:
            th.join(5.0)
        for s in self._idle:
            s.close()
        return self.counts

    # --- the parts -----------------------------------------------------------------------------
    def _nested(self) -> None:
        s = _connect(self.path)
        if s is None:
            return
        with s:
            try:
                s.sendall(b"[" * 60000 + b"\n")
                self.counts["nested_reply"] = s.recv(4096).decode(errors="replace").strip()[:200]
            except OSError as err:
                self.counts["nested_reply"] = f"{type(err).__name__}: {err}"

    def _idle_conns(self) -> None:
        for _ in range(self.n_idle):
            if self.stop.is_set():
                return
            s = _connect(self.path)
            if s is not None:
                self._idle.append(s)
                self.counts["idle_connected"] += 1
        for s in self._idle:
            s.setblocking(False)
            with contextlib.suppress(BlockingIOError):
                if s.recv(1) == b"":
                    self.counts["idle_closed_by_server"] += 1

    def _reconnecting(self, blocking: bool = False):
        """Fresh connections until ``stop`` (10 ms between failed connects); the caller closes each."""
        while not self.stop.is_set():
            s = _connect(self.path)
            if s is None:
                time.sleep(0.01)
                continue
            if not blocking:
                s.setblocking(False)
            yield s

    def _never_reader(self) -> None:
        line = b'{"cmd": "status"}\n'
        for s in self._reconnecting():
            try:
                while not self.stop.is_set():
                    try:
                        s.send(line * 64)
                        self.counts["never_reader_lines"] += 64
                    except BlockingIOError:
                        time.sleep(0.005)
            except OSError:  # dropped by the server: come back
                self.counts["never_readers_dropped"] += 1
            finally:
                s.close()

    def _bigint_flood(self) -> None:
        for s in self._reconnecting():
            try:
                while not self.stop.is_set():
                    try:
                        s.send(BIGINT_LINE)
                        self.counts["bigint_lines"] += 1
                    except BlockingIOError:
                        time.sleep(0.001)
                    try:
                        data = s.recv(65536)
                        if not data:
                            break
                        self.counts["bigint_replies"] += data.count(b"\n")
                    except BlockingIOError:
                        pass
            except OSError:
                pass
            finally:
                s.close()
                self.counts["reconnects"] += 1

    def _huge_lines(self) -> None:
        for s in self._reconnecting(blocking=True):
            with s:
                try:
                    s.sendall(HUGE_LINE)
                    s.recv(4096)
                    self.counts["huge_lines"] += 1
                except OSError:
                    pass
            time.sleep(0.002)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--socket", required=True)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--idle", type=int, default=1100)
    a = ap.parse_args()
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())  # SIGTERM ends the attack early, with the report
    attack = Attack(a.socket, idle=a.idle).start()
    done.wait(a.seconds)
    print(json.dumps(attack.close()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
