"""Experiment metrics on trajectories whose answers are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.experiments.metrics import run_metrics
from cpmctl.paths import CirclePath

VERTICAL = CirclePath("vertical", (0.5, 0.0, 0.0), 0.1, ((1, 0, 0), (0, 0, 1), (0, -1, 0)), 0.0)


def circle_points(c: CirclePath, radius, th, offset_normal=0.0):
    local = np.stack([radius * np.cos(th), radius * np.sin(th), np.full_like(th, offset_normal)], axis=1)
    return np.asarray(c.centre) + local @ np.asarray(c.frame, float)


def test_on_circle_at_speed_scores_zero():
    t = np.linspace(0, 6, 6001)
    w = 0.1 / 0.1
    y = circle_points(VERTICAL, 0.1, w * t)
    yd = np.gradient(y, t, axis=0)
    m = run_metrics(VERTICAL, t, y, yd, np.zeros_like(t), np.ones((len(t), 4)), 0.1, 1.0)
    assert m["transversal_max_mm"] < 1e-9
    assert m["speed_rms_error_mm_s"] == pytest.approx(0, abs=1e-2)
    assert m["inside_cylinder_max_mm"] < 1e-9
    assert m["voltage_tv_V_per_s"] == 0
    assert m["voltage_rms_V"] == pytest.approx(1.0)


def test_offsets_are_measured_in_the_circles_own_frame():
    t = np.linspace(0, 4, 4001)
    th = t.copy()
    # 3 mm outside radially and 4 mm off the plane (along Y_c3 = -Y): distance 5 mm everywhere.
    y = circle_points(VERTICAL, 0.103, th, offset_normal=0.004)
    assert np.allclose(VERTICAL.transversal_distance(y), 0.005)
    # 2 mm inside the cylinder: inside depth 2 mm.
    y_in = circle_points(VERTICAL, 0.098, th)
    m = run_metrics(
        VERTICAL, t, y_in, np.gradient(y_in, t, axis=0), np.full_like(t, 0.01), np.zeros((len(t), 4)), 0.1, 0.5
    )
    assert m["inside_cylinder_max_mm"] == pytest.approx(2.0)
    assert m["transversal_max_mm"] == pytest.approx(2.0)
    assert m["psi_max_deg"] == pytest.approx(np.degrees(0.01))
    # travelling at 0.098 m/s instead of 0.1: 2 mm/s speed error
    assert m["speed_rms_error_mm_s"] == pytest.approx(2.0, rel=1e-3)


def test_voltage_total_variation_per_second():
    t = np.linspace(0, 2, 2001)
    u = np.zeros((len(t), 4))
    u[:, 0] = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)  # 2 V jump every sample
    y = circle_points(VERTICAL, 0.1, t)
    m = run_metrics(VERTICAL, t, y, np.gradient(y, t, axis=0), np.zeros_like(t), u, 0.1, 0.5)
    assert m["voltage_tv_V_per_s"] == pytest.approx(2.0 * 2000 / 2.0)
    assert m["voltage_max_V"] == 1.0


def test_settle_time_longer_than_run_is_an_error():
    t = np.linspace(0, 1, 11)
    y = circle_points(VERTICAL, 0.1, t)
    with pytest.raises(ValueError, match="shorter than the settle time"):
        run_metrics(VERTICAL, t, y, y, t, np.zeros((11, 4)), 0.1, 2.0)
