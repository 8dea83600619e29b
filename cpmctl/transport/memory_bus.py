"""MemoryBus: a python-can bus whose nodes live in one thread of one process (lock-step runs).

What one node sends, every other node on the same channel has in its receive queue when
``send`` returns, in order; nothing is copied, locked or timed (python-can's ``virtual`` bus does
all three, so that threads may share it). Error frames pass like any message, so a
:class:`~cpmctl.transport.CanLink` on it reports them as it does on a real bus. Both ends of
the ``memory`` transport (:mod:`cpmctl.transport.kinds`) are CanLinks over a MemoryBus.

One thread only: a MemoryBus must not be used from two threads (use ``virtual`` for that).
"""

from __future__ import annotations

from collections import deque

import can

_CHANNELS: dict[str, list[MemoryBus]] = {}  # channel -> the open buses on it


class MemoryBus(can.BusABC):
    """A node on the in-memory channel ``channel``."""

    def __init__(self, channel: str, **kwargs):
        super().__init__(channel=channel, **kwargs)
        self.channel_info = f"memory channel {channel}"
        self._channel = channel
        self._rx: deque[can.Message] = deque()
        self._nodes = _CHANNELS.setdefault(channel, [])
        self._nodes.append(self)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info}: the bus is shut down")
        for node in self._nodes:
            if node is not self:
                node._rx.append(msg)  # the sender builds a new Message per frame (CanLink does)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # nothing can arrive while this thread waits: an empty queue is an answer at once
        if self._rx:
            return self._rx.popleft(), False
        if timeout is None:
            raise can.CanOperationError(f"{self.channel_info}: a receive without timeout would wait forever "
                                        "(one thread: nothing can arrive while it waits)")
        return None, False

    def shutdown(self) -> None:
        if not self._is_shutdown:
            self._nodes.remove(self)
            if not self._nodes:
                _CHANNELS.pop(self._channel, None)
        super().shutdown()
