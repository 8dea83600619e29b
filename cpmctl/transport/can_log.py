"""`cpmctl daemon --can-log FILE`: every frame the link sends and receives, in a standard bus-log
file written by python-can's writers (``can.Logger`` picks by extension: ``.blf`` Vector binary,
``.asc`` Vector ASCII, ``.log`` candump, ``.csv``, ``.trc`` PCAN), opened by CANalyzer, SavvyCAN,
``python -m can.player`` or cantools with ``firmware_protocol/cpm.dbc``.

Off the hot path, like the telemetry: the link's tap (:meth:`CanLogWriter.offer`) packs each
frame into a buffer (no I/O) and hands a batch of :data:`BATCH` frames to a writer PROCESS
through a non-blocking pipe in one write; a full pipe drops the batch and counts it
(``dropped``), never blocks the loop. The writer process turns them into ``can.Message`` objects
(wall-clock timestamps, ``is_rx`` from the direction) and closes the file cleanly when the
daemon closes the pipe, or dies.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import struct
import time
from pathlib import Path

from cpmctl.errors import CommandError, TransportError
from cpmctl.runtime.writer_process import PipeFedWriter, read_available, report_status

# t [s, monotonic], CAN id, data length, 1 = sent by us, data (8 bytes, zero padded)
_REC = struct.Struct("<dIBB8s2x")
REC_BYTES = _REC.size  # 24
BATCH = 64  # frames per pipe write (~20 ms of a 1 kHz loop's 3 frames per cycle)
SUFFIXES = (".asc", ".blf", ".csv", ".log", ".trc")
POLL_PERIOD = 0.05


class CanLogError(TransportError):
    """The bus log could not be started or written."""


def check_path(path: str | os.PathLike) -> Path:
    """The log file's path, if python-can has a writer for its extension and its folder exists
    (CommandError otherwise: a usage error, exit 2)."""
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise CommandError(f"--can-log {p}: unknown log format {p.suffix or '(no extension)'!r}; "
                          f"use one of {', '.join(SUFFIXES)}")
    if not p.parent.is_dir():
        raise CommandError(f"--can-log {p}: directory {p.parent} does not exist")
    return p


class CanLogWriter(PipeFedWriter):
    """The loop side: ``offer(frame, sent)`` for every frame (the link's tap); ``close()`` at exit."""

    def __init__(self, path: str | os.PathLike, channel: str = "cpm", epoch_offset_s: float | None = None):
        super().__init__()
        self.path = check_path(path)
        self.channel = channel
        self.epoch_offset_s = time.time() - time.monotonic() if epoch_offset_s is None else epoch_offset_s
        self._buf = bytearray()
        self._n = 0
        self.offered = 0
        self.dropped = 0  # frames lost to a full pipe or a dead writer

    def start(self, timeout: float = 30.0) -> CanLogWriter:
        args = ["--out", str(self.path), "--channel", self.channel, "--epoch-offset", repr(self.epoch_offset_s)]
        self._spawn("from cpmctl.transport.can_log import writer_main; raise SystemExit(writer_main())", args,
                    1 << 20, CanLogError, "--can-log", f"--can-log {self.path}", timeout)
        os.set_blocking(self._fd, False)
        return self

    # --- the hot path ------------------------------------------------------------------------
    def offer(self, frame, sent: bool) -> None:
        """Queue one frame (a firmware_protocol.Frame). Never blocks, never raises."""
        self.offered += 1
        try:
            self._buf += _REC.pack(time.monotonic(), frame.can_id, len(frame.data), sent, bytes(frame.data))
        except (struct.error, TypeError):
            self.dropped += 1
            return
        self._n += 1
        if self._n >= BATCH:
            self._flush()

    def _flush(self) -> None:
        if not self._buf:
            return
        n = self._n
        data = bytes(self._buf)
        self._buf.clear()
        self._n = 0
        if self._fd is None:
            self.dropped += n
            return
        try:
            written = os.write(self._fd, data)
        except OSError:  # EAGAIN (full) or EPIPE (writer gone)
            self.dropped += n
            return
        if written < len(data):  # a partial write would misalign the stream: stop here
            self.dropped += n - written // REC_BYTES
            os.close(self._fd)
            self._fd = None

    def close(self, timeout: float = 30.0) -> int | None:
        self._flush()  # the last, partial batch
        return super().close(timeout)

    def status(self) -> dict:
        return {"file": str(self.path), "offered": self.offered, "dropped": self.dropped}


# --- the writer process ----------------------------------------------------------------------
def writer_main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="cpmctl-can-log-writer")
    ap.add_argument("--fd", type=int, required=True)
    ap.add_argument("--status-fd", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--channel", default="cpm")
    ap.add_argument("--epoch-offset", type=float, default=0.0)
    a = ap.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the daemon closes the pipe; then we finish
    with contextlib.suppress(OSError):
        os.nice(10)
    try:
        import can

        logger = can.Logger(a.out)
    except Exception as err:  # noqa: BLE001 - python-can raises ValueError, OSError, ImportError
        report_status(a.status_fd, f"cannot open: {err}")
        return 2
    report_status(a.status_fd)
    os.set_blocking(a.fd, False)
    buf = bytearray()
    eof = False
    try:
        while not eof:
            time.sleep(POLL_PERIOD)
            eof = read_available(a.fd, buf)
            n = len(buf) // REC_BYTES
            for i in range(n):
                t, can_id, dlc, sent, data = _REC.unpack_from(buf, i * REC_BYTES)
                logger(can.Message(timestamp=t + a.epoch_offset, arbitration_id=can_id, is_extended_id=False,
                                   dlc=dlc, data=data[:dlc], is_rx=not sent, channel=a.channel))
            del buf[: n * REC_BYTES]
    finally:
        logger.stop()
    return 0
