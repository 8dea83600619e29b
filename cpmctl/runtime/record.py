"""THE per-cycle record: one flat float64 vector per control cycle, and its one field table.

The controller fills one record per cycle; the flight recorder keeps the last seconds of them
and the telemetry writer streams them to CSV and MCAP. Everything about the record's layout
(order, widths, units, CSV column names, the MCAP JSON schema) is derived from :data:`FIELDS`.

Why flat float64: a record is copied in one memcpy into a preallocated ring, numba kernels can
fill it by index (``rec[R_Q:R_Q + 4] = q``), and it views as a NumPy structured array
(:data:`RECORD_DTYPE`) for files. Integer fields (seq, mode, codes, flags) are stored as exact
float64 integers (exact up to 2**53) and written as integers.

Symbols follow the paper: xi (20) transversal state, eta (20) tangential state, u (13) motor
voltages. Units are SI; a unit of "" means dimensionless.

No I/O here: the text helpers return strings for the callers that write files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Field:
    """One field of the record: ``width`` consecutive float64 slots."""

    name: str
    width: int
    units: tuple[str, ...]  # one per element (CSV header suffix), "" = dimensionless
    kind: str  # "float" or "int" (an exact integer stored as float64)
    doc: str
    first_index: int = 1  # number of the first element in column names (d2, d3, d4 start at 2)


def _f(name, units, doc, kind="float", first_index=1):
    units = (units,) if isinstance(units, str) else tuple(units)
    return Field(name, len(units), units, kind, doc, first_index)


FIELDS: tuple[Field, ...] = (
    _f("t", "s", "controller time of the cycle (the loop's monotonic clock, or simulated time)"),
    _f("cycle", "", "loop cycle counter", "int"),
    _f("seq", "", "protocol sequence number of this cycle's VOLTAGE_CMD (mod 256); -1 = none", "int"),
    _f("mode", "", "cpmctl.runtime.modes.Mode value", "int"),
    _f("fault", "", "supervisor fault code latched this cycle (0 = none)", "int"),
    _f("flags", "", "law kernel flags (cpmctl.control.layout F_*)", "int"),
    _f("fw_faults", "", "firmware fault bits (firmware_protocol.enums.Fault)", "int"),
    _f("waist_motor_angle", "rad", "waist motor-shaft angle as read (q1 = angle / r1)"),
    _f("d", ("m", "m", "m"), "actuator extensions d2..d4 as read (14)", first_index=2),
    _f("q", ("rad",) * 4, "joint angles q1..q4 (estimator, l^-1 of (14))"),
    _f("qd", ("rad_s",) * 4, "joint velocities q1'..q4' (filtered finite difference)"),
    _f("y", ("m", "m", "m", "rad"), "output y = h(q): wrist position x, y, z and pitch"),
    _f(
        "xi",
        ("m", "m_s", "m", "m_s", "rad", "rad_s"),
        "transversal state xi (20): lam1, lam1', lam2, lam2', lam3, lam3'",
    ),
    _f("eta", ("m", "m_s"), "tangential state eta (20): eta_2^1 arc position, eta_2^2 path speed"),
    _f("u", ("V",) * 4, "motor voltages u1..u4 sent (after saturation) (13)"),
    _f("u_raw", ("V",) * 4, "motor voltages before saturation"),
    _f("transversal_error", "m", "distance of the wrist from the path"),
    _f("margin", "", "singularity margin: rcond_1 of beta (TFL) or of J (PID)"),
    _f("period_error", "s", "wake-up time minus deadline of this cycle"),
    _f("exec_time", "s", "execution time of the previous cycle"),
)


def _offsets() -> dict[str, int]:
    out, at = {}, 0
    for f in FIELDS:
        out[f.name] = at
        at += f.width
    return out


OFFSETS: dict[str, int] = _offsets()
REC_LEN: int = sum(f.width for f in FIELDS)
REC_BYTES: int = REC_LEN * 8
FIELD_BY_NAME: dict[str, Field] = {f.name: f for f in FIELDS}

# Index constants for code (and numba kernels) that fill a record by position.
R_T = OFFSETS["t"]
R_CYCLE = OFFSETS["cycle"]
R_SEQ = OFFSETS["seq"]
R_MODE = OFFSETS["mode"]
R_FAULT = OFFSETS["fault"]
R_FLAGS = OFFSETS["flags"]
R_FW_FAULTS = OFFSETS["fw_faults"]
R_WAIST_MOTOR_ANGLE = OFFSETS["waist_motor_angle"]
R_D = OFFSETS["d"]  # (3)
R_Q = OFFSETS["q"]  # (4)
R_QD = OFFSETS["qd"]  # (4)
R_Y = OFFSETS["y"]  # (4)
R_XI = OFFSETS["xi"]  # (6)
R_ETA = OFFSETS["eta"]  # (2)
R_U = OFFSETS["u"]  # (4)
R_U_RAW = OFFSETS["u_raw"]  # (4)
R_TRANSVERSAL_ERROR = OFFSETS["transversal_error"]
R_MARGIN = OFFSETS["margin"]
R_PERIOD_ERROR = OFFSETS["period_error"]
R_EXEC_TIME = OFFSETS["exec_time"]

# A structured view of the same bytes: ``rows.view(RECORD_DTYPE)`` for an (n, REC_LEN) array.
RECORD_DTYPE = np.dtype(
    {
        "names": [f.name for f in FIELDS],
        "formats": [("<f8", (f.width,)) if f.width > 1 else "<f8" for f in FIELDS],
        "offsets": [8 * OFFSETS[f.name] for f in FIELDS],
        "itemsize": REC_BYTES,
    }
)


def new_record() -> np.ndarray:
    """A zeroed record (REC_LEN,) float64 with seq = -1; allocate once, refill every cycle."""
    rec = np.zeros(REC_LEN, dtype=np.float64)
    rec[R_SEQ] = -1.0
    return rec


def new_records(n: int) -> np.ndarray:
    """n zeroed records as an (n, REC_LEN) float64 array (a ring or a batch)."""
    return np.zeros((n, REC_LEN), dtype=np.float64)


def as_structured(rows: np.ndarray) -> np.ndarray:
    """An (n, REC_LEN) float64 array viewed as n structured records (no copy)."""
    rows = np.ascontiguousarray(rows, dtype=np.float64).reshape(-1, REC_LEN)
    return rows.view(RECORD_DTYPE).reshape(-1)


def from_structured(recs: np.ndarray) -> np.ndarray:
    """Structured records (RECORD_DTYPE) back to an (n, REC_LEN) float64 array."""
    if recs.dtype != RECORD_DTYPE:
        out = np.zeros(recs.shape[0], dtype=RECORD_DTYPE)
        for name in RECORD_DTYPE.names:
            out[name] = recs[name]
        recs = out
    return np.ascontiguousarray(recs).view(np.float64).reshape(-1, REC_LEN)


# --- column view (CSV and the MCAP JSON schema) --------------------------------------------------
def _column_names() -> tuple[str, ...]:
    cols = []
    for f in FIELDS:
        for k, unit in enumerate(f.units):
            base = f.name if f.width == 1 else f"{f.name}{f.first_index + k}"
            cols.append(f"{base}_{unit}" if unit else base)
    return tuple(cols)


COLUMNS: tuple[str, ...] = _column_names()  # one per float64 slot, units in the names (q1_rad)
COLUMN_UNITS: tuple[str, ...] = tuple(u.replace("_", "/") for f in FIELDS for u in f.units)
_INT_COLUMNS = np.array([f.kind == "int" for f in FIELDS for _ in range(f.width)])
# t keeps microseconds over days; other floats keep 9 significant digits (< 1 nm on metres).
_COLUMN_FORMATS = tuple(
    "%d" if f.kind == "int" else ("%.6f" if f.name == "t" else "%.9g") for f in FIELDS for _ in range(f.width)
)
_ROW_FORMAT = ",".join(_COLUMN_FORMATS) + "\n"


def csv_header() -> str:
    """The CSV header line (with its newline)."""
    return ",".join(COLUMNS) + "\n"


def csv_rows(rows: np.ndarray) -> str:
    """CSV text of an (n, REC_LEN) float64 array, one line per record, no header.

    Non-finite values are written as ``nan``/``inf`` (integer columns never hold them).
    """
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, REC_LEN)
    if rows.shape[0] == 0:
        return ""
    if not np.isfinite(rows).all():
        return "".join(_row_text(r) for r in rows)
    return (_ROW_FORMAT * rows.shape[0]) % tuple(rows.ravel().tolist())


def _row_text(row: np.ndarray) -> str:
    parts = []
    for value, fmt in zip(row.tolist(), _COLUMN_FORMATS, strict=True):
        parts.append(fmt % value if np.isfinite(value) else repr(float(value)))
    return ",".join(parts) + "\n"


def parse_csv_header(line: str) -> tuple[str, ...]:
    """The column names of a header line; checks they are this record's columns."""
    cols = tuple(line.strip().split(","))
    if cols != COLUMNS:
        missing = [c for c in COLUMNS if c not in cols]
        extra = [c for c in cols if c not in COLUMNS]
        raise ValueError(f"CSV header does not match the cycle record: missing {missing[:5]}, unexpected {extra[:5]}")
    return cols


def to_json_obj(row: np.ndarray) -> dict:
    """One record as a JSON-ready dict: scalars as numbers, vectors as lists; ints as ints."""
    values = np.asarray(row, dtype=np.float64).tolist()
    out: dict = {}
    for f in FIELDS:
        at = OFFSETS[f.name]
        part = values[at : at + f.width]
        if f.kind == "int":
            part = [int(v) for v in part]
        else:
            part = [v if v == v and abs(v) != float("inf") else None for v in part]  # JSON has no NaN
        out[f.name] = part[0] if f.width == 1 else part
    return out


def json_schema() -> dict:
    """JSON Schema of :func:`to_json_obj`'s objects (the MCAP channel schema; Foxglove reads it)."""
    props = {}
    for f in FIELDS:
        # non-finite floats are written as null (JSON has no NaN)
        item = {"type": "integer" if f.kind == "int" else ["number", "null"]}
        desc = f.doc + (
            f" [{', '.join(u.replace('_', '/') for u in dict.fromkeys(f.units) if u)}]" if any(f.units) else ""
        )
        if f.width == 1:
            props[f.name] = {**item, "description": desc}
        else:
            props[f.name] = {
                "type": "array",
                "items": item,
                "minItems": f.width,
                "maxItems": f.width,
                "description": desc,
            }
    return {
        "title": "cpmctl.CycleRecord",
        "description": "one control cycle of the cpmctl daemon (SI units)",
        "type": "object",
        "properties": props,
        "required": [f.name for f in FIELDS],
    }


def json_schema_bytes() -> bytes:
    return json.dumps(json_schema(), separators=(",", ":")).encode()
