"""The per-cycle record layout: one table, and the views derived from it."""

from __future__ import annotations

import json

import numpy as np

from cpmctl.runtime import record as rec


def test_the_issue_quantities_are_present_with_their_widths():
    widths = {f.name: f.width for f in rec.FIELDS}
    for name, width in {
        "t": 1,
        "mode": 1,
        "flags": 1,
        "q": 4,
        "qd": 4,
        "xi": 6,
        "eta": 2,
        "u": 4,
        "transversal_error": 1,
        "margin": 1,
        "seq": 1,
    }.items():
        assert widths[name] == width, name


def test_slots_tile_the_vector_without_gaps():
    at = 0
    for f in rec.FIELDS:
        assert rec.OFFSETS[f.name] == at
        at += f.width
    assert at == rec.REC_LEN == len(rec.COLUMNS) == len(rec.COLUMN_UNITS)
    assert rec.REC_BYTES == 8 * rec.REC_LEN <= 4096  # one atomic pipe write


def test_column_names_carry_units_and_are_unique():
    cols = rec.COLUMNS
    assert len(set(cols)) == len(cols)
    i = cols.index("q1_rad")
    assert cols[i : i + 4] == ("q1_rad", "q2_rad", "q3_rad", "q4_rad")
    assert cols[cols.index("qd1_rad_s")] == "qd1_rad_s"
    assert ("d2_m", "d3_m", "d4_m") == cols[cols.index("d2_m") : cols.index("d2_m") + 3]
    assert cols[cols.index("xi1_m") : cols.index("xi1_m") + 6] == (
        "xi1_m",
        "xi2_m_s",
        "xi3_m",
        "xi4_m_s",
        "xi5_rad",
        "xi6_rad_s",
    )
    assert "eta2_m_s" in cols and "u4_V" in cols and "t_s" == cols[0] and "mode" in cols
    assert rec.COLUMN_UNITS[cols.index("qd1_rad_s")] == "rad/s"


def test_structured_view_shares_the_flat_bytes():
    rows = rec.new_records(3)
    rows[1, rec.R_Q + 2] = 0.75
    rows[2, rec.R_XI + 5] = -1.5
    rows[0, rec.R_MODE] = 6
    s = rec.as_structured(rows)
    assert s.shape == (3,)
    assert s["q"][1].tolist() == [0.0, 0.0, 0.75, 0.0] and s["xi"][2][5] == -1.5 and s["mode"][0] == 6
    s["u"][0] = [1, 2, 3, 4]  # a view: writes go through
    assert rows[0, rec.R_U : rec.R_U + 4].tolist() == [1, 2, 3, 4]
    back = rec.from_structured(s.copy())
    assert np.array_equal(back, rows)


def test_new_record_has_no_sequence_number():
    r = rec.new_record()
    assert r.shape == (rec.REC_LEN,) and r[rec.R_SEQ] == -1 and r.dtype == np.float64


def test_csv_rows_write_integers_as_integers_and_keep_microseconds():
    r = rec.new_record()
    r[rec.R_T] = 86400.000001
    r[rec.R_FLAGS] = 65
    r[rec.R_Q] = 0.123456789012
    line = rec.csv_rows(r[None, :])
    cells = dict(zip(rec.COLUMNS, line.strip().split(","), strict=True))
    assert cells["t_s"] == "86400.000001" and cells["flags"] == "65" and cells["seq"] == "-1"
    assert cells["q1_rad"] == "0.123456789"
    r[rec.R_U] = np.nan
    cells = dict(zip(rec.COLUMNS, rec.csv_rows(r).strip().split(","), strict=True))
    assert cells["u1_V"] == "nan" and cells["flags"] == "65"
    assert rec.csv_header().rstrip("\n").split(",") == list(rec.COLUMNS)
    assert rec.parse_csv_header(rec.csv_header()) == rec.COLUMNS


def test_json_object_follows_its_schema():
    r = rec.new_record()
    r[rec.R_Q : rec.R_Q + 4] = [0.1, 0.2, 0.3, 0.4]
    r[rec.R_MODE] = 3
    r[rec.R_MARGIN] = np.inf
    obj = json.loads(json.dumps(rec.to_json_obj(r), allow_nan=False))
    schema = json.loads(rec.json_schema_bytes())
    assert set(obj) == set(schema["properties"]) == set(schema["required"])
    for name, spec in schema["properties"].items():
        v = obj[name]
        if spec["type"] == "array":
            assert isinstance(v, list) and len(v) == spec["minItems"] == spec["maxItems"]
            kind = spec["items"]["type"]
        else:
            kind, v = spec["type"], [v]
        for x in v:
            if kind == "integer":
                assert isinstance(x, int), name
            else:
                assert kind == ["number", "null"] and (x is None or isinstance(x, float)), name
    assert obj["q"] == [0.1, 0.2, 0.3, 0.4] and obj["mode"] == 3 and obj["margin"] is None
