"""Stacks and bin walls, on ray-cast scenes with known answers (gflab.pointcloud.raycast.box_table_capture).

Stacks: a 4 × 4 × 4 cm box standing on a 10 × 8 × 5 cm box is split off it (gflab.pointcloud.clusters.split_stacked)
and rebuilt down to the lower box's top, not to the table, in the replay's bodies and the planner's boxes
(gflab.pointcloud.reconstruct.stack_supports / scene_object_pieces). Bins: a tote (its floor is the capture's table,
four walls around it) keeps its walls out of the objects and as obstacles of the planning scene and the replay
(gflab.pointcloud.reconstruct.scene_walls); the objects inside stay objects; an empty tote has none; the shared
ARC totes still give objects and none.
"""

from __future__ import annotations

import numpy as np
import pytest

from gflab.geometry import make_T, transform_points
from gflab.pointcloud import build_scene_cloud
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.types import CameraIntrinsics, SceneGeometry

K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)

LOWER = BoxSpec((0.10, 0.08, 0.05), (0.0, 0.0), 0.3, (200, 60, 40))
UPPER = BoxSpec((0.04, 0.04, 0.04), (0.02, 0.015), 0.8, (40, 60, 200), z0=0.05)
STACK_VIEWS = {"oblique": (0.25, -0.35, 0.5), "from the side": (-0.4, 0.3, 0.3), "from above": (0.02, 0.0, 0.6)}


def geometry_of(cap, cloud) -> SceneGeometry:
    """The scene in the base frame, as a detection hands it to planning and the replay."""
    T = np.asarray(cap.T_base_camera, float)
    pl = cloud.plane_base
    n = np.asarray(pl.normal, float)
    if n[2] < 0:
        n = -n
    return SceneGeometry(points=transform_points(T, cloud.points), colors=np.asarray(cloud.colors),
                         table_normal=n, table_origin=np.asarray(pl.origin, float),
                         object_names=tuple(f"cluster_{c.id}" for c in cloud.clusters),
                         object_points=tuple(transform_points(T, c.points) for c in cloud.clusters),
                         camera_position=T[:3, 3].copy())


def _inside(points: np.ndarray, vertices: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Bool (N,): points inside the convex hull of ``vertices``."""
    from scipy.spatial import ConvexHull

    h = ConvexHull(vertices)
    return np.all(np.asarray(points, float) @ h.equations[:, :3].T + h.equations[:, 3] <= tol, axis=1)


def _in_object(obj, points: np.ndarray) -> np.ndarray:
    """Bool (N,): points (base frame) inside any convex piece of a rebuilt SimObject."""
    t = obj.T_base_object[:3, 3]
    return np.any([_inside(points, pc + t) for pc in obj.pieces], axis=0)


@pytest.fixture(scope="module", params=list(STACK_VIEWS))
def stack(request):
    cap = box_table_capture([LOWER, UPPER], camera_pose(STACK_VIEWS[request.param], (0.0, 0.0, 0.04)), K,
                            depth_noise=0.001, seed=1)
    cloud = build_scene_cloud(cap)
    return cap, cloud, geometry_of(cap, cloud)


def test_a_box_on_a_box_is_two_bodies_one_on_the_other(stack) -> None:
    from gflab.sim.objects import objects_from_clusters

    cap, cloud, g = stack
    assert len(cloud.clusters) == 2
    tops = [float(np.percentile(p[:, 2], 98)) for p in g.object_points]
    lo_i, up_i = int(np.argmin(tops)), int(np.argmax(tops))
    assert tops[lo_i] == pytest.approx(0.05, abs=0.005) and tops[up_i] == pytest.approx(0.09, abs=0.005)
    objs = objects_from_clusters(list(g.object_points), names=list(g.object_names))
    lower, upper = objs[lo_i], objs[up_i]
    assert upper.meta["stands_on"] == lower.name and lower.meta["stands_on"] is None

    def z_range(o):
        v = np.concatenate(o.pieces) + o.T_base_object[:3, 3]
        return float(v[:, 2].min()), float(v[:, 2].max())

    (l0, l1), (u0, u1) = z_range(lower), z_range(upper)
    assert l0 == pytest.approx(0.0, abs=1e-6) and l1 == pytest.approx(0.05, abs=0.01)
    assert u0 == pytest.approx(0.05, abs=0.01) and u1 == pytest.approx(0.09, abs=0.005)  # not down to the table
    assert u0 >= l1 - 0.002  # one on the other, not through it
    x, y = UPPER.xy
    under, up = np.array([[x, y, 0.03]]), np.array([[x, y, 0.07]])
    assert _in_object(lower, under)[0] and not _in_object(upper, under)[0]  # the lower box fills in under it
    assert _in_object(upper, up)[0] and not _in_object(lower, up)[0]


def test_the_planner_sees_the_stack_as_two_boxes(stack) -> None:
    from gflab.robot.collision import PlanningScene

    cap, cloud, g = stack
    tops = [float(np.percentile(p[:, 2], 98)) for p in g.object_points]
    lo_name, up_name = g.object_names[int(np.argmin(tops))], g.object_names[int(np.argmax(tops))]
    ps = PlanningScene.from_geometry(g, np.array([*UPPER.xy, 0.07]))
    assert ps.target == up_name and ps.fingers_avoid_target
    target = np.concatenate([o.vertices for o in ps.obstacles if o.group == up_name])
    assert target[:, 2].min() == pytest.approx(0.05, abs=0.01)  # the target's boxes stand on the lower box
    ps = PlanningScene.from_geometry(g, np.array([-0.03, -0.02, 0.03]))
    assert ps.target == lo_name
    other = next(o for o in ps.obstacles if o.name == up_name)
    assert other.vertices[:, 2].min() == pytest.approx(0.05, abs=0.01)  # its hull reaches down to the lower box only


def test_a_slab_wider_than_the_box_under_it_rests_on_it() -> None:
    """A 12 × 10 × 3 cm slab on a 5 × 5 × 10 cm box (a tin on a cup): the slab hides the box's top, its sides end
    at 10 cm. The slab is rebuilt from 10 cm up, the box up to 10 cm under it, and not out under the overhang."""
    from gflab.sim.objects import objects_from_clusters

    low = BoxSpec((0.05, 0.05, 0.10), (0.0, 0.0), 0.0)
    slab = BoxSpec((0.12, 0.10, 0.03), (0.0, 0.0), 0.2, (40, 60, 200), z0=0.10)
    cap = box_table_capture([low, slab], camera_pose((0.25, -0.35, 0.5), (0.0, 0.0, 0.06)), K, depth_noise=0.001,
                            seed=1)
    g = geometry_of(cap, build_scene_cloud(cap))
    assert len(g.object_points) == 2
    objs = objects_from_clusters(list(g.object_points), names=list(g.object_names))
    top = [float(np.max(np.concatenate(o.pieces)[:, 2] + o.T_base_object[2, 3])) for o in objs]
    box, lid = (objs[0], objs[1]) if top[0] < top[1] else (objs[1], objs[0])
    assert lid.meta["stands_on"] == box.name
    lid_v = np.concatenate(lid.pieces) + lid.T_base_object[:3, 3]
    box_v = np.concatenate(box.pieces) + box.T_base_object[:3, 3]
    assert lid_v[:, 2].min() == pytest.approx(0.10, abs=0.01) and box_v[:, 2].max() == pytest.approx(0.10, abs=0.01)
    assert _in_object(box, np.array([[0.0, 0.0, 0.09]]))[0]  # the box reaches up under the slab
    assert not _in_object(box, np.array([[0.05, 0.0, 0.05]]))[0]  # but not out under the overhang


def test_the_rebuilt_stack_stands_still() -> None:
    """The rebuilt tower in PhysX with the robot away: neither body moves (no overlap to push apart, the upper
    one rests on the lower one)."""
    from gflab.robot.spec import robot_spec
    from gflab.sim.objects import objects_from_clusters
    from gflab.sim.scene import SimRobot, build_scene

    cap = box_table_capture([LOWER, UPPER], camera_pose(STACK_VIEWS["oblique"], (0.0, 0.0, 0.04)), K,
                            depth_noise=0.001, seed=1)
    g = geometry_of(cap, build_scene_cloud(cap))
    away = np.array([0.35, 0.0, 0.0])  # the scene was drawn round the base frame's origin, where the robot stands
    objs = objects_from_clusters([p + away for p in g.object_points], names=list(g.object_names))
    sim = build_scene(objs, SimRobot.default(), robot_spec().q_home, 0.0)
    p0 = [np.asarray(b.entity_pose.p, float) for b in sim.object_bodies]
    for _ in range(250):  # 0.5 s
        sim.scene.step()
    moved = [float(np.linalg.norm(np.asarray(b.entity_pose.p, float) - p)) for b, p in zip(sim.object_bodies, p0)]
    assert max(moved) < 2e-3, moved


def test_boxes_side_by_side_or_behind_stand_on_the_table() -> None:
    """Not stacks: a box behind a taller one (its lower part hidden, so its lowest visible point is high) stands on
    the table, and of two touching boxes of different heights neither is split off as standing on the other."""
    from gflab.pointcloud.reconstruct import stack_supports

    tall = BoxSpec((0.06, 0.06, 0.10), (0.0, -0.05), 0.0, (200, 60, 40))
    behind = BoxSpec((0.06, 0.05, 0.08), (0.0, 0.04), 0.0, (40, 200, 40))
    cap = box_table_capture([tall, behind], camera_pose((0.0, -0.45, 0.35), (0.0, 0.0, 0.05)), K, seed=2)
    g = geometry_of(cap, build_scene_cloud(cap))
    assert len(g.object_points) == 2
    assert max(float(np.percentile(p[:, 2], 2)) for p in g.object_points) > 0.04  # only the top of the one behind
    assert [b for _, b in stack_supports(list(g.object_points))] == [None, None]
    side = [BoxSpec((0.06, 0.06, 0.10), (-0.03, 0.0), 0.0, (200, 60, 40)),
            BoxSpec((0.06, 0.06, 0.05), (0.0301, 0.0), 0.0, (40, 200, 40))]
    cap = box_table_capture(side, camera_pose((0.1, -0.35, 0.45), (0.0, 0.0, 0.04)), K, depth_noise=0.001, seed=3)
    g = geometry_of(cap, build_scene_cloud(cap))
    # (touching, they may stay one cluster: the concave split does not always part them) nothing is split off as if
    # standing on the other: every part reaches down to the table and stands on it
    assert all(float(np.percentile(p[:, 2], 2)) < 0.02 for p in g.object_points)
    assert all(b is None for _, b in stack_supports(list(g.object_points)))


# ---------------------------------------------------------------------------------------------------------------
# bins
# ---------------------------------------------------------------------------------------------------------------
TOTE = (0.40, 0.28, 0.15, 0.01)  # inner length, width, wall height, wall thickness (m)


def tote_walls(L: float, W: float, H: float, t: float) -> list:
    """The four walls (size, T_world_box) standing on the tote's floor (the capture's table, top at z = 0)."""
    return [((t, W + 2 * t, H), make_T(p=(s * (L + t) / 2, 0.0, H / 2))) for s in (-1, 1)] + [
        ((L, t, H), make_T(p=(0.0, s * (W + t) / 2, H / 2))) for s in (-1, 1)]


def tote_capture(objects, eye, seed: int = 0):
    L, W, H, t = TOTE
    return box_table_capture(objects, camera_pose(eye, (0.0, 0.0, 0.02)), K, table_size=(L + 2 * t, W + 2 * t),
                             furniture=tote_walls(L, W, H, t), depth_noise=0.001, hole_fraction=0.01, seed=seed)


IN_TOTE = [BoxSpec((0.06, 0.04, 0.08), (-0.08, 0.02), 0.3, (220, 40, 40)),
           BoxSpec((0.08, 0.05, 0.06), (0.08, 0.14 - 0.025 - 0.002), 0.0, (40, 200, 40)),  # against the far wall
           BoxSpec((0.05, 0.05, 0.04), (0.05, -0.02), 0.0, (40, 40, 220))]


def _inside_box(p: np.ndarray, w, tol: float = 0.005) -> np.ndarray:
    q = (np.asarray(p, float) - w.centre) @ w.R
    return np.all(np.abs(q) <= w.half + tol, axis=1)


def test_tote_walls_are_obstacles_and_the_objects_inside_stay_objects() -> None:
    from gflab.robot.collision import PlanningScene
    from gflab.pointcloud.reconstruct import WALL_MASS_KG, scene_walls
    from gflab.sim.objects import _clear_of, objects_for_replay
    from gflab.sim.replay import pick_target

    cap = tote_capture(IN_TOTE, (0.15, -0.45, 0.75), seed=1)
    cloud = build_scene_cloud(cap)
    g = geometry_of(cap, cloud)
    assert len(cloud.clusters) == 3  # the three boxes; no wall among them
    for b in IN_TOTE:
        d = [np.linalg.norm(p[:, :2].mean(axis=0) - np.asarray(b.xy)) for p in g.object_points]
        assert min(d) < 0.02
    walls = scene_walls(g)
    assert walls
    L, W, H, _ = TOTE
    # the inner faces the camera sees (the far wall and both side walls), at mid height, lie in the wall boxes
    zs = np.array([0.04, 0.08, 0.12])
    faces = [np.c_[np.full(3, x), np.full(3, -0.08), zs] for x in (-L / 2, L / 2)]
    faces.append(np.c_[np.full(3, -0.12), np.full(3, W / 2), zs])
    for pts in faces:
        assert np.all(np.any([_inside_box(pts, w) for w in walls], axis=0)), pts
    for b in IN_TOTE:  # no wall box takes an object's middle
        c = b.T_world_box[:3, 3][None]
        assert not any(_inside_box(c, w, tol=0.0)[0] for w in walls)
    ps = PlanningScene.from_geometry(g, IN_TOTE[1].T_world_box[:3, 3])
    wall_obs = [o for o in ps.obstacles if o.name.startswith("wall_")]
    assert len(wall_obs) == len(walls) and ps.target in g.object_names
    scene = objects_for_replay(g)
    static = [o for o in scene.objects if o.meta.get("static")]
    # the wall pieces, but for those that would overlap an object's rebuilt boxes (PhysX would push the object)
    assert len(walls) - 2 <= len(static) <= len(walls) and all(o.mass == WALL_MASS_KG for o in static)
    assert len(scene.objects) == 3 + len(static)
    assert _clear_of(static, scene.objects[:3]) == static
    k = pick_target(scene.objects, IN_TOTE[1].T_world_box)  # a grasp at the box against the wall takes the box
    assert scene.objects[k].name in g.object_names


@pytest.mark.parametrize("eye", [(0.15, -0.45, 0.75), (-0.3, 0.35, 0.6)])
def test_the_scene_clouds_normals_and_walls_give_the_walls_searching_again_gives(eye) -> None:
    """The walls found with the scene cloud's own normals turned into the base frame (SceneGeometry.normals, as a
    detection hands them on) are the walls found with normals estimated again from the base-frame points: the same
    count, every corner within 0.01 mm; and the walls its clustering left out (SceneGeometry.walls) are the walls
    found again in the base frame."""
    from dataclasses import replace

    from gflab.pointcloud.reconstruct import scene_walls

    cap = tote_capture(IN_TOTE, eye, seed=2)
    cloud = build_scene_cloud(cap)
    g = geometry_of(cap, cloud)
    R = np.asarray(cap.T_base_camera, float)[:3, :3]
    carried = scene_walls(replace(g, normals=np.asarray(cloud.normals) @ R.T))
    again = scene_walls(g)
    assert len(carried) == len(again) >= 3
    for a, b in zip(carried, again):
        assert np.abs(a.vertices() - b.vertices()).max() < 1e-5
    # the walls the scene cloud's clustering left out (SceneCloud.walls) are the ones find_walls finds in the base
    # frame with the same plane turned there (plane_of would draw the table's hull on a grid of other in-plane axes)
    from gflab.pointcloud.clusters import find_walls

    again = find_walls(g.points, cloud.plane_base, normals=np.asarray(cloud.normals) @ R.T)
    assert cloud.walls and [w.tolist() for w in cloud.walls] == [w.tolist() for w in again]
    assert len(scene_walls(replace(g, normals=np.asarray(cloud.normals) @ R.T, walls=cloud.walls))) >= 3


def test_the_gripper_cannot_pass_through_a_tote_wall() -> None:
    """Fingers lowered into the far wall (no object there): a wall obstacle is hit; the planning scene of the
    objects alone lets them through, as before walls were kept."""
    import math

    from gflab.geometry import rot_x
    from gflab.robot.collision import CollisionChecker, PlanningScene
    from gflab.robot.ik import solve_ik

    cap = tote_capture(IN_TOTE, (0.15, -0.45, 0.75), seed=1)
    g0 = geometry_of(cap, build_scene_cloud(cap))
    away = np.array([0.35, 0.0, 0.0])  # the tote in front of the robot, not round its base
    g = SceneGeometry(g0.points + away, g0.colors, g0.table_normal, g0.table_origin + away, g0.object_names,
                      tuple(p + away for p in g0.object_points), g0.camera_position + away)
    L, W, H, t = TOTE
    q = solve_ik(make_T(rot_x(math.pi), [0.35 - 0.10, W / 2 + t / 2, 0.10]))  # the tcp in the far wall
    ps = PlanningScene.from_geometry(g)
    hit = CollisionChecker(ps).first_collision(q, 0.04)
    assert hit is not None and any(n.startswith("wall_") for n in hit), hit
    objects_only = PlanningScene(ps.table_normal, ps.table_offset,
                                 [o for o in ps.obstacles if not o.name.startswith("wall_")])
    assert not CollisionChecker(objects_only).collides(q, 0.04)


@pytest.mark.parametrize("eye", [(0.01, -0.01, 0.8), (0.25, -0.4, 0.7)], ids=["from above", "oblique"])
def test_an_empty_tote_has_no_object_but_its_walls(eye) -> None:
    from gflab.pointcloud.reconstruct import scene_walls

    cap = tote_capture([], eye, seed=2)
    cloud = build_scene_cloud(cap)
    assert cloud.plane_base is not None and abs(float(cloud.plane_base.offset)) < 0.01  # the tote's floor
    assert len(cloud.clusters) == 0
    assert len(scene_walls(geometry_of(cap, cloud))) >= 4


@pytest.mark.parametrize("name, at_least, at_most", [("arc_tote", 1, None), ("arc_tote_empty", 0, 0)])
def test_shared_totes_keep_their_objects(name: str, at_least: int, at_most: int | None, shared) -> None:
    """Checks only (never tuned on): the ARC tote with objects still gives objects, the empty one none."""
    from gflab.capture import load_capture

    cloud = build_scene_cloud(load_capture(shared("data", "captures", name)))
    assert len(cloud.clusters) >= at_least
    if at_most is not None:
        assert len(cloud.clusters) <= at_most


@pytest.mark.parametrize("eye", [(0.01, -0.01, 0.8), (0.15, -0.45, 0.75)], ids=["from above", "oblique"])
def test_a_tote_standing_on_a_larger_table_is_walls_not_an_object(eye) -> None:
    """A tote inside the table's hull (the dense scenes' totes): its four joined walls are one ring-shaped cluster,
    which :func:`is_wall_ring` takes for a wall; the boxes inside stay the objects, an empty tote has none. A solid
    box as wide, and a wide low tray seen from above, stay objects."""
    from gflab.pointcloud.clusters import is_wall_ring

    L, W, H, t = TOTE
    walls = tote_walls(L, W, H, t)
    cloud = build_scene_cloud(box_table_capture(IN_TOTE, camera_pose(eye, (0.0, 0.0, 0.02)), K, furniture=walls,
                                                depth_noise=0.001, hole_fraction=0.01, seed=4))
    assert len(cloud.clusters) == 3, [len(c.points) for c in cloud.clusters]
    empty = build_scene_cloud(box_table_capture([], camera_pose(eye, (0.0, 0.0, 0.02)), K, furniture=walls,
                                                depth_noise=0.001, seed=5))
    assert len(empty.clusters) == 0
    solid = BoxSpec((0.20, 0.18, 0.08), (0.0, 0.0), 0.2, (200, 200, 60))
    c = build_scene_cloud(box_table_capture([solid], camera_pose(eye, (0.0, 0.0, 0.02)), K, depth_noise=0.001,
                                            seed=6))
    assert len(c.clusters) == 1
    idx = np.asarray(c.clusters[0].indices)
    assert not is_wall_ring(np.asarray(c.points)[idx], np.asarray(c.normals)[idx], c.plane)


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0])
@pytest.mark.parametrize("eye", [(0.01, -0.01, 0.8), (0.3, -0.45, 0.7), (-0.45, 0.1, 0.6)],
                         ids=["from above", "oblique", "from the side"])
def test_wall_boxes_stay_out_of_a_tote_on_a_larger_table(eye, yaw_deg) -> None:
    """A 22 × 38 cm tote, walls 8 mm thick and 10 cm high, standing on a larger table (the support plane's hull does
    not run along its walls), turned ``yaw_deg``: no wall box reaches more than 1.5 cm into the tote, and the inner
    faces the camera sees lie in the boxes. Framed by the hull's sides, the boxes reached 5.6-9.8 cm in."""
    import math

    from gflab.geometry import rot_z
    from gflab.pointcloud.reconstruct import scene_walls

    L, W, H, t = 0.22, 0.38, 0.10, 0.008
    Y = make_T(rot_z(math.radians(yaw_deg)), (0.0, 0.0, 0.0))
    walls = [(size, Y @ T) for size, T in tote_walls(L, W, H, t)]
    cap = box_table_capture([], camera_pose(eye, (0.0, 0.0, 0.02)), K, table_size=(1.2, 1.2), furniture=walls,
                            depth_noise=0.001, hole_fraction=0.01, seed=3)
    boxes = scene_walls(geometry_of(cap, build_scene_cloud(cap)))
    assert len(boxes) >= 4
    u, v = np.meshgrid(np.linspace(-L / 2, L / 2, 45), np.linspace(-W / 2, W / 2, 77))
    inset = np.minimum(L / 2 - np.abs(u), W / 2 - np.abs(v)).ravel()
    grid = np.c_[np.repeat(np.c_[u.ravel(), v.ravel()], 3, axis=0), np.tile([0.03, 0.06, 0.09], u.size)]
    inset = np.repeat(inset, 3)
    inside = np.any([_inside_box(grid @ Y[:3, :3].T, b, tol=0.0) for b in boxes], axis=0)
    assert inset[inside].max(initial=0.0) <= 0.015
    # the inner face of a short wall (at x = ±L/2 in the tote's frame) that faces the camera lies in the boxes
    cam = Y[:3, :3].T @ np.asarray(eye, float)
    for side in (-1.0, 1.0):
        if -side * (cam[0] - side * L / 2) <= 0:  # its inner face looks away from the camera
            continue
        face = np.c_[np.full(3, side * (L / 2 + 0.002)), np.zeros(3), [0.03, 0.05, 0.08]]
        assert np.all(np.any([_inside_box(face @ Y[:3, :3].T, b) for b in boxes], axis=0)), (side, face)
