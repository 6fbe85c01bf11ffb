"""The planner's full plan (pregrasp, approach, close, lift, hold, retreat) replayed in SAPIEN."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.geometry import make_T
from gflab.sim import SimObject, replay_plan
from gflab.types import Grasp2D, GraspPose
from tests.sim.sim_plans import cube_vertices, topdown_R

planning = pytest.importorskip("gflab.robot.planning")
collision = pytest.importorskip("gflab.robot.collision")

CUBE_AT = np.array([0.30, 0.05, 0.02])


def _plan(p_tcp, yaw=0.0, width=0.04):
    cube = SimObject("cube", make_T(p=CUBE_AT), vertices=cube_vertices(0.04))
    grasp = GraspPose(T_base_tcp=make_T(topdown_R(yaw), p_tcp), width_m=width, quality=1.0,
                      grasp2d=Grasp2D((0.0, 0.0), 0.0, 10.0, 5.0), T_camera_tcp=np.eye(4))
    scene = collision.PlanningScene(obstacles=[("cube", cube.vertices_base())], target="cube")
    return planning.plan_grasp(grasp, scene), cube


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_planned_grasp_lifts_the_cube(yaw):
    plan, cube = _plan(CUBE_AT + [0.0, 0.0, 0.01], yaw=yaw)
    assert {"close", "lift"} <= set(plan.trajectory.phases)
    r = replay_plan(plan, [cube])
    assert r.success and r.reason == "ok", (r.reason, r.extra["touching_at_close"])
    assert r.lift_height_m >= 0.05
    # nominal physics carries the cube home on the retreat: it ends where the tcp ends
    from gflab.robot.kinematics import get_robot

    z_home = get_robot().fk(plan.trajectory.q[-1])[2, 3]
    assert r.lift_height_m == pytest.approx(z_home - plan.T_base_tcp[2, 3], abs=0.01)
    assert r.extra["tcp_err_at_grasp_m"] < 0.003
    # the lenient preset stops 1 s after the lift: the cube is up by the plan's lift
    from gflab.sim.judge import PHYSICS

    r2 = replay_plan(plan, [cube], config=PHYSICS["lenient"])
    assert r2.success and r2.lift_height_m == pytest.approx(plan.lift_m, abs=0.01)


def test_planned_grasp_10cm_off_misses():
    plan, cube = _plan(CUBE_AT + [0.10, 0.0, 0.01])
    r = replay_plan(plan, [cube])
    assert not r.success and r.reason == "missed"
