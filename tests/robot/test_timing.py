"""TOPP-RA timing: limits respected between grid points, rest to rest, vectorised evaluation exact."""

import numpy as np
import pytest

from gflab.robot import rm65b as desc
from gflab.robot.timing import dwell, evaluate, sample_segments, time_path


def test_time_path_limits_and_rest_to_rest():
    rng = np.random.default_rng(3)
    qs = np.cumsum(rng.normal(0, 0.4, (6, 6)), axis=0)  # a curvy 6-waypoint spline
    seg = time_path("move", qs)
    t = np.linspace(0, seg.duration, 2000)
    q, qd, qdd = seg.sample(t)
    assert np.allclose(q[0], qs[0]) and np.allclose(q[-1], qs[-1])
    assert np.allclose(qd[[0, -1]], 0, atol=1e-9)
    assert np.max(np.abs(qd) / desc.V_MAX) <= 1.0
    assert np.max(np.abs(qdd) / desc.A_MAX) <= 1.0 + 1e-6
    # some joint actually works at a limit (time-optimal, not trivially slow)
    assert max(np.max(np.abs(qd) / desc.V_MAX), np.max(np.abs(qdd) / desc.A_MAX)) > 0.9
    # vectorised evaluation equals toppra's own
    for k, mine in enumerate(evaluate(seg.traj, t)):
        assert np.allclose(mine, seg.traj(t, k))


def test_path_speed_cap():
    qs = np.linspace([0, -0.5, -1.5, 0, -1.0, 0], [0.05, -0.45, -1.45, 0, -1.05, 0], 21)
    ss = np.linspace(0, 0.1, 21)  # "arc length" 0.1 m
    seg = time_path("approach", qs, ss, path_vel=0.1, path_acc=0.5)
    # 0.1 m at <= 0.1 m/s with 0.5 m/s² ramps: at least 1.2 s
    assert seg.duration >= 1.2 - 1e-6


def test_sample_segments_phases_and_rate():
    a = time_path("a", np.array([np.zeros(6), np.full(6, 0.5)]))
    b = dwell("b", np.full(6, 0.5), 0.333)
    c = time_path("c", np.array([np.full(6, 0.5), np.zeros(6)]))
    t, q, qd, qdd, phases = sample_segments([a, b, c])
    assert list(phases) == ["a", "b", "c"]
    assert phases["b"] == pytest.approx((a.duration, a.duration + 0.333))
    assert t[-1] == pytest.approx(a.duration + 0.333 + c.duration)
    assert np.allclose(np.diff(t)[:-1], 0.01)
    m = (t >= phases["b"][0]) & (t < phases["b"][1])
    assert np.allclose(q[m], 0.5) and np.allclose(qd[m], 0)
    assert np.allclose(q[-1], 0) and np.allclose(q[0], 0)
