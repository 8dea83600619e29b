"""The approach phase of PATH: the joint servo tracks the planned move to the path, then the
path law takes over (bumpless: the arm is at rest on the path, the law starts afresh there).

    start (PATH or TRAJECTORY)     wrist farther than approach.capture_distance from the path (or,
                                   for a PID start with trajectory_start, from sigma(trajectory_start))
      -> phase "approach"          q_ref, q'_ref from cpmctl.control.approach (exposed on the
                                   controller as q_ref / qd_ref, like HOLD and JOG), joint servo
                                   with the reference's acceleration as feedforward
      -> phase "follow"            once the move's reference has ended and the wrist is within
                                   approach.handover_distance of the path; settle_timeout later,
                                   within capture_distance is still handed over, farther is an
                                   APPROACH_TIMEOUT fault (the arm did not get there: never hand
                                   the path law a far start)
    stop during the approach       the move's time scale ramps to 0 over the move's blend time
                                   (deceleration within about the planned acceleration), then HOLD
    estop / faults                 as in PATH (the phase ends with the mode)

The planning here only gathers the inputs (pose, path, config); the math is in
:mod:`cpmctl.control.approach`.
"""

from __future__ import annotations

import math

import numpy as np

from cpmctl.config.runtime import ApproachConfig
from cpmctl.control.approach import (
    PL_T,
    PL_TA,
    plan_move,
    reference_k,
    target_pose,
)
from cpmctl.model.kinematics import wrist_output_k
from cpmctl.paths.kernels import path_point_k

MIN_STOP_S = 0.1  # s: the shortest ramp of the time scale in a stop during the approach
MOVING, HAND_OVER, FAILED = 0, 1, 2  # what ApproachPhase.step says


def wrist_point(q: np.ndarray, P: np.ndarray) -> np.ndarray:
    y = np.zeros(4)
    wrist_output_k(np.ascontiguousarray(q, dtype=float), P, y)
    return y


def approach_target(q0: np.ndarray, path, P: np.ndarray, axis_tolerance: float, arc0: float | None = None):
    """(y0, y*, distance): the wrist point at q0, where the approach goes, and how far that is [m].
    y* is the nearest path point, or sigma(arc0) when a trajectory must start there."""
    y0 = wrist_point(q0, P)
    if arc0 is None:
        y_star = path.nearest_point(y0[:3], axis_tolerance)
    else:
        sig = np.zeros(4)
        path_point_k(int(path.kind), np.ascontiguousarray(path.params()), float(arc0), sig, np.zeros(4))
        y_star = sig[:3].copy()
    return y0, y_star, float(np.linalg.norm(y0[:3] - y_star))


def path_distance(y: np.ndarray, path) -> float:
    """Euclidean distance [m] of the wrist point y (3,) to the path."""
    return float(path.transversal_distance(np.asarray(y, float)[None, :3])[0])


class ApproachPhase:
    """One planned approach: advance its time, give the servo its reference, say when it is done."""

    def __init__(self, cfg: ApproachConfig, q0: np.ndarray, path, P: np.ndarray, elbow_sign: float,
                 y_target: np.ndarray, to_point: bool, now: float):
        """``to_point``: hand over within handover_distance of y_target (a trajectory's first point),
        not of the path."""
        self.cfg = cfg
        self.P = P
        self.to_point = to_point
        self.arc0: float | None = None  # a PID trajectory's start arc, restored at the hand-over
        self.y_target = np.asarray(y_target, dtype=float)
        self.start_distance = float(np.linalg.norm(wrist_point(q0, P)[:3] - self.y_target))
        self.q_target = target_pose(self.y_target, path.psi, P, elbow_sign)
        self.plan = plan_move(q0, self.q_target, P, cfg.max_joint_velocity, cfg.max_joint_acceleration,
                              cfg.max_wrist_speed)
        self.duration = float(self.plan[PL_T])
        self.stop_time = max(MIN_STOP_S, float(self.plan[PL_TA]))
        self.started = now
        self.tau = 0.0  # s, time along the move (advances at `rate`)
        self.rate = 1.0  # 1 while moving, ramps to 0 in a stop
        self.rate_dot = 0.0  # [1/s]
        self.qdd_ref = np.zeros(4)  # the reference's acceleration [rad/s^2] (servo feedforward)
        self.ended_at = math.inf  # when the move's reference ended
        self.path = path
        self.distance = self.start_distance  # wrist to the path [m], once the move has ended
        self._y = np.zeros(4)

    def slow_down(self, dt: float) -> None:
        """One cycle of a stop: the time scale ramps to 0 over ``stop_time``."""
        self.rate = max(0.0, self.rate - dt / self.stop_time)
        self.rate_dot = -1.0 / self.stop_time if self.rate > 0.0 else 0.0

    def step(self, q: np.ndarray, dt: float, now: float, q_ref: np.ndarray, qd_ref: np.ndarray) -> int:
        """Advance and write q_ref, q'_ref; MOVING, HAND_OVER (path following takes over) or FAILED."""
        self.tau += self.rate * dt
        reference_k(self.plan, self.tau, self.rate, self.rate_dot, q_ref, qd_ref, self.qdd_ref)
        if self.tau < self.duration:
            return MOVING
        if self.ended_at == math.inf:
            self.ended_at = now
        wrist_output_k(q, self.P, self._y)
        self.distance = float(np.linalg.norm(self._y[:3] - self.y_target)) if self.to_point else \
            path_distance(self._y, self.path)
        if self.distance < self.cfg.handover_distance:
            return HAND_OVER
        if now - self.ended_at < self.cfg.settle_timeout:
            return MOVING
        return HAND_OVER if self.distance < self.cfg.capture_distance else FAILED

    def failure(self) -> str:
        return (f"the approach ended {self.distance * 1e3:.1f} mm from "
                f"{'its target' if self.to_point else 'the path'}, {self.cfg.settle_timeout:g} s after "
                f"its {self.duration:.2f} s move (path following takes over within "
                f"{self.cfg.capture_distance * 1e3:g} mm)")

    def describe(self, now: float) -> dict:
        return {
            "start_distance_mm": self.start_distance * 1e3,
            "target_mm": [float(v) * 1e3 for v in self.y_target],
            "target_q": [float(v) for v in self.q_target],
            "duration_s": self.duration,
            "elapsed_s": now - self.started,
            "progress": min(1.0, self.tau / self.duration),
            "stopping": self.rate < 1.0,
        }
