"""The transport base class: a link that sends and receives :class:`Frame` objects.

A subclass implements four hooks: ``_open_impl``, ``_close_impl``, ``_send_impl(frame)`` and
``_recv_impl(timeout) -> Frame | None``. The base class owns the open/closed state, the
counters, argument checks and the registry of open links (tests use it to catch leaks).

Receive semantics: ``recv(timeout)`` returns the next frame, or ``None`` if none arrived
within ``timeout`` seconds (0: poll; None: wait forever). It raises only for real failures
(:class:`LinkBusError` for a counted bus event, :class:`LinkClosedError`). ``recv_or_raise``
turns the timeout into :class:`TransportTimeout`. One thread may send while another receives;
two threads must not receive on the same link.

Lock-step across processes (``await_frames``): the driver of the run blocks until the device's
reply to this cycle's command has arrived; the frames read meanwhile are kept, in order, for the
controller's own non-blocking receive (no wrapper link: the controller still reads this link).
"""

from __future__ import annotations

import math
import threading
import time
import weakref
from abc import ABC, abstractmethod
from collections import deque

from cpmctl.errors import TransportTimeout
from firmware_protocol import Frame

from .errors import LinkBusError, LinkClosedError

_OPEN_LINKS: weakref.WeakSet = weakref.WeakSet()
_OPEN_LOCK = threading.Lock()


class Link(ABC):
    """Base class of every transport. Use as a context manager: ``with CanLink(...) as link:``."""

    def __init__(self, name: str):
        self.name = name
        self._is_open = False
        self._counters: dict[str, int] = {"tx_frames": 0, "rx_frames": 0}
        self._held: deque[Frame] = deque()  # read by await_frames, not yet received
        # tap(frame, sent): sees every frame sent and received (cpmctl daemon --can-log); it must
        # not block (see cpmctl.transport.can_log)
        self.tap = None

    # --- public API ---------------------------------------------------------------------------
    def open(self) -> Link:
        """Open the link (idempotent). Raises :class:`LinkOpenError` naming the device."""
        if not self._is_open:
            self._open_impl()
            self._is_open = True
            with _OPEN_LOCK:
                _OPEN_LINKS.add(self)
        return self

    def close(self) -> None:
        """Close the link (idempotent)."""
        if not self._is_open:
            return
        self._is_open = False
        self._held.clear()
        with _OPEN_LOCK:
            _OPEN_LINKS.discard(self)
        self._close_impl()

    @property
    def is_open(self) -> bool:
        return self._is_open

    def send(self, frame: Frame) -> None:
        """Send one frame. Raises :class:`LinkBusError` (counted) if the bus or line refuses it."""
        if not self._is_open:
            raise LinkClosedError(self.name, "send")
        if type(frame) is not Frame:
            raise TypeError(f"{self.name}: send() takes a firmware_protocol.Frame, "
                            f"got {type(frame).__name__}")
        self._send_impl(frame)
        self._counters["tx_frames"] += 1
        if self.tap is not None:
            self.tap(frame, True)

    def recv(self, timeout: float | None = 0.0) -> Frame | None:
        """The next frame, or None if none arrived within ``timeout`` seconds."""
        if not self._is_open:
            raise LinkClosedError(self.name, "receive")
        if timeout is not None and not (timeout >= 0.0 and math.isfinite(timeout)):
            raise ValueError(f"{self.name}: recv timeout must be >= 0 s or None ({timeout!r})")
        frame = self._held.popleft() if self._held else self._recv_impl(timeout)
        if frame is not None:
            self._delivered(frame)
        return frame

    def recv_ready(self, out: list, max_frames: int) -> None:
        """Append to ``out`` the frames that have arrived, without waiting, at most ``max_frames``
        (the control cycle's read). Raises like :meth:`recv`; the frames appended before the error
        stay in ``out``. A subclass may fetch them in fewer system calls than one poll per frame."""
        for _ in range(max_frames):
            frame = self.recv(0.0)
            if frame is None:
                return
            out.append(frame)

    def _delivered(self, frame: Frame) -> None:
        """Count a received frame and show it to the tap."""
        self._counters["rx_frames"] += 1
        if self.tap is not None:
            self.tap(frame, False)

    def recv_or_raise(self, timeout: float) -> Frame:
        """The next frame; :class:`TransportTimeout` if none within ``timeout`` seconds."""
        frame = self.recv(timeout)
        if frame is None:
            raise TransportTimeout(f"{self.name}: no frame within {timeout:g} s")
        return frame

    def await_frames(self, can_ids, timeout: float) -> None:
        """Block until a frame of every id in ``can_ids`` has arrived since the last call (or
        :class:`TransportTimeout` after ``timeout`` s), keeping every frame read for the next
        ``recv`` calls, which return them first, in order (lock-step pacing, see above)."""
        if not self._is_open:
            raise LinkClosedError(self.name, "receive")
        missing = set(can_ids)
        deadline = time.monotonic() + timeout
        while missing:
            left = deadline - time.monotonic()
            if left <= 0.0:
                raise TransportTimeout(f"{self.name}: no frame {', '.join(hex(i) for i in sorted(missing))} "
                                       f"within {timeout:g} s")
            frame = self._recv_impl(left)
            if frame is not None:
                self._held.append(frame)
                missing.discard(frame.can_id)

    @property
    def counters(self) -> dict[str, int]:
        """A snapshot of the link's counters (frames and every error kind)."""
        return dict(self._counters)

    def __enter__(self) -> Link:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name} {'open' if self._is_open else 'closed'}>"

    @staticmethod
    def open_links() -> list[Link]:
        """Every link currently open in this process."""
        with _OPEN_LOCK:
            return list(_OPEN_LINKS)

    # --- helpers for subclasses ---------------------------------------------------------------
    def _count(self, key: str, n: int = 1) -> int:
        value = self._counters.get(key, 0) + n
        self._counters[key] = value
        return value

    def _bus_error(self, kind: str, detail: str) -> LinkBusError:
        """Count one bus event of ``kind`` and return the error to raise."""
        return LinkBusError(self.name, kind, detail, self._count(kind))

    # --- hooks --------------------------------------------------------------------------------
    @abstractmethod
    def _open_impl(self) -> None: ...

    @abstractmethod
    def _close_impl(self) -> None: ...

    @abstractmethod
    def _send_impl(self, frame: Frame) -> None: ...

    @abstractmethod
    def _recv_impl(self, timeout: float | None) -> Frame | None: ...
