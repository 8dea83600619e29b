"""``cpmctl experiment NAME --mcap FILE``: the runs' cycle records in one MCAP file.

Each run's records (what the daemon's telemetry would have streamed: the controller's estimate,
the law's xi and eta, the voltages sent) are collected through the Controller's telemetry hook
and written with :class:`cpmctl.foxglove.mcap_records.McapRecordWriter`, one run after the
other on the timeline (a gap of :data:`GAP_S` between runs, a ``/cpm/log`` line where each
starts), with a metadata record naming the experiment, its runs' time windows, the metrics and
the configs (controller.yaml, cpm.yaml and the emulator scenario).
"""

from __future__ import annotations

import json
import time

import numpy as np

from cpmctl.runtime import record as rec

GAP_S = 1.0


class RecordCollector:
    """A stand-in for the TelemetryWriter in lock-step runs: keeps a copy of every record."""

    def __init__(self) -> None:
        self._rows: list[np.ndarray] = []

    def offer(self, record: np.ndarray) -> bool:
        self._rows.append(record.copy())
        return True

    def rows(self) -> np.ndarray:
        return np.array(self._rows) if self._rows else rec.new_records(0)


def write_experiment_mcap(path: str, experiment: str, controller_cfg: str, emulator_cfg: str,
                          runs: dict[str, np.ndarray], path_name: str, results: dict) -> dict:
    """Write the runs (name -> (n, REC_LEN) records) to ``path``; returns {run: [start_s, end_s]}
    on the file's timeline (seconds since its first message)."""
    from cpmctl.foxglove.mcap_records import McapRecordWriter, config_metadata

    windows: dict[str, list[float]] = {}
    start = 0.0
    shifted = {}
    for name, rows in runs.items():
        rows = np.array(rows, dtype=np.float64).reshape(-1, rec.REC_LEN)
        if rows.shape[0]:
            rows[:, rec.R_T] += start - rows[0, rec.R_T]
            windows[name] = [round(start, 6), round(float(rows[-1, rec.R_T]), 6)]
            start = float(rows[-1, rec.R_T]) + GAP_S
        shifted[name] = rows
    meta = {"experiment": experiment, "path": path_name, "runs": json.dumps(windows),
            "results": json.dumps(results, default=str), "emulator_config": emulator_cfg,
            **{k: v for k, v in config_metadata(None, (emulator_cfg,)).items()}}
    with McapRecordWriter(path, controller_cfg, source=f"cpmctl experiment {experiment}", metadata=meta,
                          path_name=path_name, epoch_offset_s=time.time()) as w:
        for name, rows in shifted.items():
            if rows.shape[0]:
                w.log(float(rows[0, rec.R_T]), "info", f"run {name} starts", name="cpmctl.experiment")
                w.write(rows)
    return windows
