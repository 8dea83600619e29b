"""Configuration: YAML files -> frozen, validated objects (see :mod:`cpmctl.config.schema`)."""

from __future__ import annotations

from cpmctl.config.robot import RobotParams
from cpmctl.config.schema import build
from cpmctl.config.yamlio import read_yaml


def load_robot(path: str) -> RobotParams:
    """Load and validate ``cpm.yaml``. Raises ConfigError naming file, key path and rule."""
    return build(RobotParams, read_yaml(path), _short(path))


def _short(path: str) -> str:
    return str(path)


__all__ = ["RobotParams", "load_robot", "build", "read_yaml"]
