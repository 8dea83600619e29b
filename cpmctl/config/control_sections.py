"""Schema of the control sections of ``config/controller.yaml``: paths and gains (no loader here).

Sections here: ``paths: {name: PathSection}`` and ``controllers: ControllersSection``. The
top-level file schema is :class:`cpmctl.config.controller.ControllerConfig`; the resolved
:class:`cpmctl.config.control.ControlConfig` is built from it. A path entry is the section of its
``kind`` (:mod:`cpmctl.paths.registry`: circle, ellipse). Gains are checked at load: K must make
A_perp + B_perp K Hurwitz (and so must K + K0); a failing eigenvalue is named.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cpmctl.config.schema import between, each, ge, gt, param, tagged
from cpmctl.control.gains import check_hurwitz
from cpmctl.control.layout import SCREW_DIRECTIONS
from cpmctl.errors import GainError
from cpmctl.model.power_screw import capacity_factors
from cpmctl.paths.registry import DEFAULT_KIND, SECTIONS
from cpmctl.paths.spec import FrameSection

Err = Callable[[str, str], None]


# A `paths:` entry: the section of its `kind` (default circle), from the path-kind registry.
PathSection = tagged("kind", SECTIONS, DEFAULT_KIND)
__all__ = ["FrameSection", "PathSection"]


@dataclass(frozen=True)
class RobustSection:
    """The robust terms of (27); K2 = K1 / mu^2 is derived, never configured."""

    K0: tuple[tuple[float, ...], ...] = param(shape=(3, 6), doc="added linear gain (K + K0) xi")
    K1: tuple[tuple[float, ...], ...] = param(shape=(3, 6), doc="gain of the unit vector xi/||xi||")
    mu: float = param(rule=gt(0), doc="boundary layer radius in ||xi|| (m, m/s, rad, rad/s mixed)")


@dataclass(frozen=True)
class TransversalSection:
    """v_perp = K xi (state feedback) or (27) (the robust law), xi = [lam1, lam1', lam2, lam2', lam3, lam3']."""

    K: tuple[tuple[float, ...], ...] = param(shape=(3, 6), doc="3x6 state feedback, shared by both modes")
    robust: RobustSection

    def _check(self, err: Err) -> None:
        try:
            check_hurwitz(self.K, "K")
        except GainError as e:
            err("K", str(e))
        try:
            check_hurwitz(np.add(self.K, self.robust.K0), "K + K0")
        except GainError as e:
            err("robust.K0", str(e))


@dataclass(frozen=True)
class TangentialSection:
    """PI (24) on the arc speed eta_2^2."""

    Kp: float = param(unit="1/s", rule=gt(0))
    Ki: float = param(unit="1/s^2", rule=ge(0))
    integral_limit: float = param(unit="m/s^2", rule=ge(0), doc="clamp on |Ki * integral|")
    speed_ref: float = param(unit="m/s", default=0.1, doc="default eta_2^2ref; a run may override it")


@dataclass(frozen=True)
class PidSection:
    """Independent-joint PID baseline (Sec. V), joints in the order waist, shoulder, elbow, wrist."""

    Kp: tuple[float, ...] = param(unit="V/rad", shape=(4,), rule=each(ge(0)))
    Ki: tuple[float, ...] = param(unit="V/(rad s)", shape=(4,), rule=each(ge(0)))
    Kd: tuple[float, ...] = param(unit="V s/rad", shape=(4,), rule=each(ge(0)))
    integral_limit: float = param(unit="V", rule=ge(0), doc="clamp on |Ki_i * integral_i|")


@dataclass(frozen=True)
class SingularitySection:
    margin_floor: float = param(rule=gt(0), doc="u = 0 below this rcond_1 of beta (PID: of J(q_ref))")
    centre_tolerance: float = param(unit="m", rule=gt(0), doc="u = 0 closer than this to the path's axis")
    authority_floor: float = param(unit="m/rad", rule=gt(0), doc="u = 0 when some |dl/dq| is below this")


@dataclass(frozen=True)
class ScrewFrictionSection:
    """The drives' thread friction as a known term of the TFL law's model (cpmctl.model.power_screw):
    a screw or worm of lead angle lambda and friction angle phi adds |G_i| (1/eta_fwd - 1) raising and
    |G_i| (1 - eta_back) lowering, eta_fwd = tan(lambda)/tan(lambda + phi), eta_back =
    tan(lambda - phi)/tan(lambda), against the motion. Defaults: the CPM's nominal drives."""

    enabled: bool = param(default=False, doc="false: the ideal transmission of (15)")
    lead_angle: tuple[float, ...] = param(
        unit="rad", shape=(4,), rule=each(between(0.001, 0.7)), default=(0.0524, 0.1578, 0.1578, 0.1578),
        doc="lambda, [worm, shoulder, elbow, wrist screws]; screws atan(lead / (pi d_m))",
    )
    friction_angle: tuple[float, ...] = param(
        unit="rad", shape=(4,), rule=each(between(0.0, 0.7)), default=(0.0995, 0.192, 0.192, 0.192),
        doc="phi = atan(mu / cos(thread half-angle)); 0 = a frictionless drive",
    )
    velocity_scale: float = param(unit="rad/s", rule=gt(0), default=0.02, doc="sgn(q') ~ tanh(q' / this)")
    direction: str = param(
        default="measured", choices=tuple(SCREW_DIRECTIONS),
        doc="measured: sgn(q'); blended: sgn(q') while sliding, the commanded J_phi^-1 e_1 eta_2^2ref while stuck",
    )

    def _check(self, err: Err) -> None:
        for i, (lam, phi) in enumerate(zip(self.lead_angle, self.friction_angle, strict=True)):
            if lam + phi > math.radians(80.0):
                err(f"friction_angle[{i}]", f"lead angle {lam:.4g} + friction angle {phi:.4g} rad exceeds 80 deg")

    def factors(self) -> tuple[tuple[float, ...], tuple[float, ...], float, str]:
        """(raise (4,), lower (4,), v_s, direction) for pack_tfl_gains."""
        f = [capacity_factors(lam, phi) for lam, phi in zip(self.lead_angle, self.friction_angle, strict=True)]
        return tuple(a for a, _ in f), tuple(b for _, b in f), self.velocity_scale, self.direction


@dataclass(frozen=True)
class ControllersSection:
    transversal: TransversalSection
    tangential: TangentialSection
    pid: PidSection
    singularity: SingularitySection
    screw_friction: ScrewFrictionSection = param(default=ScrewFrictionSection())
