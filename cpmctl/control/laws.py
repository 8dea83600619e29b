"""The one registry of control laws: everything the rest of cpmctl derives from a law's name.

Each :class:`Law` says what the config schema, ``start`` validation, the CLI choices, the warm-up,
the controller's cycle, the bench and the experiments need: its canonical name, the names the
operator may type, its help, the kernel holder (and so the kernel) and how its gains are packed
from controller.yaml, the mode it runs in, the config section it reads, where its speed reference
sits in the packed gains, and whether it follows a path (TFL, paper Sec. III-IV) or tracks a
time-indexed trajectory (the PID baseline of Sec. V).

This module imports no numba (the CLI builds its parser from it): the holder is named as
``"module:Class"`` and imported on first use, the gain packers import :mod:`cpmctl.control.gains`
when called. Adding a law: its kernel module, its holder in :mod:`cpmctl.control.runner`, one
:class:`Law` entry below, its tests (docs/extending.md).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from cpmctl.errors import GainError

PATH_MODE, TRAJECTORY_MODE = "PATH", "TRAJECTORY"  # names of cpmctl.runtime.modes.Mode members


@dataclass(frozen=True)
class Law:
    name: str  # canonical name: status, the config's mode, PreparedRun.controller
    cli_names: tuple[str, ...]  # what `start --controller` / the socket accept; the first is shown
    help: str
    holder: str  # "module:Class" of the kernel holder (cpmctl.control.runner), imported lazily
    pack: Callable[[Any, float | None], Any]  # (ControlConfig, speed_ref or None) -> packed gains
    mode: str  # PATH_MODE or TRAJECTORY_MODE: the runtime mode it runs in
    config_section: str  # the section of controller.yaml `controllers:` its gains come from
    follows_path: bool  # True: TFL path following; False: trajectory tracking (has trajectory_start)
    margin_of: str  # what its singularity margin (diag D_MARGIN) is the rcond_1 of

    @property
    def cli_name(self) -> str:
        return self.cli_names[0]

    @property
    def speed_index(self) -> int:
        """Index of eta_2^2ref in its packed gains (what the controlled stop ramps): the holder's."""
        return self.holder_class()._speed_index

    def holder_class(self) -> type:
        mod, cls = self.holder.split(":")
        return getattr(importlib.import_module(mod), cls)

    @property
    def kernel(self):
        """The per-cycle numba kernel (the holder's)."""
        return self.holder_class()._kernel

    def build(self, control, path, speed_ref: float | None = None):
        """Its kernel holder on ``path`` with the gains of ``control`` (a ControlConfig), ready to step."""
        return self.holder_class()(control.model.P, path, self.pack(control, speed_ref))


def _speed(control, speed_ref: float | None) -> float:
    return control.controllers.tangential.speed_ref if speed_ref is None else speed_ref


def _pack_tfl(robust: bool) -> Callable[[Any, float | None], Any]:
    def pack(control, speed_ref: float | None = None):
        """The gains of path_follow_step_k: (22), PI (24), and K xi or (27)."""
        from cpmctl.control.gains import pack_tfl_gains

        c = control.controllers
        t, s = c.tangential, c.singularity
        return pack_tfl_gains(
            K=c.transversal.K, K0=c.transversal.robust.K0, K1=c.transversal.robust.K1,
            mu=c.transversal.robust.mu, robust=robust, kp=t.Kp, ki=t.Ki,
            integral_limit=t.integral_limit, speed_ref=_speed(control, speed_ref),
            voltage_limit=control.model.voltage_limit, margin_floor=s.margin_floor,
            centre_tolerance=s.centre_tolerance, authority_floor=s.authority_floor,
            screw_friction=c.screw_friction.factors() if c.screw_friction.enabled else None,
        )

    return pack


def _pack_pid(control, speed_ref: float | None = None):
    """The gains of pid_track_step_k."""
    from cpmctl.control.gains import pack_pid_gains

    c = control.controllers
    p, s = c.pid, c.singularity
    return pack_pid_gains(
        Kp=p.Kp, Ki=p.Ki, Kd=p.Kd, integral_limit=p.integral_limit, speed_ref=_speed(control, speed_ref),
        voltage_limit=control.model.voltage_limit, elbow_sign=control.elbow_sign,
        margin_floor=s.margin_floor, centre_tolerance=s.centre_tolerance, authority_floor=s.authority_floor,
    )


_ENTRIES = (
    Law("robust", ("robust",), "robust TFL path following, the Lyapunov redesign (27)",
        "cpmctl.control.runner:PathFollower", _pack_tfl(True), PATH_MODE, "transversal",
        True, "beta"),
    Law("state_feedback", ("state-feedback", "state_feedback"), "TFL path following, plain state feedback K xi",
        "cpmctl.control.runner:PathFollower", _pack_tfl(False), PATH_MODE, "transversal",
        True, "beta"),
    Law("pid", ("pid",), "independent-joint PID trajectory tracking (the paper's baseline)",
        "cpmctl.control.runner:PidTracker", _pack_pid, TRAJECTORY_MODE, "pid",
        False, "J(q_ref)"),
)

LAWS: Mapping[str, Law] = MappingProxyType({law.name: law for law in _ENTRIES})
DEFAULT = _ENTRIES[0]  # what `start` runs when no controller is named
# every name the operator may type -> its law
BY_CLI_NAME: Mapping[str, Law] = MappingProxyType({n: law for law in _ENTRIES for n in (law.name, *law.cli_names)})
CLI_CHOICES = tuple(law.cli_name for law in _ENTRIES)  # `--controller` choices, the default first
PATH_FOLLOWING = tuple(law.name for law in _ENTRIES if law.follows_path)  # the TFL laws (config's modes)


def law(name: str) -> Law:
    """The law called ``name`` (canonical or CLI name); GainError listing the names otherwise."""
    try:
        return BY_CLI_NAME[name]
    except (KeyError, TypeError):
        raise GainError(f"unknown control law {name!r} (expected one of {', '.join(CLI_CHOICES)})") from None
