"""Schema of ``config/controller.yaml``, the controller's whole config file, and its loader.

Sections: ``model`` (the robot model file, relative to this one), ``paths`` and
``controllers`` (:mod:`cpmctl.config.control_sections`); the daemon's ``loop``, ``estimator``, ``safety``,
``hold``, ``jog``, ``stop``, ``approach``, ``transport``, ``socket``, ``state_dir``, ``telemetry`` and
``recorder`` (:mod:`cpmctl.config.runtime`, all with defaults).
"""

from __future__ import annotations

from dataclasses import dataclass

from cpmctl.config import load_robot
from cpmctl.config.control_sections import ControllersSection, PathSection
from cpmctl.config.physics import check_against_robot, check_law_bounds
from cpmctl.config.runtime import RuntimeSections  # the daemon's sections (runtime engineer)
from cpmctl.config.schema import build, param
from cpmctl.config.yamlio import read_yaml, resolve_relative
from cpmctl.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class ControllerConfig(RuntimeSections):
    """The whole of controller.yaml: the law's sections here, the daemon's (loop, estimator,
    safety, hold, jog, stop, transport, socket, state_dir, telemetry, recorder; all optional)
    inherited from :class:`~cpmctl.config.runtime.RuntimeSections`, their one definition."""

    model: str = param(doc="robot model file (cpm.yaml), relative to this file")
    paths: dict[str, PathSection] = param(doc="named paths, e.g. paper-fig3, paper-fig4")
    controllers: ControllersSection = param()


def load_controller(path: str) -> ControllerConfig:
    """Read and validate controller.yaml, its limits also against the arm in the model file it
    names (:mod:`cpmctl.config.physics`). Raises ConfigError naming file, key path and rule."""
    cfg = build(ControllerConfig, read_yaml(path), str(path))
    robot = load_robot(resolve_relative(str(path), cfg.model))

    def err(key: str, rule: str) -> None:
        raise ConfigError(str(path), key, rule)

    check_against_robot(cfg, robot, err)
    check_law_bounds(cfg, err)
    return cfg
