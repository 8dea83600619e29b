"""Bad states: the circle's centre, a path through the elbow singularity, an actuator without
authority (for both laws), non-finite inputs, an unreachable PID reference, a PID reference that
would start from pi on the circle's axis. Each is reported in the flags and
diagnostics, and the volts are finite (zero when singular)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from cpmctl.control import layout as L
from cpmctl.control.runner import PathFollower, PidTracker
from cpmctl.model import layout as ML
from cpmctl.model.kinematics import inverse_kinematics_k
from cpmctl.paths import CirclePath

VERTICAL = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def ik(control, y):
    q = np.zeros(4)
    assert inverse_kinematics_k(np.asarray(y, float), control.model.P, float(control.elbow_sign), q) == 0
    return q


def assert_zero_volts(ctl, flags, bit):
    assert flags & bit
    assert np.all(ctl.u == 0.0)
    assert ctl.diag[L.D_SINGULAR] == 1.0
    assert ctl.diag[L.D_FLAGS] == flags
    assert np.all(np.isfinite(ctl.diag))


@pytest.mark.parametrize("mode", ["robust", "state_feedback"])
def test_start_at_the_circle_centre_is_reported_singular_with_zero_volts(control, mode):
    path = control.path("paper-fig4")
    ctl = PathFollower(control.model.P, path, control.tfl_gains(mode))
    q = ik(control, [*path.centre, 0.0])
    flags = ctl.step(q, np.array([0.01, -0.02, 0.03, 0.0]), 1e-3)
    assert_zero_volts(ctl, flags, L.F_CENTRE)
    assert ctl.diag[L.D_RHO_C] < 1e-12
    assert ctl.diag[L.D_DISTANCE] == pytest.approx(path.radius)
    # 2 mm from the axis (inside the 5 mm tolerance): still refused; 2 cm: fine
    for offset, refused in ((0.002, True), (0.02, False)):
        q = ik(control, [path.centre[0] + offset, path.centre[1], path.centre[2], 0.0])
        flags = ctl.step(q, np.zeros(4), 1e-3)
        assert bool(flags & L.F_CENTRE) is refused
        assert np.all(np.isfinite(ctl.u))
        assert ctl.diag[L.D_RHO_C] == pytest.approx(offset)


def test_path_through_the_elbow_singularity_is_reported_with_zero_volts(control):
    """A vertical circle through the fully stretched arm: wrist at reach a2 + a3 from the shoulder."""
    P = control.model.P
    reach = P[ML.A2] + P[ML.A3]
    path = CirclePath("through-singularity", (reach - 0.1, 0.0, P[ML.D1]), 0.1, VERTICAL)
    ctl = PathFollower(P, path, control.tfl_gains("robust"))
    margins = []
    for theta in (0.6, 0.3, 0.1, 0.03):  # approaching the stretched pose at theta = 0
        q = ik(control, path.point(theta * path.radius))
        flags = ctl.step(q, np.zeros(4), 1e-3)
        margins.append(ctl.diag[L.D_MARGIN])
        assert np.all(np.isfinite(ctl.u)) and np.abs(ctl.u).max() <= control.model.voltage_limit
    assert margins == sorted(margins, reverse=True) and margins[-1] < 0.1 * margins[0]
    q = ik(control, path.point(0.0))
    assert abs(q[2]) < 1e-6  # q3 = 0: shoulder and elbow links aligned
    flags = ctl.step(q, np.array([0.0, 0.05, -0.05, 0.0]), 1e-3)
    assert_zero_volts(ctl, flags, L.F_SINGULAR)
    assert ctl.diag[L.D_MARGIN] < control.controllers.singularity.margin_floor


def test_actuator_without_authority_is_reported_with_zero_volts(control):
    P = control.model.P
    beta2 = P[ML.act_index(0, ML.ACT_BETA)]
    q = np.array([0.0, math.pi - beta2, -1.5, 1.0])  # shoulder: sin(q2 + beta2) = 0, dl/dq = 0
    ctl = PathFollower(P, control.path("paper-fig3"), control.tfl_gains("robust"))
    flags = ctl.step(q, np.zeros(4), 1e-3)
    assert_zero_volts(ctl, flags, L.F_AUTHORITY)
    assert ctl.diag[L.D_AUTHORITY] < 1e-9


@pytest.mark.parametrize("bad", [(0, math.nan), (5, math.inf), (3, -math.inf)])
def test_non_finite_measurements_give_zero_volts(control, bad):
    path = control.path("paper-fig3")
    for cls, gains in ((PathFollower, control.tfl_gains("robust")), (PidTracker, control.pid_gains())):
        ctl = cls(control.model.P, path, gains)
        x = np.concatenate([ik(control, path.point(0.0)), np.zeros(4)])
        x[bad[0]] = bad[1]
        flags = ctl.step(x[:4].copy(), x[4:].copy(), 1e-3)
        assert_zero_volts(ctl, flags, L.F_NONFINITE)


def test_huge_rates_are_clipped_to_the_voltage_limit_and_flagged(control):
    path = control.path("paper-fig3")
    ctl = PathFollower(control.model.P, path, control.tfl_gains("robust"))
    flags = ctl.step(ik(control, path.point(0.0)), np.array([5.0, -8.0, 9.0, 20.0]), 1e-3)
    assert flags & L.F_SATURATED and not flags & L.F_ZERO_OUTPUT
    assert np.abs(ctl.u).max() == control.model.voltage_limit
    assert ctl.diag[L.D_SATURATED] == 1.0
    assert np.abs(ctl.diag[L.D_U_RAW : L.D_U_RAW + 4]).max() > control.model.voltage_limit


def test_pid_reference_out_of_reach_gives_zero_volts(control):
    far = CirclePath("far", (2.0, 0.0, 0.2), 0.1, VERTICAL)
    ctl = PidTracker(control.model.P, far, control.pid_gains())
    flags = ctl.step(ik(control, control.path("paper-fig3").point(0.0)), np.zeros(4), 1e-3)
    assert_zero_volts(ctl, flags, L.F_IK)


def test_unknown_path_kind_gives_zero_volts(control):
    bogus = SimpleNamespace(kind=42, params=lambda: np.zeros(14))
    q = ik(control, control.path("paper-fig3").point(0.0))
    for cls, gains in ((PathFollower, control.tfl_gains("robust")), (PidTracker, control.pid_gains())):
        ctl = cls(control.model.P, bogus, gains)
        assert_zero_volts(ctl, ctl.step(q, np.zeros(4), 1e-3), L.F_PATH)


# The PID is held to the same singularity floors (PG_AUTH_FLOOR, PG_CENTRE_TOL) as the path follower.
def test_pid_gives_zero_volts_where_an_actuator_has_no_authority(control):
    P = control.model.P
    beta2 = P[ML.act_index(0, ML.ACT_BETA)]
    q = np.array([0.0, math.pi - beta2, -1.5, 1.0])  # shoulder: sin(q2 + beta2) = 0, so dl/dq = 0 (14)
    pid = PidTracker(P, control.path("paper-fig3"), control.pid_gains())
    flags = pid.step(q, np.zeros(4), 1e-3)
    assert flags & L.F_AUTHORITY
    assert np.all(pid.u == 0.0) and pid.diag[L.D_SINGULAR] == 1.0
    assert pid.diag[L.D_AUTHORITY] < 1e-9
    # a pose with authority (on the path) drives again: the floor, not the kernel, refused
    flags = pid.step(ik(control, control.path("paper-fig3").point(0.0)), np.zeros(4), 1e-3)
    assert not flags & L.F_ZERO_OUTPUT
    assert pid.diag[L.D_AUTHORITY] > control.controllers.singularity.authority_floor


def test_pid_reference_does_not_start_on_the_circle_axis(control):
    path = control.path("paper-fig4")
    tol = control.controllers.singularity.centre_tolerance
    pid = PidTracker(control.model.P, path, control.pid_gains())
    # 2 mm from the axis, inside the 5 mm tolerance: pi(h(q)) is no start for s_ref
    q = ik(control, [path.centre[0] + 0.4 * tol, path.centre[1], path.centre[2], 0.0])
    flags = pid.step(q, np.zeros(4), 1e-3)
    assert flags & L.F_CENTRE and np.all(pid.u == 0.0)
    assert pid.state[L.PS_REF_STARTED] == 0.0  # it waits
    # told where to start (PidTracker.start_at), it needs no projection and drives from there
    pid.start_at(0.0)
    flags = pid.step(q, np.zeros(4), 1e-3)
    assert not flags & L.F_ZERO_OUTPUT
    assert np.any(pid.u != 0.0)
    # from 4 tolerances off the axis the projection is defined: it starts there by itself
    fresh = PidTracker(control.model.P, path, control.pid_gains())
    q = ik(control, [path.centre[0] + 4 * tol, path.centre[1], path.centre[2], 0.0])
    flags = fresh.step(q, np.zeros(4), 1e-3)
    assert not flags & L.F_CENTRE and fresh.state[L.PS_REF_STARTED] == 1.0
