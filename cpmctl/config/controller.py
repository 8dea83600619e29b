"""Schema of ``config/controller.yaml``, the controller's whole config file, and its loader.

Sections: ``model`` (the robot model file, relative to this one), ``paths`` and
``controllers`` (:mod:`cpmctl.config.control`); the daemon's ``loop``, ``estimator``, ``safety``,
``hold``, ``jog``, ``stop``, ``transport``, ``socket``, ``state_dir``, ``telemetry`` and
``recorder`` (:mod:`cpmctl.config.runtime`, all with defaults).
"""

from __future__ import annotations

from dataclasses import dataclass

from cpmctl.config.control import ControllersSection, PathSection
from cpmctl.config.runtime import (  # the daemon's sections (runtime engineer)
    EstimatorConfig,
    HoldConfig,
    JogConfig,
    LoopConfig,
    RecorderConfig,
    SafetyConfig,
    SocketConfig,
    StopConfig,
    TelemetryConfig,
    TransportConfig,
    nonempty,
)
from cpmctl.config.schema import build, param
from cpmctl.config.yamlio import read_yaml


@dataclass(frozen=True)
class ControllerConfig:
    """The whole of controller.yaml."""

    model: str = param(doc="robot model file (cpm.yaml), relative to this file")
    paths: dict[str, PathSection] = param(doc="named paths, e.g. paper-fig3, paper-fig4")
    controllers: ControllersSection = param()

    # --- the daemon's sections, all optional (schema and docs: cpmctl/config/runtime.py) -------
    loop: LoopConfig = param(default=LoopConfig())
    estimator: EstimatorConfig = param(default=EstimatorConfig())
    safety: SafetyConfig = param(default=SafetyConfig())
    hold: HoldConfig = param(default=HoldConfig())
    jog: JogConfig = param(default=JogConfig())
    stop: StopConfig = param(default=StopConfig())
    transport: TransportConfig = param(default=TransportConfig())
    socket: SocketConfig = param(default=SocketConfig())
    state_dir: str = param(default="/var/lib/cpmctl", rule=nonempty, doc="flight-recorder dumps and telemetry")
    telemetry: TelemetryConfig = param(default=TelemetryConfig())
    recorder: RecorderConfig = param(default=RecorderConfig())


def load_controller(path: str) -> ControllerConfig:
    """Read and validate controller.yaml. Raises ConfigError naming file, key path and rule."""
    return build(ControllerConfig, read_yaml(path), str(path))
