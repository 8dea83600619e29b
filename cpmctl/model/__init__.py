"""The CPM model: pure math kernels (numba) and the checked wrapper :class:`RobotModel`.

``RobotModel``, ``load_model`` and ``pack`` are imported on first use, so that importing a
kernel or layout module of this package does not load the config layer (and the layout guard
of :mod:`cpmctl.layout_guard` can read :mod:`cpmctl.model.layout` without an import cycle).
"""

__all__ = ["RobotModel", "load_model", "pack"]


def __getattr__(name: str):
    if name in __all__:
        from cpmctl.model import robot_model

        return getattr(robot_model, name)
    raise AttributeError(f"module 'cpmctl.model' has no attribute {name!r}")
