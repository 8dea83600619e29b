"""The CPM model: pure math kernels (numba) and the checked wrapper :class:`RobotModel`."""

from cpmctl.model.robot_model import RobotModel, load_model, pack

__all__ = ["RobotModel", "load_model", "pack"]
