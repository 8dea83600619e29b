"""Cycle records -> an MCAP file with the live bridge's channels, the full-rate ``/cpm/cycle``
channel and a metadata record. Used by the telemetry writer process, ``cpmctl experiment --mcap``
and ``cpmctl recorder export --format mcap``.

Channels: ``/cpm/cycle`` (every record, JSON, schema ``cpmctl.CycleRecord`` of
:mod:`cpmctl.runtime.record`) and those of :mod:`cpmctl.foxglove.channels` at
:data:`VIEW_RATE_HZ` (the scene at :data:`SCENE_RATE_HZ`), so that Foxglove opens the file with
the shipped layout as it shows the live bridge. Mode changes and faults found in the records
(their ``mode`` and ``fault`` fields) become ``/cpm/log`` lines with names.

Metadata record ``cpmctl``: ``version``, ``source`` (daemon, experiment NAME, recorder dump),
the config files' paths and ``config:<file name>`` their whole text, and whatever the caller adds.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

import numpy as np

from cpmctl.runtime import record as rec

CYCLE_TOPIC = "/cpm/cycle"
VIEW_RATE_HZ = 50.0  # the Foxglove channels per second of records (the scene: SCENE_RATE_HZ)
SCENE_RATE_HZ = 10.0
METADATA_NAME = "cpmctl"
ACTIVE = ("HOLD", "JOG", "PATH", "TRAJECTORY", "STOPPING")


def _mode_name(v: float) -> str:
    from cpmctl.runtime.modes import Mode

    try:
        return Mode(int(v)).name
    except ValueError:
        return f"MODE_{int(v)}"


def _fault_name(v: float) -> str:
    from cpmctl.runtime.supervisor import FaultCode

    try:
        return FaultCode(int(v)).name
    except ValueError:
        return f"FAULT_{int(v)}"


def config_metadata(controller_yaml: str | None, extra_files: tuple[str, ...] = ()) -> dict[str, str]:
    """{"controller_config": path, "config:controller.yaml": text, "config:cpm.yaml": text, ...}."""
    out: dict[str, str] = {}
    files = list(extra_files)
    if controller_yaml:
        from cpmctl.config.controller import load_controller
        from cpmctl.config.yamlio import resolve_relative

        out["controller_config"] = os.path.abspath(controller_yaml)
        files = [controller_yaml, resolve_relative(controller_yaml, load_controller(controller_yaml).model), *files]
    for f in files:
        try:
            with open(f, encoding="utf-8") as fh:
                out[f"config:{os.path.basename(f)}"] = fh.read()
        except OSError as err:
            out[f"config:{os.path.basename(f)}"] = f"<unreadable: {err.strerror or err}>"
    return out


class McapRecordWriter:
    """Write cycle records to ``path``; ``config`` is the controller.yaml whose geometry and paths
    the scene uses (None: the shipped one). ``path_name`` picks the path drawn (None: all)."""

    def __init__(self, path: str | os.PathLike, config: str | None = None, *, source: str = "daemon",
                 metadata: Mapping[str, str] | None = None, path_name: str | None = None,
                 epoch_offset_s: float = 0.0, allow_overwrite: bool = True):
        import foxglove

        from cpmctl import __version__
        from cpmctl.config.shipped import default_config
        from cpmctl.foxglove.bridge import load_scene_config
        from cpmctl.foxglove.channels import Publisher

        config = config or default_config("controller.yaml")
        geometry, paths = load_scene_config(config)
        self.path = str(path)
        self.path_name = path_name
        self.offset_ns = int(round(epoch_offset_s * 1e9))
        self.context = foxglove.Context()
        self.writer = foxglove.open_mcap(self.path, allow_overwrite=allow_overwrite, context=self.context)
        self.cycle = foxglove.Channel(CYCLE_TOPIC, context=self.context, message_encoding="json",
                                      schema=foxglove.Schema(name="cpmctl.CycleRecord", encoding="jsonschema",
                                                             data=rec.json_schema_bytes()))
        self.pub = Publisher(geometry, paths, context=self.context)
        meta = {"version": __version__, "source": source, **config_metadata(config), **dict(metadata or {})}
        self.writer.write_metadata(METADATA_NAME, {k: str(v) for k, v in meta.items()})
        self._next_view = -np.inf
        self._next_scene = -np.inf
        self._mode: str | None = None
        self._fault = 0
        self.rows = 0

    def log(self, t_s: float, level: str, message: str, name: str = "cpmctl") -> None:
        """A /cpm/log line at record time ``t_s`` (e.g. "run robust starts")."""
        self.pub.log(self._ns(t_s), level, message, name)

    def _ns(self, t_s: float) -> int:
        return max(0, int(round(t_s * 1e9)) + self.offset_ns)

    def write(self, rows: np.ndarray) -> None:
        """Write (n, REC_LEN) records in time order."""
        for row in np.asarray(rows, dtype=np.float64).reshape(-1, rec.REC_LEN):
            t = float(row[rec.R_T])
            ns = self._ns(t)
            self.cycle.log(json.dumps(rec.to_json_obj(row), separators=(",", ":")), log_time=ns)
            mode = _mode_name(row[rec.R_MODE])
            if mode != self._mode:
                if self._mode is not None:
                    self.pub.mode_change(ns, self._mode, mode, f"at cycle {int(row[rec.R_CYCLE])}",
                                         self._mode in ACTIVE)
                else:
                    self.pub.log(ns, "info", f"mode {mode} at the first record", name="cpmctl.modes")
                self._mode = mode
            fault = int(row[rec.R_FAULT])
            if fault and fault != self._fault:
                self.pub.log(ns, "error", f"fault {_fault_name(fault)} (cycle {int(row[rec.R_CYCLE])})",
                             name="cpmctl.supervisor")
            self._fault = fault
            if t >= self._next_view:
                scene = t >= self._next_scene
                self.pub.state(ns, row[rec.R_Q:rec.R_Q + 4], row[rec.R_QD:rec.R_QD + 4], row[rec.R_U:rec.R_U + 4],
                               row[rec.R_XI:rec.R_XI + 6], row[rec.R_ETA:rec.R_ETA + 2],
                               float(row[rec.R_TRANSVERSAL_ERROR]), self.path_name, scene=scene)
                self._next_view = t + 1.0 / VIEW_RATE_HZ - 1e-6  # float rounding of t must not skip one
                if scene:
                    self._next_scene = t + 1.0 / SCENE_RATE_HZ - 1e-6
            self.rows += 1

    def close(self) -> None:
        self.pub.close()
        self.cycle.close()
        self.writer.close()

    def __enter__(self) -> McapRecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
