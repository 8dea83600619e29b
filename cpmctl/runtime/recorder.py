"""Flight recorder: a preallocated ring of the last seconds of cycle records, dumped on a fault.

The loop calls :meth:`FlightRecorder.push` every cycle (one row copy into the ring, no
allocation). On a fault it calls :meth:`FlightRecorder.trigger`: the ring keeps recording for
``post_seconds`` more (so the dump shows what followed: the ramp to 0 V), then the ring is copied
into a second preallocated buffer in the loop thread and a background thread writes the files.
:meth:`FlightRecorder.dump` writes synchronously (tests, shutdown). The one copy in the loop
thread costs about 0.3 ms for 5 s at 1 kHz (both buffers are pre-faulted), once per fault.

A dump is two files in ``<state_dir>/flight/``, named by the UTC time of the trigger and the
fault code, e.g. ``20251212T180512.123456Z-stale_encoder``:

* ``.npz``: ``records``, a NumPy structured array (:data:`cpmctl.runtime.record.RECORD_DTYPE`),
  oldest first -- ``numpy.load(path)["records"]["q"]``;
* ``.json``: the sidecar: reason, code, time, record count and span, the columns with units,
  and whatever ``extra`` the caller adds (e.g. the status snapshot). It is written last, so a
  dump is complete when its sidecar exists; :func:`list_dumps` lists sidecars.

``cpmctl recorder list | export DUMP --csv OUT`` reads them; export gives a CSV with the same
columns as the telemetry CSV. At most ``max_dumps`` dumps are kept (oldest deleted first).
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import logging
import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cpmctl.errors import CpmError
from cpmctl.runtime import record as rec

log = logging.getLogger("cpmctl.recorder")

DUMP_FORMAT = "cpmctl-flight-recorder/1"
FLIGHT_SUBDIR = "flight"


class RecorderError(CpmError, OSError):
    """A flight-recorder dump could not be written, found or read."""


@dataclass(frozen=True)
class DumpInfo:
    """One dump on disk (from its sidecar)."""

    name: str  # e.g. 20251212T180512.123456Z-stale_encoder
    npz: Path
    sidecar: Path
    meta: dict

    @property
    def reason(self) -> str:
        return str(self.meta.get("reason", ""))

    @property
    def code(self) -> str:
        return str(self.meta.get("code", ""))


def flight_dir(state_dir: str | os.PathLike) -> Path:
    return Path(state_dir) / FLIGHT_SUBDIR


def _safe_code(code: object) -> str:
    text = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(code)).strip("_.")
    return (text or "fault")[:48]


def _utc_stamp(when: dt.datetime) -> str:
    return when.astimezone(dt.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")


class FlightRecorder:
    """Ring buffer of the last ``seconds`` of records at ``rate_hz`` (or ``capacity`` records)."""

    def __init__(
        self,
        seconds: float = 5.0,
        rate_hz: float = 1000.0,
        *,
        capacity: int | None = None,
        state_dir: str | os.PathLike | None = None,
        post_seconds: float = 0.25,
        max_dumps: int = 50,
    ):
        if capacity is None:
            if not (seconds > 0 and rate_hz > 0):
                raise ValueError(f"seconds and rate_hz must be > 0, got {seconds}, {rate_hz}")
            capacity = int(round(seconds * rate_hz))
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if max_dumps < 1:
            raise ValueError(f"max_dumps must be >= 1, got {max_dumps}")
        self.capacity = int(capacity)
        self.state_dir = None if state_dir is None else Path(state_dir)
        self.post_cycles = max(0, min(self.capacity - 1, int(round(post_seconds * rate_hz))))
        self.max_dumps = max_dumps
        self._ring = _touched(self.capacity)
        self._frozen = _touched(self.capacity)  # the copy handed to the writer thread
        self._next = 0  # index of the next row to write
        self._count = 0  # rows held (<= capacity)
        self._pending: dict | None = None  # a triggered dump waiting for its post-fault rows
        self._post_left = 0
        self._job: tuple[Path, dict, int] | None = None  # (state_dir, meta, rows) for the writer thread
        self._wake = threading.Event()  # set: a job was handed over
        self._idle = threading.Event()  # set: no job is being written
        self._idle.set()
        self._writer: threading.Thread | None = None
        self.leftovers_removed = 0  # partial .tmp files of failed (or interrupted) dumps, deleted
        if self.state_dir is not None:
            self.leftovers_removed += remove_leftovers(self.state_dir)  # from a crash before this start
            self._start_writer()  # now, not on the fault cycle (starting a thread waits for it)
        self.dumps_written = 0
        self.dumps_skipped = 0  # triggers while a dump was still pending or being written
        self.last_dump: Path | None = None
        self.last_error = ""

    def __len__(self) -> int:
        return self._count

    def push(self, record: np.ndarray) -> None:
        """Copy one record (REC_LEN,) into the ring. Called by the loop every cycle."""
        self._ring[self._next] = record
        self._next = (self._next + 1) % self.capacity
        if self._count < self.capacity:
            self._count += 1
        if self._pending is not None:
            self._post_left -= 1
            if self._post_left <= 0:
                self._hand_off()

    def rows(self) -> np.ndarray:
        """A copy of the held records, oldest first, (n, REC_LEN)."""
        return self._ordered(self._ring).copy()

    def _ordered(self, ring: np.ndarray) -> np.ndarray:
        if self._count < self.capacity:
            return ring[: self._count]
        return np.concatenate([ring[self._next :], ring[: self._next]])

    def clear(self) -> None:
        self._next = self._count = 0

    # --- dumps -------------------------------------------------------------------------------
    def trigger(
        self, reason: str, code: object = "fault", *, extra: dict | None = None, now: dt.datetime | None = None
    ) -> Path | None:
        """Arm a dump for a fault: written after ``post_seconds`` more records, off the loop thread.

        Returns the path the ``.npz`` will have, or None when no state_dir is set or a dump is
        already pending (counted in ``dumps_skipped``: faults latch, the first one matters).
        """
        if self.state_dir is None:
            return None
        if self._pending is not None or not self._idle.is_set():
            self.dumps_skipped += 1
            return None
        when = now or dt.datetime.now(dt.timezone.utc)
        name = f"{_utc_stamp(when)}-{_safe_code(code)}"
        self._pending = {
            "name": name,
            "reason": str(reason),
            "code": str(code),
            "utc": when.isoformat(),
            "extra": dict(extra or {}),
        }
        self._post_left = self.post_cycles
        if self._post_left == 0:
            self._hand_off()
        return flight_dir(self.state_dir) / f"{name}.npz"

    def _hand_off(self) -> None:
        pending, self._pending = self._pending, None
        assert pending is not None
        n = self._count
        post = min(n, self.post_cycles - max(self._post_left, 0))  # rows recorded after the trigger
        pending["post_rows"] = post
        pending["trigger_index"] = n - post  # index of the first post-trigger row in the dump
        # copy in this thread (a memcpy of the ring) so the loop can go on writing its ring
        if n < self.capacity:
            self._frozen[:n] = self._ring[:n]
        else:
            k = self.capacity - self._next
            self._frozen[:k] = self._ring[self._next :]
            self._frozen[k:] = self._ring[: self._next]
        state_dir = self.state_dir
        assert state_dir is not None
        if self._writer is None:
            self._start_writer()
        self._job = (state_dir, pending, n)
        self._idle.clear()
        self._wake.set()

    def _start_writer(self) -> None:
        self._writer = threading.Thread(target=self._writer_main, name="flight-recorder", daemon=True)
        self._writer.start()

    def _writer_main(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            job, self._job = self._job, None
            if job is None:  # close()
                self._idle.set()
                return
            state_dir, meta, n = job
            try:
                self.last_dump = write_dump(state_dir, meta["name"], self._frozen[:n], meta, self.max_dumps)
                self.dumps_written += 1
                log.warning("flight recorder: %d records written to %s (%s)", n, self.last_dump, meta["reason"])
            except (OSError, CpmError) as err:
                self.last_error = str(err)
                log.error("flight recorder: dump %s failed: %s", meta["name"], err)
                self.leftovers_removed += remove_leftovers(state_dir)  # e.g. a partial .npz.tmp (disk full)
            finally:
                self._idle.set()

    def flush(self, timeout: float = 10.0) -> bool:
        """Write a pending dump now (without waiting for its post-fault rows) and wait for the writer."""
        if self._pending is not None:
            self._hand_off()
        return self._idle.wait(timeout)

    def close(self, timeout: float = 10.0) -> bool:
        """Flush, then end the writer thread."""
        done = self.flush(timeout)
        if self._writer is not None and done:
            self._job = None
            self._idle.clear()
            self._wake.set()
            self._writer.join(timeout)
            self._writer = None
            self._idle.set()
        return done

    def dump(
        self,
        reason: str,
        code: object = "fault",
        *,
        state_dir: str | os.PathLike | None = None,
        extra: dict | None = None,
        now: dt.datetime | None = None,
    ) -> Path:
        """Write the ring now, in the calling thread; returns the ``.npz`` path."""
        target = Path(state_dir) if state_dir is not None else self.state_dir
        if target is None:
            raise RecorderError("flight recorder: no state directory to dump into")
        when = now or dt.datetime.now(dt.timezone.utc)
        name = f"{_utc_stamp(when)}-{_safe_code(code)}"
        meta = {
            "reason": str(reason),
            "code": str(code),
            "utc": when.isoformat(),
            "extra": dict(extra or {}),
            "post_rows": 0,
            "trigger_index": self._count,
        }
        path = write_dump(target, name, self._ordered(self._ring), meta, self.max_dumps)
        self.dumps_written += 1
        self.last_dump = path
        return path

    def status(self) -> dict:
        return {
            "capacity": self.capacity,
            "held": self._count,
            "dumps_written": self.dumps_written,
            "dumps_skipped": self.dumps_skipped,
            "last_dump": None if self.last_dump is None else str(self.last_dump),
            "last_error": self.last_error,
            "leftovers_removed": self.leftovers_removed,
        }


def _touched(n: int) -> np.ndarray:
    """n records with every page written now, so the loop never takes a page fault on them
    (np.zeros maps zero pages lazily: the first copy into them would fault ~400 times per MB)."""
    rows = np.empty((n, rec.REC_LEN), dtype=np.float64)
    rows.fill(0.0)
    return rows


# --- files ---------------------------------------------------------------------------------------
def write_dump(state_dir: str | os.PathLike, name: str, rows: np.ndarray, meta: dict, max_dumps: int = 50) -> Path:
    """Write ``<state_dir>/flight/<name>.npz`` and its ``.json`` sidecar atomically; prune old dumps."""
    folder = flight_dir(state_dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecorderError(f"flight recorder: cannot create {folder}: {err.strerror or err}") from None
    rows = np.ascontiguousarray(rows, dtype=np.float64).reshape(-1, rec.REC_LEN)
    t = rows[:, rec.R_T]
    sidecar = {
        "format": DUMP_FORMAT,
        "name": name,
        **{k: v for k, v in meta.items() if k != "name"},
        "records": int(rows.shape[0]),
        "t_first_s": float(t[0]) if len(t) else None,
        "t_last_s": float(t[-1]) if len(t) else None,
        "columns": list(rec.COLUMNS),
        "units": list(rec.COLUMN_UNITS),
        "fields": [{"name": f.name, "width": f.width, "units": list(f.units), "doc": f.doc} for f in rec.FIELDS],
    }
    npz, js = folder / f"{name}.npz", folder / f"{name}.json"
    try:
        tmp = folder / f".{name}.npz.tmp"
        with open(tmp, "wb") as fh:
            np.savez(fh, records=rec.as_structured(rows))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, npz)
        tmpj = folder / f".{name}.json.tmp"
        tmpj.write_text(json.dumps(sidecar, indent=1, default=_jsonable) + "\n")
        os.replace(tmpj, js)
    except OSError as err:
        raise RecorderError(f"flight recorder: cannot write {npz}: {err.strerror or err}") from None
    prune(state_dir, max_dumps)
    return npz


def remove_leftovers(state_dir: str | os.PathLike) -> int:
    """Delete the ``.<name>.npz.tmp`` / ``.<name>.json.tmp`` a failed or interrupted dump left in
    ``<state_dir>/flight``; returns how many. Only the writer thread writes there, and it calls this
    when it is not writing, so no dump in progress is touched."""
    folder = flight_dir(state_dir)
    n = 0
    try:
        leftovers = [p for p in folder.glob(".*.tmp") if p.is_file()]
    except OSError:
        return 0
    for p in leftovers:
        try:
            p.unlink()
            n += 1
        except FileNotFoundError:
            pass
        except OSError as err:
            log.warning("flight recorder: cannot remove leftover %s: %s", p, err.strerror or err)
    if n:
        log.warning("flight recorder: removed %d leftover temporary file(s) in %s", n, folder)
    return n


def check_writable(state_dir: str | os.PathLike) -> Path:
    """Create ``<state_dir>/flight`` and write, sync and delete a probe file there; RecorderError
    naming the directory and the reason otherwise. Run at daemon start: a dump that fails at the
    first fault is the one that mattered."""
    folder = flight_dir(state_dir)
    probe = folder / f".write-probe-{os.getpid()}.tmp"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with open(probe, "wb") as fh:
            fh.write(b"cpmctl\n")
            fh.flush()
            os.fsync(fh.fileno())
        probe.unlink()
    except OSError as err:
        with contextlib.suppress(OSError):
            probe.unlink()
        raise RecorderError(f"state_dir {state_dir}: cannot write flight-recorder dumps in {folder}: "
                            f"{err.strerror or err}") from None
    return folder


def _jsonable(o: object) -> object:
    if hasattr(o, "tolist"):
        return o.tolist()  # type: ignore[union-attr]
    return str(o)


def list_dumps(state_dir: str | os.PathLike) -> list[DumpInfo]:
    """Complete dumps in ``<state_dir>/flight``, oldest first. Unreadable sidecars are skipped."""
    folder = flight_dir(state_dir)
    if not folder.is_dir():
        return []
    out = []
    for js in sorted(folder.glob("*.json")):
        if js.name.startswith("."):
            continue
        try:
            meta = json.loads(js.read_text())
        except (OSError, ValueError):
            log.warning("flight recorder: skipping unreadable sidecar %s", js)
            continue
        out.append(DumpInfo(js.stem, js.with_suffix(".npz"), js, meta))
    return out


def prune(state_dir: str | os.PathLike, max_dumps: int) -> int:
    """Delete the oldest dumps beyond ``max_dumps``; returns how many were deleted."""
    dumps = list_dumps(state_dir)
    extra = dumps[: max(0, len(dumps) - max_dumps)]
    for d in extra:
        for p in (d.sidecar, d.npz):  # sidecar first: a half-deleted dump is not listed
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
    return len(extra)


def find_dump(state_dir: str | os.PathLike | None, ref: str) -> Path:
    """A dump by path (``.npz`` or ``.json``) or by name (also a unique prefix) in the state dir."""
    p = Path(ref)
    if p.suffix in (".npz", ".json") and p.exists():
        return p.with_suffix(".npz")
    if state_dir is not None:
        names = [d for d in list_dumps(state_dir) if d.name == ref or d.name.startswith(ref)]
        exact = [d for d in names if d.name == ref]
        if exact or len(names) == 1:
            return (exact or names)[0].npz
        if len(names) > 1:
            raise RecorderError(
                f"{ref!r} matches {len(names)} dumps in {flight_dir(state_dir)}: "
                + ", ".join(d.name for d in names[:5])
            )
    where = f" in {flight_dir(state_dir)}" if state_dir is not None else ""
    raise RecorderError(f"no flight-recorder dump {ref!r}{where} (see `cpmctl recorder list`)")


def load_dump(path: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """(rows (n, REC_LEN) float64, sidecar dict) of a dump's ``.npz`` path."""
    npz = Path(path).with_suffix(".npz")
    js = npz.with_suffix(".json")
    try:
        meta = json.loads(js.read_text()) if js.exists() else {}
        with np.load(npz, allow_pickle=False) as data:
            recs = data["records"]
    except (OSError, ValueError, KeyError) as err:
        raise RecorderError(f"{npz}: not a readable flight-recorder dump: {err}") from None
    if recs.dtype.names != rec.RECORD_DTYPE.names:
        raise RecorderError(f"{npz}: record fields {recs.dtype.names[:4]}... do not match this cpmctl's record")
    return rec.from_structured(recs), meta


def export_csv(path: str | os.PathLike, out) -> int:
    """Write a dump as CSV (header + rows) to the text stream ``out``; returns the row count."""
    rows, _ = load_dump(path)
    out.write(rec.csv_header())
    out.write(rec.csv_rows(rows))
    return int(rows.shape[0])
