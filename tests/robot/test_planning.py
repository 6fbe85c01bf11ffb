"""plan_grasp: limits, straight approach/lift, grasp accuracy, collision-free samples, error reasons."""

import math

import numpy as np
import pytest

from gflab.errors import PlanningError
from gflab.geometry import make_T, rot_x, rot_z, rotation_angle
from gflab.robot import rm65b as desc
from gflab.bench.plan import top_down_grasp
from gflab.robot.collision import CollisionChecker, Obstacle, PlanningScene
from gflab.robot.kinematics import get_robot
from gflab.robot.planning import plan_grasp
from gflab.types import Grasp2D, GraspPose

PHASES = ["pregrasp", "approach", "close", "lift", "hold", "retreat"]
MODES = {"pregrasp": "free", "approach": "grasp", "close": "grasp", "lift": "carry", "hold": "carry",
         "retreat": "carry"}


def _grasp(T: np.ndarray, width: float = 0.03) -> GraspPose:
    return GraspPose(T, width, 1.0, Grasp2D((0, 0), 0, 1, 1), np.eye(4))


def _dist_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    s = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def _phase_mask(traj, name):
    t0, t1 = traj.phases[name]
    return (traj.t >= t0 - 1e-9) & (traj.t <= t1 + 1e-9)


def _check_plan(plan, grasp, scene):
    robot = get_robot()
    traj = plan.trajectory
    n = len(traj.t)
    assert traj.q.shape == traj.qd.shape == traj.qdd.shape == (n, 6) and traj.gripper.shape == (n,)
    assert np.allclose(np.diff(traj.t)[:-1], 0.01) and 0 < traj.t[-1] - traj.t[-2] <= 0.01 + 1e-12
    # phases: in order, contiguous, covering the trajectory
    assert list(traj.phases) == PHASES
    bounds = [traj.phases[p] for p in PHASES]
    assert bounds[0][0] == 0.0 and bounds[-1][1] == pytest.approx(traj.t[-1])
    assert all(b[0] == pytest.approx(a[1]) for a, b in zip(bounds, bounds[1:]))
    # limits at every sample
    assert np.max(np.abs(traj.qd) / desc.V_MAX) <= 1.0
    assert np.max(np.abs(traj.qdd) / desc.A_MAX) <= 1.02
    assert np.all(traj.q >= desc.Q_LOWER - 1e-9) and np.all(traj.q <= desc.Q_UPPER + 1e-9)
    # starts and ends at rest at q_start (home)
    assert np.allclose(traj.q[0], desc.Q_HOME, atol=1e-9) and np.allclose(traj.q[-1], desc.Q_HOME, atol=1e-6)
    assert np.allclose(traj.qd[[0, -1]], 0.0, atol=1e-6)
    # the grasp pose reached (the plan's pose is the grasp or its 180° twin about tcp z)
    T_used = plan.T_base_tcp
    T_g = grasp.T_base_tcp
    assert np.allclose(T_used[:3, 3], T_g[:3, 3], atol=1e-5) and np.allclose(T_used[:3, 2], T_g[:3, 2], atol=1e-5)
    assert abs(abs(T_used[:3, 0] @ T_g[:3, 0]) - 1.0) < 1e-6
    close = _phase_mask(traj, "close")
    for q in traj.q[close][[0, -1]]:
        T = robot.fk(q)
        assert np.linalg.norm(T[:3, 3] - T_used[:3, 3]) <= 1e-3
        assert math.degrees(rotation_angle(T[:3, :3], T_used[:3, :3])) <= 0.5
    assert np.allclose(robot.fk(plan.q_grasp), T_used, atol=1e-6)
    # straight approach along tcp z, straight lift along base z (within 1 mm), orientation kept
    z = T_used[:3, 2]
    a_start = T_used[:3, 3] - plan.approach_m * z
    tcp_app = np.array([robot.fk(q) for q in traj.q[_phase_mask(traj, "approach")]])
    assert np.max(_dist_to_segment(tcp_app[:, :3, 3], a_start, T_used[:3, 3])) <= 1e-3
    assert np.linalg.norm(tcp_app[0, :3, 3] - a_start) <= 1e-3
    assert max(rotation_angle(T[:3, :3], T_used[:3, :3]) for T in tcp_app) <= math.radians(0.5)
    l_end = T_used[:3, 3] + [0, 0, plan.lift_m]
    tcp_lift = np.array([robot.fk(q) for q in traj.q[_phase_mask(traj, "lift")]])
    assert np.max(_dist_to_segment(tcp_lift[:, :3, 3], T_used[:3, 3], l_end)) <= 1e-3
    assert np.linalg.norm(tcp_lift[-1, :3, 3] - l_end) <= 1e-3
    # gripper: open at the approach width, ramps down during close, closed afterwards
    assert np.allclose(traj.gripper[traj.t < traj.phases["close"][0]], plan.width_m)
    assert plan.width_m >= grasp.width_m and plan.width_m <= desc.GRIPPER_STROKE_M
    assert np.all(np.diff(traj.gripper[close]) <= 1e-12)
    assert np.all(traj.gripper[traj.t >= traj.phases["lift"][0]] == 0.0)
    # no collision at any sample (target: pads may touch it while grasping, ignored once held)
    checker = CollisionChecker(scene)
    for name in PHASES:
        checker.set_mode(MODES[name])
        m = _phase_mask(traj, name)
        opening = traj.gripper[m] if name in ("pregrasp", "approach", "close") else np.full(m.sum(), grasp.width_m)
        assert checker.path_collision(traj.q[m], opening) is None, name


@pytest.mark.parametrize("radius,azimuth,yaw", [(0.20, 0.0, 0.0), (0.30, 0.7, 1.2), (0.42, -0.7, 2.6),
                                                (0.34, 2.4, 0.5)])
def test_top_down_plans(radius, azimuth, yaw):
    grasp, scene = top_down_grasp(radius, azimuth, yaw)
    plan = plan_grasp(grasp, scene)
    assert plan.approach_m == pytest.approx(0.10) and plan.lift_m == pytest.approx(0.10)
    _check_plan(plan, grasp, scene)


def test_tilted_grasp_and_other_start():
    T = make_T(rot_z(0.3) @ rot_x(math.pi - 0.5), [0.28, 0.10, 0.08])
    grasp = _grasp(T, 0.05)
    scene = PlanningScene()
    plan = plan_grasp(grasp, scene)
    _check_plan(plan, grasp, scene)
    q0 = desc.Q_HOME + np.array([0.5, 0.1, -0.1, 0.2, 0.1, -0.4])
    plan2 = plan_grasp(grasp, scene, q_start=q0)
    assert np.allclose(plan2.trajectory.q[0], q0) and np.allclose(plan2.trajectory.q[-1], q0, atol=1e-6)


def test_approach_shrinks_near_the_reach_limit():
    grasp, scene = top_down_grasp(0.45, 0.0, 0.0)
    plan = plan_grasp(grasp, scene)
    assert 0.03 <= plan.approach_m < 0.10
    _check_plan(plan, grasp, scene)


def test_unreachable_grasps_raise_reach():
    grasp, scene = top_down_grasp(0.60, 0.0, 0.0)
    with pytest.raises(PlanningError) as ei:
        plan_grasp(grasp, scene)
    assert ei.value.reason == "reach" and "reach" in str(ei.value)
    with pytest.raises(PlanningError) as ei:
        plan_grasp(_grasp(make_T(rot_x(math.pi), [0.05, 0.0, 0.05])), PlanningScene())  # too close to the base
    assert ei.value.reason == "reach"
    with pytest.raises(PlanningError) as ei:
        plan_grasp(_grasp(make_T(rot_x(math.pi), [0.3, 0.0, 0.05]), width=0.09), PlanningScene())
    assert ei.value.reason == "reach" and "stroke" in str(ei.value)


def test_infeasible_orientation_raises_ik():
    # within the shoulder's reach band, but the tool would have to point up from under the table
    with pytest.raises(PlanningError) as ei:
        plan_grasp(_grasp(make_T(np.eye(3), [0.2, 0.0, 0.22])), PlanningScene(table_normal=None))
    assert ei.value.reason == "ik" and "IK" in str(ei.value)


def test_colliding_grasps_raise_collision():
    grasp, _ = top_down_grasp(0.30, 0.0, 0.0)
    # an obstacle (not the target) where the fingers go
    scene = PlanningScene(obstacles=[Obstacle.box("other", [0.30, 0.0, 0.02], [0.04, 0.03, 0.04])])
    with pytest.raises(PlanningError) as ei:
        plan_grasp(grasp, scene)
    assert ei.value.reason == "collision" and "other" in str(ei.value)
    # the grasp sunk into the table
    low = _grasp(make_T(rot_x(math.pi), [0.30, 0.0, 0.01]))
    with pytest.raises(PlanningError) as ei:
        plan_grasp(low, PlanningScene())
    assert ei.value.reason == "collision" and "table" in str(ei.value)
    # a wall around the workspace blocks every way in
    wall = Obstacle.box("wall", [0.30, 0.0, 0.20], [0.4, 0.4, 0.02])
    with pytest.raises(PlanningError) as ei:
        plan_grasp(grasp, PlanningScene(obstacles=[wall]))
    assert ei.value.reason == "collision"
