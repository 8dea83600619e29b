"""controller.yaml resolved for the control laws: :func:`load_control` -> :class:`ControlConfig`.

The file is parsed and validated once (:func:`cpmctl.config.controller.load_controller`); the
result keeps that parsed file (``ControlConfig.file``, whose runtime sections the daemon reads),
the model it names, the path specs of its ``paths:`` (:mod:`cpmctl.paths.registry`) and packs the
gains of every law of :mod:`cpmctl.control.laws`. The sections' schema is
:mod:`cpmctl.config.control_sections` (re-exported here).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cpmctl.config.control_sections import (  # noqa: F401  (re-exported: the schema of these sections)
    ControllersSection,
    FrameSection,
    PathSection,
    PidSection,
    RobustSection,
    ScrewFrictionSection,
    SingularitySection,
    TangentialSection,
    TransversalSection,
)
from cpmctl.config.controller import ControllerConfig, load_controller
from cpmctl.control import laws
from cpmctl.errors import ConfigError, GainError, PathError

MODES = laws.PATH_FOLLOWING  # the TFL laws, whose gains tfl_gains packs


@dataclass(frozen=True)
class ControlConfig:
    """What the controllers need from controller.yaml, resolved: the model, paths and gains."""

    source: str
    model_file: str
    model: object  # cpmctl.model.RobotModel
    paths: Mapping[str, object]  # name -> path spec (cpmctl.paths.registry)
    controllers: ControllersSection
    elbow_sign: int  # IK branch sign(q3), from the model's elbow joint range
    file: ControllerConfig | None = None  # the whole parsed file (runtime sections), parsed once

    def path(self, name: str):
        """The named path; PathError listing the known names otherwise."""
        try:
            return self.paths[name]
        except KeyError:
            raise PathError(f"unknown path {name!r}; {self.source} defines: {', '.join(self.paths)}") from None

    def gains(self, law: str, speed_ref: float | None = None) -> np.ndarray:
        """The packed gains of ``law`` (a name of :mod:`cpmctl.control.laws`)."""
        return laws.law(law).pack(self, speed_ref)

    def tfl_gains(self, mode: str = laws.DEFAULT.name, speed_ref: float | None = None) -> np.ndarray:
        """The packed gains of path_follow_step_k for a path-following law (MODES)."""
        if mode not in MODES:
            raise GainError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        return laws.LAWS[mode].pack(self, speed_ref)

    def pid_gains(self, speed_ref: float | None = None) -> np.ndarray:
        """The packed gains of pid_track_step_k (the trajectory-tracking law)."""
        (tracker,) = (law for law in laws.LAWS.values() if not law.follows_path)
        return tracker.pack(self, speed_ref)


def elbow_branch(model) -> int:
    """sign(q3) of the model's elbow joint range (the IK branch); ConfigError if it spans 0."""
    lo, hi = model.joint_limits[2]
    if hi < 0:
        return -1
    if lo > 0:
        return 1
    raise ConfigError(model.source, "joint_limits.elbow",
                      f"range [{lo:g}, {hi:g}] rad contains the elbow singularity q3 = 0; "
                      "the inverse kinematics needs one branch")


def control_config(cfg: ControllerConfig, path: str) -> ControlConfig:
    """The ControlConfig of an already parsed controller.yaml (``path`` is where it came from)."""
    from cpmctl.config.yamlio import resolve_relative
    from cpmctl.model import load_model

    model_file = resolve_relative(str(path), cfg.model)
    model = load_model(model_file)
    paths = {name: sec.to_path(name) for name, sec in cfg.paths.items()}
    return ControlConfig(str(path), model_file, model, paths, cfg.controllers, elbow_branch(model), cfg)


def load_control(path: str) -> ControlConfig:
    """Load controller.yaml (all sections validated) and the model it names (relative to it)."""
    return control_config(load_controller(path), path)
