"""Objects rebuilt from one view (gflab.pointcloud.reconstruct): concavities kept, footprint not inflated, masses bounded."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.sim.objects import objects_from_clusters, table_height
from gflab.pointcloud.reconstruct import MAX_MASS_KG, MIN_MASS_KG, heightmap_boxes
from gflab.sim.scene import convex_pieces
from gflab.types import SceneGeometry


def bowl_points(r_out: float = 0.07, wall: float = 0.006, depth: float = 0.05, floor: float = 0.008,
                step: float = 0.004) -> np.ndarray:
    """The surface a camera above sees of a cylindrical bowl: the rim ring at ``depth`` and the floor inside."""
    g = np.arange(-r_out, r_out + 1e-9, step)
    X, Y = np.meshgrid(g, g)
    R = np.hypot(X, Y)
    rim = (R <= r_out) & (R >= r_out - wall)
    inner = R < r_out - wall
    Z = np.where(rim, depth, floor)
    keep = rim | inner
    return np.stack([X[keep], Y[keep], Z[keep]], axis=1) + np.array([0.3, 0.0, 0.0])


def _inside_any(p: np.ndarray, pieces: list[np.ndarray]) -> bool:
    from scipy.spatial import Delaunay

    return any(Delaunay(v).find_simplex(p[None])[0] >= 0 for v in pieces)


def test_bowl_keeps_its_cavity():
    (bowl,) = objects_from_clusters([bowl_points()], names=["bowl"])
    pieces = [v + bowl.T_base_object[:3, 3] for v in convex_pieces(bowl)]
    assert not _inside_any(np.array([0.3, 0.0, 0.03]), pieces)  # inside the cavity: free space
    assert _inside_any(np.array([0.3 + 0.065, 0.0, 0.03]), pieces)  # inside the wall: solid
    assert _inside_any(np.array([0.3, 0.0, 0.004]), pieces)  # the floor
    assert MIN_MASS_KG <= bowl.mass <= MAX_MASS_KG


def test_box_footprint_is_not_inflated():
    rng = np.random.default_rng(0)
    top = np.c_[rng.uniform(0.10, 0.14, 400), rng.uniform(-0.02, 0.02, 400), np.full(400, 0.05)]
    boxes = heightmap_boxes(top)
    lo = np.min([c - h for c, h in boxes], axis=0)
    hi = np.max([c + h for c, h in boxes], axis=0)
    np.testing.assert_allclose(lo[:2], top[:, :2].min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hi[:2], top[:, :2].max(axis=0), atol=1e-9)
    assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(0.05)
    assert len(boxes) <= 6  # rows of equal height merge into a few boxes


def test_table_at_the_planes_height():
    g = SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3)), np.array([0.0, 0.0, 1.0]), np.array([0.3, 0.0, 0.12]))
    assert table_height(g) == pytest.approx(0.12)
    tilted = SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3)), np.array([0.3, 0.0, 0.95]), np.array([0, 0, 0.1]))
    assert table_height(tilted) == 0.0
    (obj,) = objects_from_clusters([bowl_points() + [0, 0, 0.12]], table_z=0.12)
    assert min(float((v + obj.T_base_object[:3, 3])[:, 2].min()) for v in convex_pieces(obj)) == pytest.approx(0.12)


def box_seen_from(lo: np.ndarray, hi: np.ndarray, camera: np.ndarray, step: float = 0.003) -> np.ndarray:
    """Points of an axis-aligned box standing on the table (z = 0) on the faces that look towards ``camera``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts = []
    for axis in range(3):
        for side, n_sign in ((lo, -1.0), (hi, 1.0)):
            if axis == 2 and n_sign < 0:
                continue  # the bottom stands on the table
            a, b = [k for k in range(3) if k != axis]
            ga = np.arange(lo[a], hi[a] + 1e-9, step)
            gb = np.arange(lo[b], hi[b] + 1e-9, step)
            A, B = np.meshgrid(ga, gb)
            P = np.zeros((A.size, 3))
            P[:, a], P[:, b], P[:, axis] = A.ravel(), B.ravel(), side[axis]
            normal = np.zeros(3)
            normal[axis] = n_sign
            pts.append(P[(camera - P) @ normal > 0])
    return np.concatenate(pts)


def _overlap_m3(boxes_a, boxes_b) -> float:
    vol = 0.0
    for ca, ha in boxes_a:
        for cb, hb in boxes_b:
            d = np.minimum(ca + ha, cb + hb) - np.maximum(ca - ha, cb - hb)
            vol += float(np.prod(d)) if np.all(d > 0) else 0.0
    return vol


def test_touching_objects_do_not_overlap_and_stay_still():
    """Two boxes touching side by side, seen obliquely over the taller one: the space hidden behind the tall box
    reaches over the low one; rebuilt on one shared grid, neither overlaps the other, so PhysX has nothing to push
    apart and the still scene stays still."""
    from gflab.robot.spec import robot_spec
    from gflab.pointcloud.reconstruct import object_boxes, scene_object_pieces
    from gflab.sim.scene import SimRobot, build_scene

    camera = np.array([-0.15, 0.02, 0.45])
    tall = box_seen_from([0.20, -0.03, 0.0], [0.26, 0.03, 0.08], camera)
    low = box_seen_from([0.26, -0.03, 0.0], [0.32, 0.03, 0.05], camera)
    alone = [object_boxes(p, camera=camera) for p in (tall, low)]
    assert _overlap_m3(*alone) > 1e-7  # each rebuilt on its own: the hidden space of the tall one enters the low one
    shared = [[(c, h) for c, h, _ in obj] for obj in scene_object_pieces([tall, low], camera=camera)]
    assert _overlap_m3(*shared) == 0.0
    for boxes, pts in zip(shared, (tall, low)):  # each still covers its own visible top
        lo = np.min([c - h for c, h in boxes], axis=0)
        hi = np.max([c + h for c, h in boxes], axis=0)
        top = pts[pts[:, 2] > pts[:, 2].max() - 1e-9]
        assert np.all(top[:, :2] >= lo[:2] - 0.011) and np.all(top[:, :2] <= hi[:2] + 0.011)
        assert hi[2] == pytest.approx(pts[:, 2].max(), abs=1e-9)

    objs = objects_from_clusters([tall, low], names=["tall", "low"], camera=camera)
    spec = robot_spec()
    sim = build_scene(objs, SimRobot.default(), spec.q_home, 0.0)
    p0 = [np.asarray(b.entity_pose.p, float) for b in sim.object_bodies]
    for _ in range(250):  # 0.5 s with the robot away at home
        sim.scene.step()
    moved = [float(np.linalg.norm(np.asarray(b.entity_pose.p, float) - p)) for b, p in zip(sim.object_bodies, p0)]
    assert max(moved) < 1e-3, moved


def test_planning_and_the_replay_share_one_reconstruction():
    """scene_object_pieces remembers its answer by the content of its arguments: the same points (another array, the
    names aside) give an equal copy without a second reconstruction; moved points are rebuilt; a copy changed by
    its caller leaves the remembered answer as it was."""
    from gflab.pointcloud import reconstruct as rc

    bowl = bowl_points()
    box = np.stack(np.meshgrid(np.linspace(0.0, 0.04, 9), np.linspace(0.15, 0.19, 9), [0.03]), -1).reshape(-1, 3)
    calls = []
    original = rc.heightmap_pieces

    def counted(*a, **k):
        calls.append(1)
        return original(*a, **k)

    rc.scene_object_pieces.cache_clear()
    try:
        rc.heightmap_pieces = counted
        first = rc.scene_object_pieces([bowl, box], 0.0)
        n = len(calls)
        again = rc.scene_object_pieces([bowl.copy(), box.copy()], table_z=0.0, names=["a", "b"])
        assert len(calls) == n and n >= 2
        assert len(first) == len(again) == 2
        for a, b in zip(first, again):
            assert len(a) == len(b) > 0
            for (ca, ha, _), (cb, hb, _) in zip(a, b):
                np.testing.assert_array_equal(ca, cb)
                np.testing.assert_array_equal(ha, hb)
        again[0][0][1][:] = 9.0  # the caller's copy
        assert not np.any(rc.scene_object_pieces([bowl, box], 0.0)[0][0][1] == 9.0)
        moved = bowl.copy()
        moved[0, 2] += 0.01
        rc.scene_object_pieces([moved, box], 0.0)
        assert len(calls) > n
    finally:
        rc.heightmap_pieces = original
        rc.scene_object_pieces.cache_clear()


def test_the_table_hull_test_is_the_all_edges_test():
    """TablePlane.contains (edge by edge) answers as the test of every point against every edge at once."""
    from gflab.pointcloud.plane import plane_of

    rng = np.random.default_rng(5)
    table = np.column_stack([rng.uniform(-0.4, 0.4, 3000), rng.uniform(-0.3, 0.3, 3000), np.zeros(3000)])
    plane = plane_of(table, np.array([0.0, 0.0, 1.0]), 0.0)
    q = np.column_stack([rng.uniform(-0.6, 0.6, 5000), rng.uniform(-0.5, 0.5, 5000), rng.uniform(0, 0.2, 5000)])
    for margin in (0.0, 0.05):
        got = plane.contains(q, margin)
        h = plane.hull
        if margin:
            c = h.mean(axis=0)
            r = np.linalg.norm(h - c, axis=1, keepdims=True)
            h = c + (h - c) * (1.0 + margin / np.maximum(r, 1e-9))
        uv = plane.to_plane_coords(q)
        e0, e1 = h, np.roll(h, -1, axis=0)
        cross = ((e1[:, 0] - e0[:, 0])[None] * (uv[:, 1:2] - e0[:, 1][None])
                 - (e1[:, 1] - e0[:, 1])[None] * (uv[:, 0:1] - e0[:, 0][None]))
        np.testing.assert_array_equal(got, np.all(cross >= -1e-12, axis=1))
        assert 0.2 < got.mean() < 0.8
