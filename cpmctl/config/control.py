"""Schema of the control sections of ``config/controller.yaml`` (paths, gains) and the loader.

Sections here: ``paths: {name: PathSection}`` and ``controllers: ControllersSection``. The
top-level file schema is :class:`cpmctl.config.controller.ControllerConfig` (other sections are
added there). :func:`load_control` reads the file and returns :class:`ControlConfig`: the model it
names, the validated paths and gains, and the packers for the kernels. Gains are checked at load:
K must make A_perp + B_perp K Hurwitz (and so must K + K0); a failing eigenvalue is named.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from cpmctl.config.schema import between, each, ge, gt, param
from cpmctl.control.gains import check_hurwitz, pack_pid_gains, pack_tfl_gains
from cpmctl.control.layout import SCREW_DIRECTIONS
from cpmctl.errors import ConfigError, GainError, PathError
from cpmctl.model.power_screw import capacity_factors
from cpmctl.paths.spec import CirclePath

Err = Callable[[str, str], None]
MODES = ("robust", "state_feedback")


@dataclass(frozen=True)
class FrameSection:
    """The circle's frame (16): unit vectors in the output frame {Y1, Y2, Y3}; right-handed."""

    Y_c1: tuple[float, ...] = param(shape=(3,), doc="first in-plane axis (theta = 0 direction)")
    Y_c2: tuple[float, ...] = param(shape=(3,), doc="second in-plane axis")
    Y_c3: tuple[float, ...] = param(shape=(3,), doc="plane normal; must equal Y_c1 x Y_c2")


@dataclass(frozen=True)
class PathSection:
    """A path to follow. Only ``kind: circle`` exists so far: (16)-(19)."""

    centre: tuple[float, ...] = param(unit="m", shape=(3,), doc="o_c in the output frame")
    radius: float = param(unit="m", rule=gt(0), doc="r")
    frame: FrameSection
    psi: float = param(unit="rad", default=0.0, doc="end-effector pitch y4 along the path")
    kind: str = param(default="circle", choices=("circle",))

    def _check(self, err: Err) -> None:
        try:
            self.to_path("")
        except PathError as e:
            err(getattr(e, "field", ""), getattr(e, "detail", str(e)))

    def to_path(self, name: str) -> CirclePath:
        f = self.frame
        return CirclePath(name, tuple(self.centre), self.radius, (f.Y_c1, f.Y_c2, f.Y_c3), self.psi)


@dataclass(frozen=True)
class RobustSection:
    """The robust terms of (27); K2 = K1 / mu^2 is derived, never configured."""

    K0: tuple[tuple[float, ...], ...] = param(shape=(3, 6), doc="added linear gain (K + K0) xi")
    K1: tuple[tuple[float, ...], ...] = param(shape=(3, 6), doc="gain of the unit vector xi/||xi||")
    mu: float = param(rule=gt(0), doc="boundary layer radius in ||xi|| (m, m/s, rad, rad/s mixed)")


@dataclass(frozen=True)
class TransversalSection:
    """v_perp = K xi (state_feedback) or (27) (robust), xi = [lam1, lam1', lam2, lam2', lam3, lam3']."""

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
    centre_tolerance: float = param(unit="m", rule=gt(0), doc="u = 0 closer than this to the circle's axis")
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


@dataclass(frozen=True)
class ControlConfig:
    """What the controllers need from controller.yaml, resolved: the model, paths and gains."""

    source: str
    model_file: str
    model: object  # cpmctl.model.RobotModel
    paths: Mapping[str, CirclePath]
    controllers: ControllersSection
    elbow_sign: int  # IK branch sign(q3), from the model's elbow joint range

    def path(self, name: str) -> CirclePath:
        """The named path; PathError listing the known names otherwise."""
        try:
            return self.paths[name]
        except KeyError:
            raise PathError(f"unknown path {name!r}; {self.source} defines: {', '.join(self.paths)}") from None

    def tfl_gains(self, mode: str = "robust", speed_ref: float | None = None) -> np.ndarray:
        """The packed gains of path_follow_step_k; mode 'robust' (27) or 'state_feedback'."""
        if mode not in MODES:
            raise GainError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        c = self.controllers
        t, s = c.tangential, c.singularity
        return pack_tfl_gains(
            K=c.transversal.K, K0=c.transversal.robust.K0, K1=c.transversal.robust.K1,
            mu=c.transversal.robust.mu, robust=mode == "robust", kp=t.Kp, ki=t.Ki,
            integral_limit=t.integral_limit, speed_ref=t.speed_ref if speed_ref is None else speed_ref,
            voltage_limit=self.model.voltage_limit, margin_floor=s.margin_floor,  # type: ignore[attr-defined]
            centre_tolerance=s.centre_tolerance, authority_floor=s.authority_floor,
            screw_friction=c.screw_friction.factors() if c.screw_friction.enabled else None,
        )

    def pid_gains(self, speed_ref: float | None = None) -> np.ndarray:
        """The packed gains of pid_track_step_k."""
        c = self.controllers
        p, s = c.pid, c.singularity
        return pack_pid_gains(
            Kp=p.Kp, Ki=p.Ki, Kd=p.Kd, integral_limit=p.integral_limit,
            speed_ref=c.tangential.speed_ref if speed_ref is None else speed_ref,
            voltage_limit=self.model.voltage_limit, elbow_sign=self.elbow_sign,  # type: ignore[attr-defined]
            margin_floor=s.margin_floor, centre_tolerance=s.centre_tolerance,
            authority_floor=s.authority_floor,
        )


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


def load_control(path: str) -> ControlConfig:
    """Load controller.yaml (all sections validated) and the model it names (relative to it)."""
    from cpmctl.config.controller import load_controller
    from cpmctl.config.yamlio import resolve_relative
    from cpmctl.model import load_model

    cfg = load_controller(path)
    model_file = resolve_relative(str(path), cfg.model)
    model = load_model(model_file)
    paths = {name: sec.to_path(name) for name, sec in cfg.paths.items()}
    return ControlConfig(str(path), model_file, model, paths, cfg.controllers, elbow_branch(model))
