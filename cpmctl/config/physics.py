"""Config bounds that come from the physics of the arm in cpm.yaml (issue 11 item 6).

The daemon's limits in controller.yaml are checked against what the model says the actuators
can do at the voltage limit. Each refusal names the key, the bound and where the bound comes
from. Pure arithmetic on the validated config objects: no numba, no I/O.

Top speeds at the voltage limit V, from the motor equations (13) at steady state with no load
(J d'' = 0, F = 0):
  * linear actuator i:  B_i d' = K_i V            ->  d'_max = K_i V / B_i             [m/s]
    joint i (q' = d' / l_i'(q)): slowest where |l_i'| is largest over the joint range, fastest
    where it is smallest;
  * waist:  B q_m' = K V,  q_1 = q_m / r_1       ->  q1'_max = K V / (B r_1)           [rad/s].
A gravity load that helps the motion adds at most its own hold voltage (about 1.6 V of 24 in
cpm.yaml): the plausibility bounds keep a factor of 2 above the no-load top speed for that and
for the model's uncertainty (the emulator's plant differs by up to 40 % in B / K).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from cpmctl.config.robot import ACTUATORS, JOINTS, RobotParams

Err = Callable[[str, str], None]

PLAUSIBLE_MIN = 2.0  # a plausibility bound is at least this times the no-load top speed ...
PLAUSIBLE_MAX = 20.0  # ... and at most this (beyond, it lets any glitch through: 20x = 5 mm / ms)
SAMPLES = 200  # points over a joint range where |l'| is evaluated


def extension_top_speed(robot: RobotParams, name: str) -> float:
    """d'_max = K V / B of actuator ``name`` [m/s]."""
    m = getattr(robot.motors, name)
    return m.K * robot.voltage_limit / m.B


def waist_top_speed(robot: RobotParams) -> float:
    """q1'_max = K V / (B r_1) [rad/s]."""
    m = robot.motors.waist
    return m.K * robot.voltage_limit / (m.B * m.gear_ratio)


def lever_range(robot: RobotParams, name: str) -> tuple[float, float]:
    """min and max of |dl/dq| over the joint range [m/rad], l(q) of (14)."""
    act = getattr(robot.actuators, name)
    lo, hi = getattr(robot.joint_limits, JOINTS[ACTUATORS.index(name) + 1])
    vals = []
    for k in range(SAMPLES + 1):
        th = lo + (hi - lo) * k / SAMPLES + act.beta
        length = math.sqrt(act.a**2 + act.h**2 - 2.0 * act.a * act.h * math.cos(th))
        vals.append(abs(act.a * act.h * math.sin(th) / length))
    return min(vals), max(vals)


def joint_top_speeds(robot: RobotParams) -> tuple[list[float], list[float]]:
    """Per joint, the top speed at the voltage limit where it is slowest and where it is fastest
    over its range [rad/s]."""
    w = waist_top_speed(robot)
    slow, fast = [w], [w]
    for name in ACTUATORS:
        v = extension_top_speed(robot, name)
        lmin, lmax = lever_range(robot, name)
        slow.append(v / lmax)
        fast.append(v / lmin)
    return slow, fast


def wrist_top_speed(robot: RobotParams) -> float:
    """An upper bound on the wrist point's speed [m/s]: each joint at its fastest, times its
    largest lever to the wrist point (waist and shoulder a2 + a3, elbow a3; q4 does not move it)."""
    _, fast = joint_top_speeds(robot)
    g = robot.geometry
    return (g.a2 + g.a3) * (fast[0] + fast[1]) + g.a3 * fast[2]


def check_against_robot(cfg, robot: RobotParams, err: Err) -> None:
    """The runtime sections of controller.yaml (``cfg``) against the arm in cpm.yaml."""
    V = robot.voltage_limit
    slow, _ = joint_top_speeds(robot)
    for i, name in enumerate(JOINTS):
        v = cfg.jog.max_joint_velocity[i]
        if v > slow[i]:
            err(f"jog.max_joint_velocity[{i}]",
                f"must be <= {slow[i]:.3g} rad/s, the {name} joint's top speed at the {V:g} V voltage_limit "
                f"of cpm.yaml where it is slowest (K V / B of its motor), got {v:g}")
    vmax = wrist_top_speed(robot)
    for key, v in (("safety.max_path_speed", cfg.safety.max_path_speed),
                   ("jog.max_cartesian_velocity", cfg.jog.max_cartesian_velocity)):
        if v > vmax:
            err(key, f"must be <= {vmax:.3g} m/s, the fastest the wrist can move with every joint at its top "
                f"speed at the {V:g} V voltage_limit of cpm.yaml, got {v:g}")
    ext = max(extension_top_speed(robot, n) for n in ACTUATORS)
    waist = waist_top_speed(robot)
    for key, v, top, unit in (("estimator.max_extension_rate", cfg.estimator.max_extension_rate, ext, "m/s"),
                              ("estimator.max_waist_rate", cfg.estimator.max_waist_rate, waist, "rad/s")):
        lo, hi = PLAUSIBLE_MIN * top, PLAUSIBLE_MAX * top
        if not lo <= v <= hi:
            err(key, f"must be in [{lo:.3g}, {hi:.3g}] {unit}: {PLAUSIBLE_MIN:g} to {PLAUSIBLE_MAX:g} times the "
                f"top speed {top:.3g} {unit} at the {V:g} V voltage_limit of cpm.yaml (below, real motion "
                f"reads as implausible; above, the check lets glitches through), got {v:g}")


def check_law_bounds(cfg, err: Err) -> None:
    """Safety limits against the law's own (both in controller.yaml)."""
    law = cfg.controllers.singularity.margin_floor
    floor = cfg.safety.singularity_margin_floor
    if not law < floor < 1.0:
        err("safety.singularity_margin_floor",
            f"must be above controllers.singularity.margin_floor ({law:g}), where the law itself zeroes u, so the "
            f"supervisor stops the arm first, and below 1 (rcond_1 <= 1); got {floor:g}")
    s = cfg.safety
    radius = min(sec.to_path(name).axis_clearance for name, sec in cfg.paths.items())
    bound = s.deviation_limit + s.deviation_per_speed * s.max_path_speed
    if not bound < radius:
        err("safety.deviation_limit",
            f"deviation_limit + deviation_per_speed x max_path_speed = {bound:g} m must be below the smallest "
            f"path radius ({radius:g} m): a wrist on a path's axis would pass as on the path (an ellipse's "
            f"radius here is its smaller semi-axis); got deviation_limit {s.deviation_limit:g}")
