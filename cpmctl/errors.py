"""The package's typed error tree.

Every error a user can cause derives from :class:`CpmError`, so the CLI can print one clear line
and exit with the right code instead of a traceback. Each subclass also derives from the builtin
a caller would expect (``ValueError``, ``OSError``, ``TimeoutError``), as python-control and
python-can do.

    CpmError
     +-- ConfigError(ValueError)        a config file: names the file, the key path and the rule
     +-- ModelError(ValueError)         an input outside a model map's domain (stroke, joint range)
     +-- PathError(ValueError)          a bad path definition (frame not orthonormal, r <= 0)
     +-- GainError(ValueError)          gains that do not stabilise, wrong shapes
     +-- TransportError(OSError)        the link to the firmware
     |    +-- TransportTimeout(TransportError, TimeoutError)
     |    +-- BusError(TransportError)  CAN error frames, error-passive, bus-off, ENOBUFS
     +-- CommandError(ValueError)       a bad control-socket or CLI command
     +-- StaleKernelCache(ImportError)  numba's cache holds kernels compiled against an old layout

The wire protocol's own errors live in :mod:`firmware_protocol.errors` (that package must not
depend on cpmctl); they are not CpmError subclasses but the CLI treats them alike.
"""

from __future__ import annotations


class CpmError(Exception):
    """Base class of every cpmctl error."""


class ConfigError(CpmError, ValueError):
    """A configuration file is wrong.

    ``str(err)`` reads like ``cpm.yaml: actuators.elbow.h: must be > 0, got -0.02``.
    """

    def __init__(self, file: str, key_path: str, rule: str):
        self.file = file
        self.key_path = key_path
        self.rule = rule
        where = f"{file}: {key_path}: " if key_path else f"{file}: "
        super().__init__(where + rule)


class ModelError(CpmError, ValueError):
    """A model map was evaluated outside its domain."""


class PathError(CpmError, ValueError):
    """A path definition is invalid."""


class GainError(CpmError, ValueError):
    """Controller gains are invalid or do not stabilise the linearised system."""


class TransportError(CpmError, OSError):
    """The link to the firmware failed."""


class TransportTimeout(TransportError, TimeoutError):
    """No frame arrived within the timeout."""


class BusError(TransportError):
    """A CAN bus error: error frame, error-passive, bus-off, or a full transmit queue."""


class CommandError(CpmError, ValueError):
    """A command from the CLI or the control socket is malformed or not allowed now."""


class StaleKernelCache(CpmError, ImportError):
    """A kernel module's cached numba code was compiled against another packed-array layout
    (:mod:`cpmctl.layout_guard`); the cache must be deleted before the kernels may run."""
