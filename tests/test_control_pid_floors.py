"""The PID baseline honours the two singularity floors it is packed with (PG_AUTH_FLOOR,
PG_CENTRE_TOL), as the config's ``singularity:`` section documents for every law: u = 0 when an
actuator has lost authority (|dl/dq| = 0 where the actuator is aligned with its link), and the
reference does not start from pi(h(q)) where pi is undefined (on the circle's axis)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmctl.control import layout as L
from cpmctl.control.runner import PidTracker
from cpmctl.model import layout as ML
from cpmctl.model.kinematics import inverse_kinematics_k


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def ik(control, y):
    q = np.zeros(4)
    assert inverse_kinematics_k(np.asarray(y, float), control.model.P, float(control.elbow_sign), q) == 0
    return q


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
