"""Schema of an emulator scenario (``config/emulator.yaml``): the TRUE plant for software in the loop.

A scenario names the nominal model (``plant.model``, a ``cpm.yaml`` relative to the scenario file)
and says how the true robot differs from it: scaled link masses and inertias, shifted centres of
mass, weaker motors, more damping, the actuators' extension-dependent inertia, friction in every
joint, encoder quantisation and noise, transport latency, the firmware's timing and scripted
faults. :func:`load_emulator` validates the file: every key, rule and range, the nominal model it
names, the start pose against that model's joint limits. It runs no plant physics: whether the
force laws are stable at the integrator step is checked where the plant is built
(:func:`cpmctl.emulator.stability.check_scenario_physics`, run by every emulated device and by
``cpmctl config check``), so a scenario that would blow up never runs.

Units are SI. Joint lists are ordered waist, shoulder, elbow, wrist.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cpmctl.config.robot import RobotParams
from cpmctl.config.schema import between, build, each, ge, gt, param
from cpmctl.config.yamlio import read_yaml, resolve_relative
from cpmctl.errors import ConfigError

Err = Callable[[str, str], None]

# The faults the emulator can inject (cpmctl.emulator.faults documents what each one does).
FAULT_KINDS = ("drop", "delay", "corrupt", "freeze_encoder", "jump_encoder", "silent", "bus_off")
PLANT_ENGINES = ("native", "pinocchio")  # plant.engine
MIN_SUBSTEP_RATE = 5000.0  # Hz: the plant integrator's slowest allowed substep rate
_ZERO4 = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlantSection:
    """How the true rigid body and motors differ from the nominal model."""

    model: str = param(doc="nominal model file (cpm.yaml), relative to this scenario file")
    initial_q: tuple[float, ...] = param(unit="rad", shape=(4,), doc="joint angles at start-up")
    link_mass_scale: float = param(unit="1", rule=gt(0), default=1.0, doc="true/nominal link mass")
    link_inertia_scale: float = param(
        unit="1", rule=gt(0), default=1.0, doc="true/nominal link inertia about the centre of mass"
    )
    com_shift_fraction: float = param(
        unit="1",
        rule=between(-0.5, 0.5),
        default=0.0,
        doc="centre-of-mass shift of every link along its DH x axis, as a fraction of the link "
        "length (turret d1, then a2, a3, a4); positive moves it toward the distal joint",
    )
    actuator_mass_scale: float = param(unit="1", rule=gt(0), default=1.0, doc="true/nominal actuator masses")
    actuator_inertia: str = param(
        default="varying",
        choices=("varying", "averaged"),
        doc="varying: the actuators' COM and inertia follow the extension d_i (the true plant); "
        "averaged: the stroke average of the nominal model",
    )
    motor_K_scale: float = param(unit="1", rule=gt(0), default=1.0, doc="true/nominal motor torque per volt K_i")
    motor_B_scale: float = param(unit="1", rule=ge(0), default=1.0, doc="true/nominal motor damping B_i")
    motor_J_scale: float = param(unit="1", rule=gt(0), default=1.0, doc="true/nominal rotor inertia J_m,i")
    substeps: int = param(unit="1", rule=ge(1), default=5, doc="RK4 steps per control period")
    end_stop_stiffness: float = param(unit="N/m", rule=gt(0), default=5.0e7, doc="stroke end stop spring")
    end_stop_damping: float = param(unit="N s/m", rule=ge(0), default=2.0e4, doc="stroke end stop damper")
    engine: str = param(
        default="native",
        choices=PLANT_ENGINES,
        doc="native: the plant kernels of cpmctl/emulator; pinocchio: the independent engine "
        "(cpmctl/emulator/engine_pinocchio.py, needs the 'pin' package), the only one with a structure: section",
    )


@dataclass(frozen=True)
class FrictionSection:
    """Joint friction, [waist, shoulder, elbow, wrist]. Regularised Coulomb + Stribeck + viscous:

    tau_f = -(F_c + (F_s - F_c) exp(-(v/v_st)^2)) tanh(v/v_stick) - b v, which only removes energy.
    """

    coulomb: tuple[float, ...] = param(unit="N m", shape=(4,), rule=each(ge(0)), default=_ZERO4, doc="F_c")
    static: tuple[float, ...] = param(
        unit="N m", shape=(4,), rule=each(ge(0)), default=_ZERO4, doc="F_s >= F_c (breakaway)"
    )
    stribeck_velocity: tuple[float, ...] = param(
        unit="rad/s", shape=(4,), rule=each(gt(0)), default=(0.01,) * 4, doc="v_st"
    )
    viscous: tuple[float, ...] = param(unit="N m s/rad", shape=(4,), rule=each(ge(0)), default=_ZERO4, doc="b")
    stick_velocity: tuple[float, ...] = param(
        unit="rad/s", shape=(4,), rule=each(gt(0)), default=(0.001,) * 4, doc="v_stick of the tanh regularisation"
    )

    def _check(self, err: Err) -> None:
        for i, (fc, fs) in enumerate(zip(self.coulomb, self.static, strict=True)):
            if fs < fc:
                err(f"static[{i}]", f"must be >= coulomb[{i}] = {fc:g} N m (breakaway >= sliding), got {fs:g}")


@dataclass(frozen=True)
class SelfLockSection:
    """The drives' thread friction (cpmctl.emulator.self_lock): a screw or worm of lead angle lambda
    and friction angle phi has eta_fwd = tan(lambda)/tan(lambda + phi) driven and eta_back =
    tan(lambda - phi)/tan(lambda) back-driven; phi > lambda (eta_back < 0) is self-locking.

    Defaults: the real CPM. Screws of 4 mm lead (the model's lead_rho) and 8 mm mean diameter:
    lambda = atan(lead / (pi d_m)) = 9.0 deg, below an ACME nut's phi = atan(mu / cos 14.5 deg)
    = 11 deg (mu = 0.19, dry bronze/steel): eta_fwd = 0.44, eta_back = -0.22. The 100:1 worm
    (single start): lambda = 3 deg, phi = 5.7 deg (mu = 0.1, oiled steel on bronze). phi = 0 makes a
    drive frictionless (the model's ideal transmission).
    """

    worm_lead_angle: float = param(unit="rad", rule=between(0.001, 0.7), default=0.0524,
                                   doc="waist worm lead angle lambda (3 deg)")
    screw_mean_diameter: tuple[float, ...] = param(
        unit="m", shape=(3,), rule=each(between(0.001, 0.1)), default=(0.008, 0.008, 0.008),
        doc="lead screws' mean thread diameter d_m; the lead is 2 pi / lead_rho of the model",
    )
    friction_angle: tuple[float, ...] = param(
        unit="rad", shape=(4,), rule=each(between(0.0, 0.7)), default=(0.0995, 0.192, 0.192, 0.192),
        doc="phi = atan(mu / cos(thread half-angle)), [worm, shoulder, elbow, wrist screws]",
    )
    worm_stiffness: float = param(unit="N m/rad", rule=gt(0), default=5.0e4,
                                  doc="worm mesh torsional stiffness at the waist joint (the stick spring)")
    worm_damping: float = param(unit="N m s/rad", rule=ge(0), default=20.0, doc="its parallel damper")
    screw_stiffness: float = param(unit="N/m", rule=gt(0), default=2.0e7,
                                   doc="screw/nut axial stiffness (the stick spring, on the extension)")
    screw_damping: float = param(unit="N s/m", rule=ge(0), default=2.0e4, doc="its parallel damper")

    @property
    def enabled(self) -> bool:
        return any(phi > 0.0 for phi in self.friction_angle)


@dataclass(frozen=True)
class SensorSection:
    """Encoders: the linear axes read the extension d_i, the waist its motor-shaft angle."""

    quantise: bool = param(default=True, doc="quantise the encoder readings")
    extension_resolution: float = param(
        unit="m", rule=ge(0), default=0.0, doc="extension encoder step; 0 = the model's encoders value"
    )
    waist_counts_per_rev: float = param(
        unit="1/rev", rule=ge(0), default=0.0, doc="waist motor encoder; 0 = the model's encoders value"
    )
    extension_noise_std: float = param(unit="m", rule=ge(0), default=0.0, doc="Gaussian noise on d_i")
    waist_noise_std: float = param(unit="rad", rule=ge(0), default=0.0, doc="Gaussian noise, waist motor angle")
    seed: int = param(rule=ge(0), default=1, doc="noise generator seed (runs are reproducible)")


@dataclass(frozen=True)
class FirmwareSection:
    control_period: float = param(unit="s", rule=between(1e-4, 0.1), default=0.001, doc="plant period")
    watchdog_timeout: float = param(unit="s", rule=between(0.002, 1.0), default=0.05, doc="power-up timeout")
    status_period: float = param(unit="s", rule=between(0.001, 10.0), default=0.1, doc="periodic STATUS")
    firmware_build: int = param(rule=between(0, 65535), default=1, doc="reported in VERSION")


@dataclass(frozen=True)
class FaultSpec:
    """One scripted (or run-time) fault injection. Exactly one of at_cycle / at_time triggers it."""

    kind: str = param(choices=FAULT_KINDS, doc="what goes wrong")
    at_cycle: int = param(rule=ge(-1), default=-1, doc="plant cycle at which it starts (-1: use at_time)")
    at_time: float = param(unit="s", rule=ge(-1), default=-1.0, doc="plant time at which it starts (-1: unused)")
    count: int = param(rule=ge(1), default=1, doc="frames (drop, delay, corrupt) or cycles it lasts")
    direction: str = param(default="out", choices=("out", "in"), doc="drop/corrupt: firmware->host or host->fw")
    axis: int = param(rule=between(0, 3), default=0, doc="encoder faults: axis 0 waist .. 3 wrist")
    amount: float = param(default=0.0, doc="jump_encoder: offset added (m, or rad of the waist motor)")
    detected: bool = param(default=True, doc="encoder faults: the firmware flags and latches ENCODER")
    delay_periods: int = param(rule=ge(1), default=3, doc="delay: control periods each frame is held")

    def _check(self, err: Err) -> None:
        if (self.at_cycle >= 0) == (self.at_time >= 0):
            err("", "give exactly one of at_cycle (>= 0) and at_time (>= 0)")


_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class StructureSection:
    """What the model (15) leaves out (pinocchio engine only; docs/plant-engines.md). Zero = absent.

    Joint lists [waist, shoulder, elbow, wrist], actuator lists [shoulder, elbow, wrist]."""

    motor_resistance: tuple[float, ...] = param(
        unit="ohm", shape=(4,), rule=each(gt(0)), default=(2.0,) * 4,
        doc="armature R; with K [N m/V] it fixes K_t = K R and the back-EMF share K_t^2/R of B",
    )
    motor_inductance: tuple[float, ...] = param(
        unit="H", shape=(4,), rule=each(between(0.0, 0.1)), default=(0.0,) * 4,
        doc="armature L; 0: the current follows the voltage at once (model (13))",
    )
    waist_backlash: float = param(
        unit="rad", rule=between(0.0, 0.05), default=0.0, doc="worm gear play, total, at the joint"
    )
    worm_stiffness: float = param(
        unit="N m/rad", rule=ge(0), default=0.0, doc="worm mesh stiffness at the joint; 0: rigid (needs backlash 0)"
    )
    worm_damping: float = param(unit="N m s/rad", rule=ge(0), default=0.0, doc="worm mesh damping in contact")
    nut_play: tuple[float, ...] = param(
        unit="m", shape=(3,), rule=each(between(0.0, 1.0e-3)), default=_ZERO3, doc="lead-screw nut axial play, total"
    )
    screw_stiffness: tuple[float, ...] = param(
        unit="N/m", shape=(3,), rule=each(ge(0)), default=_ZERO3,
        doc="axial stiffness of screw, nut and rod in series; 0: rigid (needs nut_play 0)",
    )
    screw_damping: tuple[float, ...] = param(
        unit="N s/m", shape=(3,), rule=each(ge(0)), default=_ZERO3, doc="in contact"
    )
    pwm_step: float = param(unit="V", rule=between(0.0, 1.0), default=0.0, doc="amplifier output resolution; 0: exact")
    pwm_dead_band: float = param(unit="V", rule=between(0.0, 2.0), default=0.0, doc="|u| below this gives 0 V")
    waist_encoder: str = param(
        default="motor", choices=("motor", "arm"),
        doc="where the waist encoder reads: the motor shaft (before the worm's backlash, as on the CPM) "
        "or the arm (after it; reported as r_1 q_1 like the motor angle)",
    )

    def _check(self, err: Err) -> None:
        if self.waist_backlash > 0 and self.worm_stiffness == 0:
            err("waist_backlash", "a backlash needs worm_stiffness > 0 (the mesh contact), got 0")
        for i, (play, k) in enumerate(zip(self.nut_play, self.screw_stiffness, strict=True)):
            if play > 0 and k == 0:
                err(f"nut_play[{i}]", "an axial play needs screw_stiffness > 0 (the nut contact), got 0")

    @property
    def present(self) -> bool:
        return self != StructureSection()


@dataclass(frozen=True)
class EmulatorConfig:
    """The whole scenario file. ``robot`` is the loaded nominal model (not a YAML key)."""

    plant: PlantSection
    friction: FrictionSection = param(default=FrictionSection())
    self_locking: SelfLockSection = param(default=SelfLockSection())
    sensors: SensorSection = param(default=SensorSection())
    structure: StructureSection = param(default=StructureSection())
    firmware: FirmwareSection = param(default=FirmwareSection())
    latency_periods: int = param(rule=between(0, 100), default=0, doc="transport latency of a voltage command")
    # named scripted faults; absent -> an empty mapping (load_emulator normalises the default)
    faults: dict[str, FaultSpec] = param(default=())
    description: str = param(default="")
    # filled in by load_emulator
    source: str = dataclasses.field(default="<config>", metadata={"internal": True})
    robot: RobotParams | None = dataclasses.field(default=None, metadata={"internal": True})

    def _check(self, err: Err) -> None:
        if self.structure.present and self.plant.engine != "pinocchio":
            err("structure", f"the structural terms need plant.engine: pinocchio, got {self.plant.engine!r}")
        rate = self.plant.substeps / self.firmware.control_period
        if rate < MIN_SUBSTEP_RATE:
            err(
                "plant.substeps",
                f"{self.plant.substeps} substeps per {self.firmware.control_period:g} s period is "
                f"{rate:g} Hz; the integrator needs at least {MIN_SUBSTEP_RATE:g} Hz",
            )

    @property
    def substep(self) -> float:
        """The integrator step h [s]."""
        return self.firmware.control_period / self.plant.substeps


_INTERNAL = ("source", "robot")


def load_emulator(path: str) -> EmulatorConfig:
    """Load and fully validate a scenario file (and the nominal model it names)."""
    data = read_yaml(path)
    if isinstance(data, dict):
        for key in _INTERNAL:
            if key in data:
                raise ConfigError(str(path), key, f"unknown key {key!r}")
    cfg = build(EmulatorConfig, data, str(path))
    return finish_emulator(cfg, str(path))


def emulator_from_dict(data: Any, source: str) -> EmulatorConfig:
    """Build a scenario from parsed data (tests, experiments); ``plant.model`` is relative to ``source``."""
    return finish_emulator(build(EmulatorConfig, data, source), source)


def finish_emulator(cfg: EmulatorConfig, source: str) -> EmulatorConfig:
    """Load the nominal model, then check what needs it: the start pose and the thread angles."""
    from cpmctl.config import load_robot  # the nominal model file

    model_path = resolve_relative(source, cfg.plant.model)
    try:
        robot = load_robot(model_path)
    except ConfigError as err:
        if err.file == model_path and err.rule == "no such file":
            raise ConfigError(source, "plant.model", f"no such file: {model_path}") from None
        raise
    faults = cfg.faults if cfg.faults != () else types.MappingProxyType({})
    cfg = dataclasses.replace(cfg, source=source, robot=robot, faults=faults)
    _check_initial_pose(cfg)
    _check_lead_angles(cfg)
    return cfg


def _check_initial_pose(cfg: EmulatorConfig) -> None:
    from cpmctl.config.robot import JOINTS

    assert cfg.robot is not None
    for i, name in enumerate(JOINTS):
        lo, hi = getattr(cfg.robot.joint_limits, name)
        q = cfg.plant.initial_q[i]
        if not lo <= q <= hi:
            raise ConfigError(
                cfg.source,
                f"plant.initial_q[{i}]",
                f"{name} angle {q:g} rad is outside the joint limits [{lo:g}, {hi:g}] rad of {cfg.plant.model}",
            )


def screw_lead_angles(cfg: EmulatorConfig) -> tuple[float, float, float, float]:
    """lambda [rad] of [worm, shoulder, elbow, wrist screws]: screws atan(lead / (pi d_m)), lead =
    2 pi / lead_rho of the nominal model (cpm.yaml)."""
    import math

    from cpmctl.config.robot import ACTUATORS

    assert cfg.robot is not None
    sl = cfg.self_locking
    screws = []
    for name, dm in zip(ACTUATORS, sl.screw_mean_diameter, strict=True):
        lead = 2.0 * math.pi / getattr(cfg.robot.motors, name).lead_rho
        screws.append(math.atan(lead / (math.pi * dm)))
    return (sl.worm_lead_angle, *screws)


def _check_lead_angles(cfg: EmulatorConfig) -> None:
    """tan(lambda + phi) must stay finite with a margin (lambda + phi <= 80 deg)."""
    import math

    for i, (lam, phi) in enumerate(zip(screw_lead_angles(cfg), cfg.self_locking.friction_angle, strict=True)):
        if lam + phi > math.radians(80.0):
            key = "self_locking.worm_lead_angle" if i == 0 else f"self_locking.screw_mean_diameter[{i - 1}]"
            raise ConfigError(cfg.source, key, f"lead angle {lam:.4g} rad + friction angle {phi:.4g} rad "
                              "exceeds 80 deg: no such thread drives a load")
