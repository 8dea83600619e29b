"""Frames over a byte stream (UART, pty).

:class:`ByteStreamLink` is the receive loop any byte stream needs (wait for bytes, decode,
queue the frames); the slcan adapter's ASCII lines use it too. :class:`FramedStreamLink` adds
COBS + CRC framing from ``firmware_protocol.framing``; its subclasses provide the bytes:
``_read_bytes(timeout) -> bytes`` and ``_write_bytes(data)``.
Damaged input is dropped, counted by kind (``cobs_error``, ``crc_error``, ``short_frame``,
``bad_header``, ``oversize``, ``bytes_dropped``) and reception goes on with the next frame;
the counters are part of :attr:`Link.counters`.
"""

from __future__ import annotations

import time
from abc import abstractmethod
from collections import deque

from firmware_protocol import Frame, StreamDecoder, encode_serial_frame

from .base import Link
from .errors import LinkClosedError


class ByteStreamLink(Link):
    """A :class:`Link` that receives frames out of a byte stream: the wait-read-decode loop.

    Subclasses provide ``_read_bytes(timeout) -> bytes`` and ``_frames_from(data) -> list`` (the
    frames the bytes completed; a decoder keeps partial input between calls)."""

    def __init__(self, name: str):
        super().__init__(name)
        self._ready: deque[Frame] = deque()

    def _recv_impl(self, timeout: float | None) -> Frame | None:
        if self._ready:
            return self._ready.popleft()
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            data = self._read_bytes(remaining)
            if data:
                frames = self._frames_from(data)
                if frames:
                    self._ready.extend(frames)
                    return self._ready.popleft()
                continue
            if remaining is not None and remaining <= 0.0:
                return None

    def recv_ready(self, out: list, max_frames: int) -> None:
        """One read(2) for the cycle: the bytes the driver holds now, decoded; frames beyond
        ``max_frames``, or bytes that arrive after the read, wait for the next call. (The
        frame-by-frame poll of the base class ends with one more read that finds nothing.)"""
        if not self._is_open:
            raise LinkClosedError(self.name, "receive")
        ready = self._ready
        if self._held or ready:  # frames kept by await_frames, or left over: the general path
            super().recv_ready(out, max_frames)
            return
        data = self._read_bytes(0.0)
        if not data:
            return
        ready.extend(self._frames_from(data))
        while ready and len(out) < max_frames:
            frame = ready.popleft()
            self._delivered(frame)
            out.append(frame)

    @abstractmethod
    def _read_bytes(self, timeout: float | None) -> bytes:
        """Bytes that arrived within ``timeout`` seconds (b"" if none)."""

    @abstractmethod
    def _frames_from(self, data: bytes) -> list[Frame]: ...


class FramedStreamLink(ByteStreamLink):
    """A :class:`Link` that carries COBS + CRC framed frames in a byte stream."""

    def __init__(self, name: str):
        super().__init__(name)
        self._decoder = StreamDecoder()

    @property
    def counters(self) -> dict[str, int]:
        out = dict(self._counters)
        for key, value in self._decoder.counters.items():
            if key != "frames":
                out[key] = value
        return out

    def _reset_stream(self) -> None:
        self._decoder = StreamDecoder()
        self._ready.clear()

    def _send_impl(self, frame: Frame) -> None:
        self._write_bytes(encode_serial_frame(frame))

    def _frames_from(self, data: bytes) -> list[Frame]:
        return self._decoder.feed(data)

    @abstractmethod
    def _write_bytes(self, data: bytes) -> None: ...
