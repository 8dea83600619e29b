"""Bounds a JSON-lines server applies to each request BEFORE it reaches :func:`json.loads`, and the
token buckets of its rate limits. Pure: no I/O, no clock of its own (the caller passes the time).

Why before ``json.loads``: the parse is one C call that holds the GIL for its whole duration, so
its cost is what the control loop in the same process may wait for. It is linear in the line's
length, but a line of big integers costs far more per byte (``int()`` of n digits is O(n^2)), and
deep nesting recurses until ``RecursionError``. Each bound below caps one of those before parsing:

* ``max_line``        bytes in one request line (a real request is < 200 bytes);
* ``max_brackets``    ``[`` and ``{`` outside strings in one line: an upper bound on the nesting
                      depth that costs one C-speed pass (a real request has one ``{``);
* ``max_digits``      the longest run of digits outside strings: bounds every integer's size
                      (no SI value a command takes needs more than 17 significant digits).

After parsing, what bounds the thread's share of the GIL is :class:`CpuBudget`: the server charges
each turn's CPU time (``time.thread_time``) and, in debt, answers only exact stop / estop lines.

See docs/control-socket.md for the value of each limit and why.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"')
_DIGIT_RUN = re.compile(rb"[0-9]+")
# exactly {"cmd": "estop"} or {"cmd": "stop"} (any spacing): the operator's way to stop the arm
# skips the rate limits (it is cheap to recognise, and the only line that must never wait).
_STOP_LINE = re.compile(rb'\s*\{\s*"cmd"\s*:\s*"(?:estop|stop)"\s*\}\s*')


@dataclass(frozen=True)
class Limits:
    """Every bound of one server (the daemon's come from config ``socket:``)."""

    max_line: int = 4096  # bytes per request line
    max_brackets: int = 16  # '[' + '{' outside strings per line (nesting bound)
    max_digits: int = 20  # longest digit run outside strings
    max_clients: int = 64  # open connections; the oldest idle one is shed for a new one
    max_output: int = 256 * 1024  # bytes queued for one client that does not read: then dropped
    client_rate: float = 100.0  # requests/s per connection (token bucket) ...
    client_burst: float = 50.0  # ... and its depth
    cpu_share: float = 0.02  # of one core: the server thread's CPU time, all clients together ...
    cpu_burst: float = 0.02  # s of CPU it may spend ahead of that share


def check_line(line: bytes, limits: Limits) -> str | None:
    """None if ``line`` may be parsed, else why not (one line, names the bound)."""
    if len(line) > limits.max_line:
        return f"request longer than {limits.max_line} bytes"
    bare = _STRINGS.sub(b'""', line) if b'"' in line else line
    n = bare.count(b"[") + bare.count(b"{")
    if n > limits.max_brackets:
        return f"request has {n} brackets ('[' or '{{'); at most {limits.max_brackets} are accepted (nesting bound)"
    if len(bare) > limits.max_digits:
        longest = max((len(m) for m in _DIGIT_RUN.findall(bare)), default=0)
        if longest > limits.max_digits:
            return f"request has a number of {longest} digits; at most {limits.max_digits} are accepted"
    return None


def is_stop_line(line: bytes) -> bool:
    """True for exactly ``{"cmd": "estop"}`` or ``{"cmd": "stop"}`` (these skip the rate limits)."""
    return _STOP_LINE.fullmatch(line) is not None


class _Refill:
    """A store of ``tokens`` that refills at ``rate`` per second up to ``burst``, full at ``now``."""

    __slots__ = ("rate", "burst", "tokens", "stamp")

    def __init__(self, rate: float, burst: float, now: float):
        self.rate = float(rate)
        self.burst = float(burst)
        self.tokens = float(burst)
        self.stamp = now

    def _fill(self, now: float) -> None:
        if now > self.stamp:
            self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.rate)
            self.stamp = now


class TokenBucket(_Refill):
    """``rate`` tokens per second, at most ``burst`` stored. ``take(now)`` spends one if there is one;
    ``available`` / ``spend`` do the same in two steps (to spend from two buckets or neither)."""

    __slots__ = ()

    EPS = 1e-9  # a token short by less than this (float round-off of the refill) counts as whole

    def available(self, now: float) -> bool:
        self._fill(now)
        return self.tokens >= 1.0 - self.EPS

    def spend(self) -> None:
        self.tokens = max(0.0, self.tokens - 1.0)

    def take(self, now: float) -> bool:
        if self.available(now):
            self.spend()
            return True
        return False

    def ready_at(self, now: float) -> float:
        """When one token will be available: ``now`` if one is, else strictly later than ``now``."""
        if self.available(now):
            return now
        return now + max((1.0 - self.tokens) / self.rate, 1e-6)


class CpuBudget(_Refill):
    """A token bucket of CPU seconds: refills at ``rate`` = the CPU share (s per s) up to ``burst`` s;
    ``charge(cost)`` spends (down to a debt of at most ``burst``, so recovery after an attack takes
    <= 2 burst / share)."""

    __slots__ = ()

    def available(self, now: float) -> bool:
        self._fill(now)
        return self.tokens > 0.0

    def charge(self, cost: float) -> None:
        self.tokens = max(-self.burst, self.tokens - max(0.0, cost))

    def debt_time(self, now: float) -> float:
        """Seconds until the budget is positive again (0 if it is)."""
        self._fill(now)
        return 0.0 if self.tokens > 0.0 else (1e-6 - self.tokens) / self.rate
