"""The experiments of the paper (Sec. V) and the robustness sweep, as data.

Start poses are given in the path's own frame: (radial offset beyond the curve, angle theta,
offset along the plane normal Y_c3; :meth:`offset_point` of the path spec), so a reader can see how
far off the path each run starts, and `cpmctl experiment NAME --path OTHER` moves them with it.
"""

from __future__ import annotations

from dataclasses import dataclass

from cpmctl.control.laws import BY_CLI_NAME


@dataclass(frozen=True)
class RunSpec:
    name: str  # the RUN key of the JSON contract
    controller: str  # a law's name of cpmctl.control.laws (the daemon's start command)
    trajectory_start: float | None = None  # trajectory tracking only: reference arc position at t = 0 [m]

    def __post_init__(self) -> None:
        if self.controller not in BY_CLI_NAME:
            raise ValueError(f"run {self.name!r}: {self.controller!r} is not a law of cpmctl.control.laws")


@dataclass(frozen=True)
class Experiment:
    name: str
    path: str  # a named path of controller.yaml
    runs: tuple[RunSpec, ...]
    duration_s: float  # default run length [s]
    settle_s: float  # converged metrics use t >= settle_s (<= 3 s)
    start_radial_m: float  # start beyond the curve, radially [m]
    start_theta_rad: float  # start angle in the path's frame [rad]
    start_normal_m: float  # start off the plane, along Y_c3 [m]
    speed_m_s: float = 0.1  # eta_2^2ref
    # A wider path-deviation bound than controller.yaml's, for BOTH runs, where a run is meant to
    # leave the path (the PID cutting across); the daemon would otherwise stop it, rightly.
    deviation_limit_m: float | None = None
    # approach.capture_distance for BOTH runs, where the run is meant to start the path law itself
    # from an initial error (the approach governor would first move the arm onto the path).
    capture_distance_m: float | None = None


# approach.capture_distance of the paper's experiments: farther than any start of theirs, so that
# each law starts from its initial error as the paper has it (no approach governor).
DIRECT_START_M = 1.0

EXPERIMENTS = {
    # Fig. 3: the vertical circle, the same K for both runs; only the robust terms differ.
    "robust-vs-state-feedback": Experiment(
        name="robust-vs-state-feedback",
        path="paper-fig3",
        runs=(RunSpec("robust", "robust"), RunSpec("state_feedback", "state-feedback")),
        duration_s=10.0,
        settle_s=2.0,
        start_radial_m=0.02,
        start_theta_rad=0.0,
        start_normal_m=0.01,
        # Fig. 3 compares the two laws converging from a 22 mm initial error: capture it.
        capture_distance_m=DIRECT_START_M,
    ),
    # Figs. 4-6: the horizontal circle, a large initial error: the wrist starts 60 mm outside the
    # cylinder and 30 mm above the plane at theta = pi. The trajectory tracker's time
    # parametrisation starts where the parametrisation does, at sigma(0) (theta = 0), on the
    # far side, as a time-indexed trajectory does; path following needs no such choice.
    "path-vs-trajectory": Experiment(
        name="path-vs-trajectory",
        path="paper-fig4",
        runs=(RunSpec("path_following", "robust"), RunSpec("pid_tracking", "pid", trajectory_start=0.0)),
        duration_s=10.0,
        settle_s=3.0,
        start_radial_m=0.06,
        start_theta_rad=3.141592653589793,
        start_normal_m=0.03,
        deviation_limit_m=0.25,
        # Figs. 4-6 show path following converging from a 67 mm initial error and the PID tracker
        # starting its trajectory at sigma(0), ~0.27 m away, on purpose: both start their laws directly.
        capture_distance_m=DIRECT_START_M,
    ),
}

# The sweep runs the Fig. 3 set-up on random true plants.
SWEEP_BASE = "robust-vs-state-feedback"
SWEEP_RANGE = 0.40  # every plant parameter within +-40 % of nominal
SWEEP_FRICTION = (0.5, 2.0)  # friction scaled by a factor in this range

# Every experiment `cpmctl experiment NAME` knows.
NAMES = (*EXPERIMENTS, "robustness-sweep", "approach")
