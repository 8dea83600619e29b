"""A byte stream cut at a one-byte delimiter into records of bounded length. Pure, no I/O.

Shared by the serial framing (records between 0x00 delimiters, :mod:`.framing`) and the slcan
adapter's command lines (records ending in CR, :mod:`cpmctl.transport.slcan_adapter`): each
feeds the bytes it received and acts on the events, in stream order.

A record that would grow past ``max_len`` bytes is dropped whole: one ``OVERLONG`` event (with
the bytes held so far plus the new ones), ``DROPPED`` for each further piece of it, and
``END_OVERLONG`` at the delimiter that ends it; the next record starts clean after it.
"""

from __future__ import annotations

from collections.abc import Iterator

RECORD = 0  # value: the record's bytes (may be empty: two delimiters in a row)
OVERLONG = 1  # value: the bytes dropped with it (held + new)
DROPPED = 2  # value: more bytes of an overlong record, dropped
END_OVERLONG = 3  # value: None; the delimiter ending an overlong record


class DelimitedSplitter:
    """Holds the undelimited tail between calls of :meth:`split`."""

    __slots__ = ("_delimiter", "max_len", "_buf", "_skipping")

    def __init__(self, delimiter: int, max_len: int):
        if not 0 <= delimiter <= 0xFF:
            raise ValueError(f"delimiter must be one byte value 0..255, got {delimiter!r}")
        self._delimiter = bytes([delimiter])
        self.max_len = int(max_len)
        self._buf = bytearray()
        self._skipping = False

    @property
    def pending(self) -> int:
        """Bytes held of a record not yet delimited."""
        return len(self._buf)

    def split(self, data: bytes) -> Iterator[tuple[int, bytes | int | None]]:
        """The (event, value) pairs the bytes ``data`` complete, in stream order."""
        start = 0
        n = len(data)
        while start < n:
            end = data.find(self._delimiter, start)
            part = data[start:] if end < 0 else data[start:end]
            if self._skipping:
                if part:
                    yield DROPPED, len(part)
            elif len(self._buf) + len(part) > self.max_len:
                yield OVERLONG, len(self._buf) + len(part)
                self._buf.clear()
                self._skipping = True
            else:
                self._buf += part
            if end < 0:
                return
            if self._skipping:
                self._skipping = False
                yield END_OVERLONG, None
            else:
                record = bytes(self._buf)
                self._buf.clear()
                yield RECORD, record
            start = end + 1
