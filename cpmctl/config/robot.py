"""Schema of ``config/cpm.yaml``: the nominal CPM model the controller believes (paper Sec. III).

Every quantity is SI. Each link's inertial data is given in its own Denavit-Hartenberg frame
(frame i sits at the distal end of link i, see :mod:`cpmctl.model.layout`). The linear
actuators' own mass is listed with each actuator; :mod:`cpmctl.model.inertia` averages its
inertia over the stroke into the parent link, as the paper does, to form the nominal model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from cpmctl.config.schema import between, each, ge, gt, param

JOINTS = ("waist", "shoulder", "elbow", "wrist")
LINKS = ("turret", "upper_arm", "forearm", "end_effector")
ACTUATORS = ("shoulder", "elbow", "wrist")

Err = Callable[[str, str], None]


def wire_voltage_max() -> float:
    """The largest |u| a VOLTAGE_CMD can carry [V] (firmware_protocol's message table: 14 bits
    signed at VOLTAGE_LSB, +-32.764 V)."""
    from firmware_protocol import MsgId
    from firmware_protocol.messages import SPEC_BY_ID

    sigs = [s for s in SPEC_BY_ID[MsgId.VOLTAGE_CMD].signals if s.unit == "V"]
    return min(min(s.physical_max, -s.physical_min) for s in sigs)


def _voltage_rule(v: float) -> str | None:
    top = wire_voltage_max()
    if not 0.0 < v <= top:
        return (f"must be in (0, {top:g}] V: a larger voltage cannot be sent (VOLTAGE_CMD saturates at "
                f"+-{top:g} V), got {v:g}")
    return None


@dataclass(frozen=True)
class Geometry:
    d1: float = param(unit="m", rule=gt(0), doc="shoulder axis height above the base frame")
    a2: float = param(unit="m", rule=gt(0), doc="upper arm: shoulder to elbow")
    a3: float = param(unit="m", rule=gt(0), doc="forearm: elbow to wrist (the output point of h)")
    a4: float = param(unit="m", rule=ge(0), doc="end-effector link: wrist to tool")


def _inertia_rule(v: tuple) -> str | None:
    """A 3x3 inertia about the COM: symmetric, positive definite, triangle inequality."""
    I = v
    for i in range(3):
        for j in range(i + 1, 3):
            if abs(I[i][j] - I[j][i]) > 1e-12 * (1 + abs(I[i][j])):
                return f"must be symmetric, [{i}][{j}]={I[i][j]:g} but [{j}][{i}]={I[j][i]:g}"
    # Sylvester's criterion
    m1 = I[0][0]
    m2 = I[0][0] * I[1][1] - I[0][1] * I[1][0]
    m3 = (
        I[0][0] * (I[1][1] * I[2][2] - I[1][2] * I[2][1])
        - I[0][1] * (I[1][0] * I[2][2] - I[1][2] * I[2][0])
        + I[0][2] * (I[1][0] * I[2][1] - I[1][1] * I[2][0])
    )
    if not (m1 > 0 and m2 > 0 and m3 > 0):
        return "must be positive definite (an inertia tensor about the centre of mass)"
    xx, yy, zz = I[0][0], I[1][1], I[2][2]
    if xx + yy < zz or yy + zz < xx or zz + xx < yy:
        return f"principal moments violate the triangle inequality ({xx:g}, {yy:g}, {zz:g})"
    return None


@dataclass(frozen=True)
class Link:
    mass: float = param(unit="kg", rule=gt(0))
    com: tuple[float, ...] = param(unit="m", shape=(3,), doc="centre of mass in the link's DH frame")
    inertia: tuple[tuple[float, ...], ...] = param(
        unit="kg m^2", shape=(3, 3), rule=_inertia_rule, doc="inertia about the COM, DH-frame axes"
    )


@dataclass(frozen=True)
class Links:
    turret: Link
    upper_arm: Link
    forearm: Link
    end_effector: Link


@dataclass(frozen=True)
class Actuator:
    """Linear actuator of (14): d = sqrt(a^2 + h^2 - 2 a h cos(q + beta)) - L."""

    a: float = param(unit="m", rule=gt(0), doc="joint axis to the rod-end pin on the driven link")
    h: float = param(unit="m", rule=gt(0), doc="joint axis to the housing pivot on the parent link")
    beta: float = param(unit="rad", rule=between(-2 * math.pi, 2 * math.pi), doc="mounting angle")
    L: float = param(unit="m", rule=gt(0), doc="pin-to-pin length at zero extension (housing)")
    stroke: tuple[float, ...] = param(unit="m", shape=(2,), rule=each(ge(0)), doc="[d_min, d_max]")
    housing_angle: float = param(
        unit="rad",
        rule=between(-2 * math.pi, 2 * math.pi),
        doc="direction of the housing pivot in the parent link's DH frame (x axis = 0)",
    )
    housing_mass: float = param(unit="kg", rule=ge(0), doc="motor + housing, spread over L from the pivot")
    rod_mass: float = param(unit="kg", rule=ge(0), doc="push rod, spread over L back from the rod end")

    def _check(self, err: Err) -> None:
        d_min, d_max = self.stroke
        if not d_max > d_min:
            err("stroke", f"must be [d_min, d_max] with d_max > d_min, got [{d_min:g}, {d_max:g}]")
        # The triangle (a, h, L + d) must close: |a - h| <= L + d <= a + h.
        if self.L + d_min < abs(self.a - self.h) or self.L + d_max > self.a + self.h:
            err(
                "stroke",
                f"actuator triangle cannot close: L + d spans [{self.L + d_min:g}, {self.L + d_max:g}]"
                f" m but must lie in [|a-h|, a+h] = [{abs(self.a - self.h):g}, {self.a + self.h:g}] m",
            )


@dataclass(frozen=True)
class Actuators:
    shoulder: Actuator
    elbow: Actuator
    wrist: Actuator


@dataclass(frozen=True)
class WaistMotor:
    """Waist DC motor through a worm gear, (13): J_m q_m'' + B q_m' = K u - tau/r, q_m = r q1."""

    gear_ratio: float = param(unit="1", rule=gt(0), doc="r_1, motor turns per waist turn")
    J_m: float = param(unit="kg m^2", rule=gt(0), doc="rotor inertia")
    B: float = param(unit="N m s/rad", rule=ge(0), doc="viscous + back-EMF damping at the motor")
    K: float = param(unit="N m/V", rule=gt(0), doc="torque per volt (K_t / R)")


@dataclass(frozen=True)
class LinearMotor:
    """Actuator motor referred to the extension, (13): J_m d'' + B d' = K u - F/(r rho)."""

    gear_ratio: float = param(unit="1", rule=gt(0), doc="r_i, motor to lead-screw")
    lead_rho: float = param(unit="rad/m", rule=gt(0), doc="rho_i = 2 pi / lead")
    J_m: float = param(unit="kg m", rule=gt(0), doc="rotor inertia referred to d (J_rotor r rho)")
    B: float = param(unit="N s", rule=ge(0), doc="damping referred to d (b_motor r rho)")
    K: float = param(unit="N m/V", rule=gt(0), doc="torque per volt (K_t / R)")


@dataclass(frozen=True)
class Motors:
    waist: WaistMotor
    shoulder: LinearMotor
    elbow: LinearMotor
    wrist: LinearMotor


@dataclass(frozen=True)
class JointLimits:
    waist: tuple[float, ...] = param(unit="rad", shape=(2,))
    shoulder: tuple[float, ...] = param(unit="rad", shape=(2,))
    elbow: tuple[float, ...] = param(unit="rad", shape=(2,))
    wrist: tuple[float, ...] = param(unit="rad", shape=(2,))

    def _check(self, err: Err) -> None:
        for name in JOINTS:
            lo, hi = getattr(self, name)
            if not hi > lo:
                err(name, f"must be [min, max] with max > min, got [{lo:g}, {hi:g}]")


@dataclass(frozen=True)
class Encoders:
    extension_resolution: float = param(unit="m", rule=gt(0), doc="linear-actuator encoder step")
    waist_counts_per_rev: float = param(unit="1/rev", rule=gt(0), doc="waist motor encoder")


@dataclass(frozen=True)
class RobotParams:
    """The whole of cpm.yaml."""

    geometry: Geometry
    links: Links
    actuators: Actuators
    motors: Motors
    joint_limits: JointLimits
    encoders: Encoders
    voltage_limit: float = param(
        unit="V", rule=lambda v: _voltage_rule(v), doc="PWM amplifier saturation |u_i|; at most the wire's range"
    )
    gravity: float = param(unit="m/s^2", rule=ge(0), default=9.80665)
    description: str = param(default="")

    def _check(self, err: Err) -> None:
        # Each actuator must stay inside (0, pi) of q + beta over its joint range, where l_i is
        # monotonic and invertible, and the joint range must map inside the stroke.
        for i, name in enumerate(ACTUATORS):
            act: Actuator = getattr(self.actuators, name)
            lo, hi = getattr(self.joint_limits, JOINTS[i + 1])
            th_lo, th_hi = lo + act.beta, hi + act.beta
            if not (0.0 < th_lo and th_hi < math.pi):
                err(
                    f"actuators.{name}.beta",
                    f"joint range [{lo:g}, {hi:g}] rad plus beta {act.beta:g} gives q+beta in "
                    f"[{th_lo:g}, {th_hi:g}] rad; it must stay inside (0, pi), where l is invertible",
                )
            for q, bound in ((lo, "min"), (hi, "max")):
                d = math.sqrt(act.a**2 + act.h**2 - 2 * act.a * act.h * math.cos(q + act.beta)) - act.L
                if d < act.stroke[0] - 1e-12 or d > act.stroke[1] + 1e-12:
                    err(
                        f"joint_limits.{JOINTS[i + 1]}",
                        f"joint {bound} {q:g} rad needs extension {d:g} m, outside the stroke "
                        f"[{act.stroke[0]:g}, {act.stroke[1]:g}] m of actuators.{name}",
                    )
