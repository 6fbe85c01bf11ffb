"""Which objects the robot can reach in a replay (gflab.sim.reach), and the replay with the others static."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gflab.geometry import make_T
from gflab.sim import ReplayConfig, SimObject, replay_plan
from gflab.sim.reach import freeze_unreached, object_box, reached_objects, swept_link_boxes
from tests.sim.sim_plans import cube_vertices, rm65_topdown_plan

CUBE_AT = np.array([0.30, 0.0, 0.02])


def cube(name: str, at, size: float = 0.04, **kw) -> SimObject:
    return SimObject(name, make_T(p=np.asarray(at, float)), vertices=cube_vertices(size), **kw)


@pytest.fixture(scope="module")
def plan():
    return rm65_topdown_plan(CUBE_AT + [0.0, 0.0, 0.01], yaw=0.0, width=0.06)


@pytest.fixture(scope="module")
def swept(plan):
    return swept_link_boxes(plan.trajectory)


def test_the_swept_boxes_hold_the_tcp_path_and_stay_near_the_arm(plan, swept):
    """Every tcp position of the trajectory lies in some swept box; nothing of the arm reaches 1 m away."""
    from gflab.robot.kinematics import get_robot

    robot = get_robot()
    for q in plan.trajectory.q[::25]:
        p = robot.fk(q)[:3, 3]
        assert np.any(np.all((swept[:, 0] - 1e-6 <= p) & (p <= swept[:, 1] + 1e-6), axis=1)), p
    assert swept[:, 1, 0].max() < 0.9 and swept[:, 0, 2].min() > -0.05


def test_object_box_is_its_pieces_at_its_pose():
    box = object_box(cube("c", [0.3, 0.1, 0.02], size=0.04))
    np.testing.assert_allclose(box, [[0.28, 0.08, 0.0], [0.32, 0.12, 0.04]], atol=1e-12)


def test_reach_covers_the_target_its_neighbours_and_what_the_arm_passes(swept):
    """A row of 4 cm cubes 5 mm apart beside the target: the first is within 5 cm of the arm's boxes (1.6 cm), the
    second is not (5.7 cm) but touches the first, so it is reached once reach passes on; the third touches only the
    second and stays static (reached when reach passes on twice). Far cubes and walls are never reached."""
    row = [cube(f"row_{k}", CUBE_AT + [0.0, 0.045 * k, 0.0]) for k in (1, 2, 3)]
    objects = [cube("target", CUBE_AT), *row, cube("far", [0.30, 0.60, 0.02]), cube("behind_base", [-0.5, 0.0, 0.02]),
               cube("wall_0", CUBE_AT + [0.0, -0.045, 0.0], meta={"static": True})]
    reached = dict(zip([o.name for o in objects], reached_objects(objects, 0, swept)))
    assert reached == {"target": True, "row_1": True, "row_2": True, "row_3": False, "far": False,
                       "behind_base": False, "wall_0": False}
    assert reached_objects(objects, 0, swept, depth=2)[3]
    # without the arm: the target and what touches it
    assert reached_objects(objects, 0, np.zeros((0, 2, 3))) == [True, True] + [False] * 5
    frozen = freeze_unreached(objects, 0, swept)
    assert [o.name for o in frozen] == [o.name for o in objects]
    assert [bool(o.meta.get("frozen")) for o in frozen] == [False, False, False, True, True, True, False]
    assert all(o.meta.get("static") for o in frozen[3:])
    assert objects[3].meta == {}  # the caller's objects are not changed


def test_replay_with_unreached_objects_static_keeps_the_verdict(plan):
    """The same grasp with two far cubes: with them static the target is lifted the same (to 1 mm), the far cubes
    are named in ``static_unreached`` and stay exactly where they were."""
    objects = [cube("cube", CUBE_AT), cube("far_a", [0.30, 0.40, 0.02]), cube("far_b", [0.45, -0.35, 0.02])]
    a = replay_plan(plan, objects, config=replace(ReplayConfig(), static_beyond_m=None))
    b = replay_plan(plan, objects)  # the default: static beyond 5 cm
    assert ReplayConfig().static_beyond_m == 0.05
    assert a.success and b.success and a.reason == b.reason == "ok"
    assert a.extra["static_unreached"] == [] and b.extra["static_unreached"] == ["far_a", "far_b"]
    assert abs(a.lift_height_m - b.lift_height_m) < 1e-3
    k = list(b.frames.object_names).index("far_a")
    poses = b.frames.object_T[:, k]  # float32 in PhysX: the same pose in every frame, the given one to 1e-7
    assert np.array_equal(poses, np.broadcast_to(poses[0], poses.shape))
    np.testing.assert_allclose(poses[0], objects[1].T_base_object, atol=1e-7)
