"""FK/Jacobian consistency and the damped-least-squares IK (seeds, limits, 180° symmetry, closest)."""

import math

import numpy as np
import pytest

from gflab.errors import IKError, PlanningError
from gflab.geometry import make_T, rot_x, rot_z, rotation_angle
from gflab.robot import rm65b as desc
from gflab.robot.ik import solve_ik, symmetric_twins
from gflab.robot.kinematics import fk, get_robot, jacobian


def test_jacobian_matches_finite_differences():
    import pinocchio as pin

    rng = np.random.default_rng(1)
    for q in rng.uniform(desc.Q_LOWER * 0.8, desc.Q_UPPER * 0.8, size=(5, 6)):
        J = jacobian(q)
        T0 = fk(q)
        h = 1e-7
        for k in range(6):
            dq = np.zeros(6)
            dq[k] = h
            T1 = fk(q + dq)
            v = (T1[:3, 3] - T0[:3, 3]) / h
            w = pin.log3(T1[:3, :3] @ T0[:3, :3].T) / h  # world-aligned angular velocity
            assert np.allclose(J[:3, k], v, atol=1e-5)
            assert np.allclose(J[3:, k], w, atol=1e-5)


def test_ik_round_trip_random_configurations():
    robot = get_robot()
    rng = np.random.default_rng(2)
    n_ok = 0
    for q_true in rng.uniform([-2.5, -1.5, -2.0, -2.5, -1.8, -3.0], [2.5, 1.5, 2.0, 2.5, 1.8, 3.0], size=(20, 6)):
        T = robot.fk(q_true)
        # seeded near the answer: must converge to the same pose
        q = solve_ik(T, q_true + rng.normal(0, 0.1, 6))
        Tq = robot.fk(q)
        assert np.linalg.norm(Tq[:3, 3] - T[:3, 3]) < 1e-5
        assert rotation_angle(Tq[:3, :3], T[:3, :3]) < 1e-5
        assert robot.within_limits(q)
        n_ok += 1
    assert n_ok == 20


def test_ik_symmetry_and_closest_solution():
    robot = get_robot()
    T = make_T(rot_x(math.pi) @ rot_z(0.4), [0.32, 0.05, 0.05])
    q_a = solve_ik(T, desc.Q_HOME)
    # the gripper turned by pi about tcp z is the same grasp: with a reference near it, IK picks that twin
    q_ref = q_a.copy()
    q_ref[5] += math.pi
    q_b = solve_ik(T, q_ref)
    assert abs(abs(q_b[5] - q_a[5]) - math.pi) < 1e-4
    assert np.allclose(q_b[:5], q_a[:5], atol=1e-4)
    T_b = robot.fk(q_b)
    assert np.allclose(T_b[:3, 3], T[:3, 3], atol=1e-5)
    assert np.allclose(T_b[:3, 2], T[:3, 2], atol=1e-5)       # same approach axis
    assert np.allclose(T_b[:3, 0], -T[:3, 0], atol=1e-5)      # closing axis reversed
    # without symmetry the exact pose is returned
    q_c = solve_ik(T, q_ref, use_symmetry=False)
    assert np.allclose(robot.fk(q_c), T, atol=1e-5)
    sols = solve_ik(T, desc.Q_HOME, all_solutions=True)
    d = [np.abs(s - desc.Q_HOME).sum() for s in sols]
    assert d == sorted(d) and len(sols) >= 2
    assert all(robot.within_limits(s) for s in symmetric_twins(q_a))


def test_ik_respects_joint_limits():
    robot = get_robot()
    T = make_T(rot_x(math.pi), [0.25, -0.2, 0.1])
    for q in solve_ik(T, desc.Q_HOME, all_solutions=True):
        assert robot.within_limits(q)


def test_unreachable_raises_ikerror_with_residual():
    with pytest.raises(IKError) as ei:
        solve_ik(make_T(rot_x(math.pi), [1.2, 0.0, 0.3]))
    assert ei.value.residual > 0.1 and math.isfinite(ei.value.residual)
    assert isinstance(ei.value, PlanningError) and ei.value.reason == "ik"
    assert "residual" in str(ei.value)
