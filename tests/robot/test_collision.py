"""Self, table and object-proxy collisions through Pinocchio + coal."""

import math

import numpy as np
import pytest

from gflab.errors import PlanningError
from gflab.geometry import make_T, rot_x
from gflab.robot import rm65b as desc
from gflab.robot.collision import CollisionChecker, Obstacle, PlanningScene, disabled_link_pairs
from gflab.robot.ik import solve_ik


def test_disabled_pairs_are_adjacent_links_and_fingers():
    pairs = {tuple(sorted(p)) for p in disabled_link_pairs()}
    for a, b in [("base_link", "link1"), ("link1", "link2"), ("link5", "link6"), ("gripper_base", "link6"),
                 ("finger_left", "finger_right"), ("finger_left", "gripper_base")]:
        assert tuple(sorted((a, b))) in pairs
    assert ("base_link", "link2") not in pairs and ("gripper_base", "link4") not in pairs


def test_home_is_free_and_self_collision_detected():
    c = CollisionChecker(PlanningScene())
    assert not c.collides(desc.Q_HOME, 0.0) and not c.collides(desc.Q_HOME, desc.GRIPPER_STROKE_M)
    # elbow folded fully with the wrist bent back: the gripper hits the upper arm / shoulder
    q = np.array([0.0, 0.0, 2.356, 0.0, 2.234, 0.0])
    hit = c.first_collision(q)
    assert hit is not None and "table" not in hit


def test_table_and_obstacles():
    T_low = make_T(rot_x(math.pi), [0.3, 0.0, 0.015])  # pads reach 5 mm below the table plane
    T_ok = make_T(rot_x(math.pi), [0.3, 0.0, 0.03])
    q_low, q_ok = solve_ik(T_low), solve_ik(T_ok)
    c = CollisionChecker(PlanningScene())
    assert c.first_collision(q_low, 0.04)[1] == "table"
    assert not c.collides(q_ok, 0.04)
    # a raised table plane (offset) and a tilted normal are honoured
    assert CollisionChecker(PlanningScene(table_offset=0.02)).collides(q_ok, 0.04)
    assert not CollisionChecker(PlanningScene(table_normal=None)).collides(q_low, 0.04)
    # an object between the open fingers: touching pads is allowed only for the target in "grasp" mode
    box = Obstacle.box("box", [0.3, 0.0, 0.03], [0.05, 0.02, 0.04])  # 5 cm along the closing axis
    scene = PlanningScene(obstacles=[box], target="box")
    c = CollisionChecker(scene)
    assert c.first_collision(q_ok, 0.04) in (("finger_left", "box"), ("finger_right", "box"))
    assert not c.collides(q_ok, 0.06)  # opened wider than the box
    c.set_mode("grasp")
    assert not c.collides(q_ok, 0.04)
    c.set_mode("free")
    assert c.collides(q_ok, 0.04)
    # a box under the gripper housing collides with the housing even in grasp mode; carry ignores it
    tall = PlanningScene(obstacles=[Obstacle.box("tall", [0.3, 0.0, 0.1], [0.03, 0.03, 0.2])], target="tall")
    c = CollisionChecker(tall)
    c.set_mode("grasp")
    assert c.first_collision(q_ok, 0.06)[0] not in desc.FINGER_LINKS
    c.set_mode("carry")
    assert not c.collides(q_ok, 0.06)


def test_target_tolerance_lets_the_robot_into_its_target_only():
    """A 5 cm box as the target's own pieces (fingers checked against it, as for a height-map reconstruction): within
    the 5 mm tolerance, pads opened to 44 mm reach 3 mm into it on each side and are free, a collision without it;
    opened to 36 mm they reach 7 mm in, a collision either way; the same box as another object is never tolerated."""
    from gflab.robot.collision import TARGET_PIECE_TOLERANCE_M

    q = solve_ik(make_T(rot_x(math.pi), [0.3, 0.0, 0.03]))
    piece = Obstacle("obj#0", Obstacle.box("b", [0.3, 0.0, 0.03], [0.05, 0.02, 0.04]).vertices, group="obj")
    strict = CollisionChecker(PlanningScene(obstacles=[piece], target="obj", fingers_avoid_target=True))
    tolerant = CollisionChecker(PlanningScene(obstacles=[piece], target="obj", fingers_avoid_target=True,
                                              target_tolerance_m=TARGET_PIECE_TOLERANCE_M))
    for c in (strict, tolerant):
        c.set_mode("grasp")
    assert TARGET_PIECE_TOLERANCE_M == pytest.approx(0.005)
    assert strict.first_collision(q, 0.044)[0] in desc.FINGER_LINKS
    assert not tolerant.collides(q, 0.044)
    assert tolerant.first_collision(q, 0.036)[0] in desc.FINGER_LINKS
    other = Obstacle.box("neighbour", [0.3, 0.0, 0.03], [0.05, 0.02, 0.04])
    c = CollisionChecker(PlanningScene(obstacles=[other], target=None, target_tolerance_m=TARGET_PIECE_TOLERANCE_M))
    assert c.collides(q, 0.044)


def test_point_cluster_hull_and_flat_clusters():
    rng = np.random.default_rng(0)
    pts = rng.normal([0.3, 0.0, 0.1], 0.01, size=(200, 3))
    T = make_T(rot_x(math.pi), [0.3, 0.0, 0.1])
    q = solve_ik(T)
    c = CollisionChecker(PlanningScene(obstacles=[Obstacle("blob", pts)]))
    assert c.collides(q, 0.0)  # closed pads inside the blob
    # points on one plane: thickened internally before the hull
    flat = np.c_[rng.uniform(0.25, 0.35, 50), rng.uniform(-0.05, 0.05, 50), np.full(50, 0.1)]
    c = CollisionChecker(PlanningScene(table_normal=None, obstacles=[Obstacle("sheet", flat)]))
    assert c.collides(q, 0.0)
    assert not c.collides(desc.Q_HOME, 0.0)


def test_scene_validation():
    with pytest.raises(PlanningError):
        PlanningScene(obstacles=[Obstacle("a", np.zeros((3, 2)))])
    with pytest.raises(PlanningError):
        PlanningScene(obstacles=[Obstacle.box("a", [0, 0, 0], [1, 1, 1])], target="b")
    with pytest.raises(PlanningError):
        PlanningScene(table_normal=np.zeros(3))
    s = PlanningScene(table_normal=np.array([0, 0, 2.0]), obstacles=[("tuple", np.eye(3))])
    assert np.allclose(s.table_normal, [0, 0, 1]) and s.obstacles[0].name == "tuple"


def _inside(hull, x: np.ndarray) -> bool:
    import coal

    res = coal.CollisionResult()
    return coal.collide(hull, coal.Transform3s(), coal.Sphere(1e-6), coal.Transform3s(np.eye(3), x),
                        coal.CollisionRequest(), res) > 0


def test_cluster_hull_matches_scipy():
    """The obstacle hull of a 3000-point cluster holds exactly the probes that scipy's ConvexHull says are inside
    (probes within 1 mm of a face left out); a tilted flat sheet becomes a slab about 1 mm thick."""
    from scipy.spatial import ConvexHull

    from gflab.robot.collision import _convex_from_points

    rng = np.random.default_rng(1)
    pts = rng.normal(size=(3000, 3)) * [0.03, 0.02, 0.01] + [0.3, 0.0, 0.1]
    hull = _convex_from_points(pts)
    ref = ConvexHull(pts)
    probes = rng.normal(size=(400, 3)) * [0.05, 0.035, 0.018] + [0.3, 0.0, 0.1]
    signed = (probes @ ref.equations[:, :3].T + ref.equations[:, 3]).max(axis=1)
    clear = np.abs(signed) > 1e-3
    assert clear.sum() > 300 and 50 < (signed[clear] < 0).sum() < clear.sum() - 50
    assert [_inside(hull, x) for x in probes[clear]] == list(signed[clear] < 0)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    sheet = np.c_[rng.uniform(0, 0.1, 500), rng.uniform(0, 0.05, 500), np.zeros(500)] @ R.T
    slab = _convex_from_points(sheet)
    mid = np.array([0.05, 0.025, 0.0]) @ R.T
    assert _inside(slab, mid + 0.0004 * R[:, 2]) and not _inside(slab, mid + 0.0007 * R[:, 2])
