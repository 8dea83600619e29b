"""Telemetry: per-cycle records streamed off the hot path to CSV and MCAP.

The loop calls :meth:`TelemetryWriter.offer` with its cycle record. ``offer`` never blocks: it
writes the record's bytes (one :data:`~cpmctl.runtime.record.REC_BYTES` write, atomic because it
is below PIPE_BUF) to a non-blocking pipe. The pipe is the bounded queue (its kernel buffer is
sized to ``queue_size`` records); when it is full the record is dropped and ``dropped`` counts it.

Why a pipe to a writer PROCESS rather than a thread: formatting CSV and JSON is Python work that
would hold the GIL, and every millisecond the GIL is held is a millisecond the loop thread can
wake late. The writer process has its own interpreter, runs at normal (nice) priority, and, when
the daemon dies, reads to the end of the pipe and closes its files cleanly (the MCAP summary is
written), so the last seconds before a crash are on disk. ``lossless=True`` (experiments in lock
step) makes ``offer`` block instead of dropping.

Files (either or both):

* CSV with a header whose names carry the units (``t_s, ..., q1_rad, ..., u1_V``), the columns
  of :data:`cpmctl.runtime.record.COLUMNS`; open with numpy, pandas, a spreadsheet, PlotJuggler;
* MCAP (needs the optional ``foxglove-sdk`` package, ``pip install 'cpmctl[mcap]'``): every
  record on ``/cpm/cycle`` (JSON, schema :func:`cpmctl.runtime.record.json_schema`) plus the
  live bridge's channels (frames, scene, joint states, voltages, xi/eta, mode/fault log) and a
  metadata record with the version and the configs, see :mod:`cpmctl.foxglove.mcap_records`:
  Foxglove opens it with the shipped layout. Message log times are ``(t + epoch_offset_s)`` in
  ns: pass ``epoch_offset_s = time.time() - time.monotonic()`` when ``t`` is monotonic time, so
  the timeline shows wall-clock time.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import os
import select
import signal
import sys
import time
from pathlib import Path

import numpy as np

from cpmctl.errors import CpmError
from cpmctl.runtime import record as rec
from cpmctl.runtime.writer_process import PipeFedWriter, become_background, read_available, report_status

FORMATS = ("csv", "mcap")
POLL_PERIOD = 0.05  # s, the writer process takes what is queued this often
FLUSH_PERIOD = 0.5  # s, CSV flushed to the file this often
TOPIC = "/cpm/cycle"
_PIPE_BUF = getattr(select, "PIPE_BUF", 4096)
assert rec.REC_BYTES <= _PIPE_BUF, "a record must fit one atomic pipe write"


class TelemetryError(CpmError, OSError):
    """The telemetry writer could not start or its files could not be written."""


def mcap_available() -> bool:
    return importlib.util.find_spec("foxglove") is not None


def parse_formats(formats: str | tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """'csv', 'csv,mcap' or a sequence -> a tuple of known formats; TelemetryError otherwise."""
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    out = tuple(dict.fromkeys(f.strip().lower() for f in items if f.strip()))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise TelemetryError(f"telemetry formats must be some of {', '.join(FORMATS)}, got {formats!r}")
    if "mcap" in out and not mcap_available():
        raise TelemetryError("telemetry format 'mcap' needs the optional package foxglove-sdk: "
                             "pip install 'cpmctl[mcap]'")
    return out


def session_paths(
    directory: str | os.PathLike, formats: str | tuple[str, ...], now: dt.datetime | None = None, stem: str = "cpmctl"
) -> dict[str, Path]:
    """{'csv': <dir>/cpmctl-<UTC>.csv, 'mcap': ...} for the requested formats."""
    when = (now or dt.datetime.now(dt.timezone.utc)).astimezone(dt.timezone.utc)
    base = Path(directory) / f"{stem}-{when.strftime('%Y%m%dT%H%M%SZ')}"
    return {f: base.with_suffix(f".{f}") for f in parse_formats(formats)}


class TelemetryWriter(PipeFedWriter):
    """Streams cycle records to a writer process; see the module doc.

    >>> w = TelemetryWriter(csv_path="run.csv").start()   # doctest: +SKIP
    >>> w.offer(record)   # every cycle; True if queued, False if dropped
    >>> w.close()         # at shutdown: waits for the files to be complete
    """

    def __init__(
        self,
        *,
        csv_path: str | os.PathLike | None = None,
        mcap_path: str | os.PathLike | None = None,
        queue_size: int = 4096,
        decimation: int = 1,
        lossless: bool = False,
        epoch_offset_s: float = 0.0,
        topic: str = TOPIC,
        config_path: str | os.PathLike | None = None,
        max_file_bytes: int = 0,
    ):
        super().__init__()
        if csv_path is None and mcap_path is None:
            raise TelemetryError("telemetry: give csv_path and/or mcap_path")
        if mcap_path is not None and not mcap_available():
            raise TelemetryError("telemetry: MCAP output needs the optional package foxglove-sdk: "
                                 "pip install 'cpmctl[mcap]'")
        if queue_size < 1 or decimation < 1:
            raise TelemetryError(f"telemetry: queue_size and decimation must be >= 1, got {queue_size}, {decimation}")
        self.csv_path = None if csv_path is None else Path(csv_path)
        self.mcap_path = None if mcap_path is None else Path(mcap_path)
        self.queue_size = int(queue_size)
        self.decimation = int(decimation)
        self.lossless = bool(lossless)
        self.epoch_offset_s = float(epoch_offset_s)
        self.topic = topic
        self.config_path = None if config_path is None else str(config_path)  # MCAP: scene and metadata
        self.max_file_bytes = int(max_file_bytes)  # rotate a file at this size (0 = never)
        self.offered = 0  # records given to offer()
        self.queued = 0  # records written to the pipe
        self.dropped = 0  # records lost: queue full, or the writer gone
        self.bad_records = 0  # offers that were not a contiguous buffer (counted in dropped too)
        self.capacity_records = 0  # the pipe's real capacity in records (known after start)
        self._dead = False

    # --- lifecycle -----------------------------------------------------------------------------
    def start(self, timeout: float = 30.0) -> TelemetryWriter:
        """Spawn the writer; returns once it has opened its files (TelemetryError if it cannot)."""
        for p in (self.csv_path, self.mcap_path):
            if p is not None and not p.parent.is_dir():
                try:
                    p.parent.mkdir(parents=True, exist_ok=True)
                except OSError as err:
                    raise TelemetryError(f"telemetry: cannot create {p.parent}: {err.strerror or err}") from None
        args = ["--epoch-offset", repr(self.epoch_offset_s), "--topic", self.topic,
                "--max-bytes", str(self.max_file_bytes)]
        if self.csv_path is not None:
            args += ["--csv", str(self.csv_path)]
        if self.mcap_path is not None:
            args += ["--mcap", str(self.mcap_path)]
            if self.config_path is not None:
                args += ["--config", self.config_path]
        capacity = self._spawn(
            "from cpmctl.runtime.telemetry import writer_main; raise SystemExit(writer_main())", args,
            self.queue_size * rec.REC_BYTES, TelemetryError, "telemetry", "telemetry: writer failed to start",
            timeout)
        self.capacity_records = capacity // rec.REC_BYTES
        if not self.lossless:
            os.set_blocking(self._fd, False)
        return self

    def __enter__(self) -> TelemetryWriter:
        return self if self._fd is not None else self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the hot path ------------------------------------------------------------------------------
    def offer(self, record: np.ndarray) -> bool:
        """Queue one record (REC_LEN,) float64, C-contiguous. Never blocks (unless lossless)."""
        self.offered += 1
        if self.decimation > 1 and (self.offered - 1) % self.decimation:
            return False
        if self._fd is None:
            self.dropped += 1
            return False
        try:
            os.write(self._fd, record)  # the array's buffer, no copy
        except BlockingIOError:
            self.dropped += 1
            return False
        except OSError:  # EPIPE: the writer died; keep counting, never raise into the loop
            self.dropped += 1
            self._dead = True
            return False
        except (BufferError, TypeError, ValueError):  # not a contiguous float64 record: a caller bug
            self.dropped += 1
            self.bad_records += 1
            return False
        self.queued += 1
        return True

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None and not self._dead

    def status(self) -> dict:
        return {
            "offered": self.offered,
            "queued": self.queued,
            "dropped": self.dropped,
            "capacity_records": self.capacity_records,
            "alive": self.alive,
            "csv": None if self.csv_path is None else str(self.csv_path),
            "mcap": None if self.mcap_path is None else str(self.mcap_path),
        }


# --- the writer process ------------------------------------------------------------------------------
def previous_path(path: str) -> str:
    """Where a rotated file goes: ``run.csv`` -> ``run.1.csv`` (one older generation is kept)."""
    p = Path(path)
    return str(p.with_name(f"{p.stem}.1{p.suffix}"))


class _Sinks:
    """The files: CSV text and/or an MCAP writer. Pure file I/O over record.py's formatting.

    With ``max_bytes`` > 0 a file that reaches that size is rotated: it becomes ``<stem>.1<ext>``
    (replacing the older one) and a new file starts, so each format holds at most ~2 * max_bytes
    on disk (without a bound, CSV at 1 kHz is ~389 bytes a row: ~34 GB a day)."""

    def __init__(self, csv_path: str | None, mcap_path: str | None, epoch_offset_s: float, topic: str,
                 config: str | None = None, max_bytes: int = 0):
        self.rows = 0
        self.rotations = 0
        self.max_bytes = max_bytes
        self._paths = (csv_path, mcap_path)
        self._topic = topic
        self._config = config
        self._epoch_offset_s = epoch_offset_s
        self._open()

    def _open(self) -> None:
        csv_path, mcap_path = self._paths
        self._csv = None
        self._mcap = None
        if csv_path:
            self._csv = open(csv_path, "w", encoding="ascii", newline="")  # noqa: SIM115 - closed in close()
            self._csv.write(rec.csv_header())
        if mcap_path:
            from cpmctl.foxglove.mcap_records import McapRecordWriter

            self._mcap = McapRecordWriter(mcap_path, self._config, source="daemon telemetry",
                                          epoch_offset_s=self._epoch_offset_s)

    def write(self, rows: np.ndarray) -> None:
        if self._csv is not None:
            self._csv.write(rec.csv_rows(rows))
        if self._mcap is not None:
            self._mcap.write(rows)
        self.rows += rows.shape[0]
        if self.max_bytes and self.size() >= self.max_bytes:
            self.rotate()

    def size(self) -> int:
        """Bytes in the largest current file (MCAP: what the writer has put on disk so far)."""
        n = 0
        if self._csv is not None:
            n = self._csv.tell()
        if self._mcap is not None:
            n = max(n, os.path.getsize(self._paths[1]))
        return n

    def rotate(self) -> None:
        self.close()
        for p in self._paths:
            if p:
                os.replace(p, previous_path(p))
        self.rotations += 1
        self._open()

    def flush(self) -> None:
        if self._csv is not None:
            self._csv.flush()

    def close(self) -> None:
        if self._csv is not None:
            self._csv.close()
        if self._mcap is not None:
            self._mcap.close()


class _Stop(Exception):
    pass


def _on_sigterm(signum, frame):  # noqa: ARG001
    raise _Stop


def writer_main(argv: list[str] | None = None) -> int:
    """The writer process: read records from --fd until EOF, write them, close the files."""
    ap = argparse.ArgumentParser(prog="cpmctl-telemetry-writer")
    ap.add_argument("--fd", type=int, required=True)
    ap.add_argument("--status-fd", type=int, required=True)
    ap.add_argument("--csv")
    ap.add_argument("--mcap")
    ap.add_argument("--epoch-offset", type=float, default=0.0)
    ap.add_argument("--topic", default=TOPIC)
    ap.add_argument("--config")
    ap.add_argument("--max-bytes", type=int, default=0)
    a = ap.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the daemon, which closes the pipe
    signal.signal(signal.SIGTERM, _on_sigterm)
    become_background()
    try:
        sinks = _Sinks(a.csv, a.mcap, a.epoch_offset, a.topic, a.config, a.max_bytes)
    except (OSError, ImportError, CpmError) as err:
        report_status(a.status_fd, f"cannot open output: {err}")
        return 2
    report_status(a.status_fd)
    # Poll at POLL_PERIOD instead of blocking in read(): a blocked reader would be woken by every
    # record (1000 context switches a second, each one a chance to delay the loop on a small
    # machine); polling takes them in batches. The pipe holds seconds of records.
    os.set_blocking(a.fd, False)
    buf = bytearray()
    last_flush = time.monotonic()
    code = 0
    eof = False
    try:
        while not eof:
            time.sleep(POLL_PERIOD)
            eof = read_available(a.fd, buf)
            n = len(buf) // rec.REC_BYTES
            if n:
                rows = np.frombuffer(bytes(buf[: n * rec.REC_BYTES]), dtype=np.float64).reshape(n, rec.REC_LEN)
                del buf[: n * rec.REC_BYTES]
                sinks.write(rows)
            now = time.monotonic()
            if now - last_flush > FLUSH_PERIOD:
                sinks.flush()
                last_flush = now
    except _Stop:
        pass
    except OSError as err:
        print(f"cpmctl telemetry writer: {err}", file=sys.stderr)
        code = 1
    finally:
        sinks.close()
    return code
