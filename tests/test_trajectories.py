"""The desired trajectory kernel desired(): X_d follows its documented law, Xdot_d is the time
derivative of X_d (finite differences), f_d is the documented force law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from haptic_model.trajectories import TrajectoryParams, desired

EXT = np.zeros(7)


def _paper():
    return TrajectoryParams(
        kind="paper",
        h=0.15,
        k=0.02,
        r=0.04,
        z1=-0.11,
        z2=0.006,
        omega=1.7,
        omega2=7.3,
        omega3=4.1,
        f1=3.0,
        f2=1.4,
    )


def _waypoints():
    rows = [
        [0.0, 0.15, 0.00, -0.10, 1.0],
        [0.7, 0.17, 0.02, -0.11, 3.0],
        [1.5, 0.14, -0.01, -0.09, 2.0],
        [2.1, 0.16, 0.03, -0.12, 4.5],
    ]
    return TrajectoryParams(kind="waypoints", waypoints=rows)


def _ref(params, t):
    tp, table = params.pack()
    return np.array(desired(tp, table, EXT, t))


def _fd_velocity(params, t, eps=1e-6):
    return (_ref(params, t + eps)[:3] - _ref(params, t - eps)[:3]) / (2 * eps)


def test_paper_path_and_force_are_the_documented_circle_sinusoid_and_force_law():
    p = _paper()
    for t in np.random.default_rng(11).uniform(0.0, 5.0, 40):
        x, y, z, _, _, _, f = _ref(p, t)
        assert math.isclose(x, p.h + p.r * math.cos(p.omega * t), abs_tol=1e-14)
        assert math.isclose(y, p.k + p.r * math.sin(p.omega * t), abs_tol=1e-14)
        assert math.isclose(z, p.z1 + p.z2 * math.sin(p.omega2 * t), abs_tol=1e-14)
        assert math.isclose(f, p.f1 + p.f2 * math.sin(p.omega3 * t), abs_tol=1e-13)


@pytest.mark.parametrize("make", [_paper, _waypoints], ids=["paper", "waypoints"])
def test_desired_velocity_is_the_time_derivative_of_the_desired_position(make):
    p = make()
    for t in np.random.default_rng(12).uniform(0.01, 2.09, 60):
        v = _ref(p, t)[3:6]
        assert np.allclose(v, _fd_velocity(p, t), rtol=1e-6, atol=1e-8), t


def test_waypoints_pass_through_every_row_at_rest():
    p = _waypoints()
    for row in np.asarray(p.waypoints):
        r = _ref(p, row[0])
        assert np.allclose(r[:3], row[1:4], atol=1e-14)
        assert np.allclose(r[3:6], 0.0, atol=1e-12)
        assert math.isclose(r[6], row[4], abs_tol=1e-14)
