"""Schema of ``config/controller.yaml``, the controller's whole config file, and its loader.

Sections so far: ``model`` (the robot model file, relative to this one), ``paths`` and
``controllers`` (:mod:`cpmctl.config.control`). Further sections (loop, estimator, safety,
transport, socket, jog, telemetry) are added as fields of :class:`ControllerConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass

from cpmctl.config.control import ControllersSection, PathSection
from cpmctl.config.schema import build, param
from cpmctl.config.yamlio import read_yaml


@dataclass(frozen=True)
class ControllerConfig:
    """The whole of controller.yaml."""

    model: str = param(doc="robot model file (cpm.yaml), relative to this file")
    paths: dict[str, PathSection] = param(doc="named paths, e.g. paper-fig3, paper-fig4")
    controllers: ControllersSection = param()


def load_controller(path: str) -> ControllerConfig:
    """Read and validate controller.yaml. Raises ConfigError naming file, key path and rule."""
    return build(ControllerConfig, read_yaml(path), str(path))
