"""SimObject inputs: scene.json ground truth and point-cloud clusters (no physics)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from gflab.errors import CaptureError, GflabError
from gflab.geometry import make_T, rot_z
from gflab.sim import SimObject, objects_from_clusters, objects_from_scene_json, pick_target


def _write_capture(tmp_path, objects):
    (tmp_path / "meshes").mkdir()
    recs = []
    for oid, mesh, T in objects:
        mesh.export(tmp_path / "meshes" / f"{oid}.obj")
        recs.append({"id": oid, "T_base_object": np.asarray(T).tolist()})
    (tmp_path / "scene.json").write_text(json.dumps({"objects": recs}))
    return tmp_path


def test_scene_json_reads_meshes_and_poses(tmp_path):
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.03))
    T = make_T(rot_z(0.3), [0.3, 0.05, 0.015])
    cap = _write_capture(tmp_path, [("box", box, T), ("cyl", trimesh.creation.cylinder(0.02, 0.05), np.eye(4))])
    objs = objects_from_scene_json(cap)
    assert [o.name for o in objs] == ["box", "cyl"]
    np.testing.assert_allclose(objs[0].T_base_object, T)
    hv, _ = objs[0].hull()
    assert trimesh.convex.convex_hull(hv).volume == pytest.approx(0.04 * 0.06 * 0.03, rel=1e-6)
    # base-frame vertices: the box rests on the table (z in [0, 0.03])
    vb = objs[0].vertices_base()
    assert vb[:, 2].min() == pytest.approx(0.0, abs=1e-9) and vb[:, 2].max() == pytest.approx(0.03)


def test_scene_json_errors_name_the_file(tmp_path):
    with pytest.raises(CaptureError, match="scene.json"):
        objects_from_scene_json(tmp_path)
    (tmp_path / "scene.json").write_text(json.dumps({"objects": [{"id": "ghost", "T_base_object": np.eye(4).tolist()}]}))
    with pytest.raises(CaptureError, match="ghost.obj"):
        objects_from_scene_json(tmp_path)
    (tmp_path / "meshes").mkdir()
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "meshes" / "ghost.obj")
    (tmp_path / "scene.json").write_text(json.dumps({"objects": [{"id": "ghost", "T_base_object": [[1, 0], [0, 1]]}]}))
    with pytest.raises(CaptureError, match="4x4"):
        objects_from_scene_json(tmp_path)


def test_clusters_become_hulls_down_to_the_table():  # method="hull": the solid proxy, kept for comparison
    rng = np.random.default_rng(0)
    # the visible top face of a 4 x 6 x 3 cm box centred at (0.3, 0.1), seen from above
    top = np.column_stack([rng.uniform(0.28, 0.32, 300), rng.uniform(0.07, 0.13, 300), np.full(300, 0.03)])
    (obj,) = objects_from_clusters([top], table_z=0.0, method="hull")
    v = obj.vertices_base()
    assert v[:, 2].min() == pytest.approx(0.0) and v[:, 2].max() == pytest.approx(0.03)
    vol = trimesh.convex.convex_hull(obj.hull()[0]).volume
    area = ConvexHull(top[:, :2]).volume  # a 2-D hull's "volume" is its area
    assert vol == pytest.approx(area * 0.03, rel=1e-6)
    with pytest.raises(GflabError, match="cluster_0"):
        objects_from_clusters([np.zeros((2, 3))])


def test_simobject_validation_and_target_pick():
    with pytest.raises(GflabError):
        SimObject("a", np.eye(3), vertices=np.zeros((8, 3)))
    with pytest.raises(GflabError):
        SimObject("a", np.eye(4))  # neither vertices nor mesh
    cube = trimesh.creation.box(extents=(0.04,) * 3).vertices
    objs = [SimObject("a", make_T(p=[0.3, 0, 0.02]), vertices=cube),
            SimObject("b", make_T(p=[0.3, 0.1, 0.02]), vertices=cube)]
    assert pick_target(objs, make_T(p=[0.3, 0.09, 0.03])) == 1
    assert pick_target(objs, make_T(p=[0.3, 0.01, 0.03])) == 0
    flagged = [objs[0], SimObject("c", make_T(p=[1, 1, 0.02]), vertices=cube, is_target=True)]
    assert pick_target(flagged, make_T(p=[0.3, 0, 0.03])) == 1


def test_coacd_decomposition_keeps_the_hole():
    """A ring's convex hull fills its hole; CoACD's pieces keep (close to) the ring's true volume."""
    pytest.importorskip("coacd")
    from gflab.sim.scene import convex_pieces

    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.03, height=0.04, sections=16)
    hull_obj = SimObject("ring", np.eye(4), vertices=ring.vertices, faces=ring.faces, collision="hull")
    dec_obj = SimObject("ring", np.eye(4), vertices=ring.vertices, faces=ring.faces, collision="coacd")
    (hull,) = convex_pieces(hull_obj)
    pieces = convex_pieces(dec_obj)
    v_hull = trimesh.convex.convex_hull(hull).volume
    v_dec = sum(trimesh.convex.convex_hull(p).volume for p in pieces)
    assert len(pieces) > 1
    assert v_hull == pytest.approx(np.pi * 0.03**2 * 0.04, rel=0.05)
    assert v_dec == pytest.approx(ring.volume, rel=0.15) and v_dec < 0.7 * v_hull


def test_auto_collision_keeps_convex_parts_and_splits_concave_ones():
    from gflab.sim.scene import convex_pieces

    # a union of two overlapping convex parts (like pybullet's random objects): one hull per part
    a = trimesh.creation.box(extents=(0.06, 0.02, 0.02))
    b = trimesh.creation.box(extents=(0.02, 0.06, 0.02))
    b.apply_translation([0.02, 0.02, 0.0])
    both = trimesh.util.concatenate([a, b])
    pieces = convex_pieces(SimObject("L", np.eye(4), vertices=both.vertices, faces=both.faces))
    vols = sorted(trimesh.convex.convex_hull(p).volume for p in pieces)
    np.testing.assert_allclose(vols, [0.06 * 0.02 * 0.02] * 2, rtol=1e-9)
    # vertices only (a point-cloud cluster): the hull
    (hull,) = convex_pieces(SimObject("pts", np.eye(4), vertices=both.vertices))
    assert trimesh.convex.convex_hull(hull).volume > sum(vols)
    # one concave component (a ring) is decomposed when coacd is installed
    pytest.importorskip("coacd")
    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.03, height=0.04, sections=16)
    pieces = convex_pieces(SimObject("ring", np.eye(4), vertices=ring.vertices, faces=ring.faces))
    assert len(pieces) > 1
    assert sum(trimesh.convex.convex_hull(p).volume for p in pieces) == pytest.approx(ring.volume, rel=0.15)


def test_box_piece_volume_is_exact_and_other_pieces_use_their_hull() -> None:
    """A rebuilt object's box pieces (8 axis-aligned corners) get their closed-form volume, the same as their convex
    hull's; a turned box or a tetrahedron goes through the hull."""
    import trimesh

    from gflab.sim.scene import _is_box, _piece_volume

    lo, hi = np.array([0.1, 0.2, 0.0]), np.array([0.13, 0.25, 0.07])
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    assert _is_box(box) and _piece_volume(box) == pytest.approx(0.03 * 0.05 * 0.07, rel=1e-12)
    assert _piece_volume(box) == pytest.approx(trimesh.convex.convex_hull(box).volume, rel=1e-12)
    turned = box @ trimesh.transformations.rotation_matrix(0.3, [0, 0, 1])[:3, :3].T
    assert not _is_box(turned) and _piece_volume(turned) == pytest.approx(0.03 * 0.05 * 0.07, rel=1e-9)
    assert not _is_box(box[[0, 0, 2, 3, 4, 5, 6, 7]])  # a repeated corner is no box
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    assert not _is_box(tet) and _piece_volume(tet) == pytest.approx(1 / 6)


def test_the_rebuilt_scene_is_rebuilt_once_per_geometry():
    """The replay and the recording of a run ask for the same rebuilt scene: the second time it comes from the cache
    (the same frozen objects); a geometry with one point moved is rebuilt, and a cleared cache rebuilds equal
    objects."""
    from dataclasses import replace

    import numpy as np

    from gflab.pointcloud import build_scene_cloud
    from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
    from gflab.sim import objects as sim_objects
    from gflab.types import CameraIntrinsics
    from tests.pointcloud.test_stacks_bins import geometry_of

    K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    boxes = [BoxSpec((0.06, 0.04, 0.05), (0.35, 0.0), 0.3), BoxSpec((0.05, 0.05, 0.08), (0.35, 0.12), 0.0)]
    cap = box_table_capture(boxes, camera_pose((0.05, -0.2, 0.6), (0.35, 0.05, 0.0)), K, depth_noise=0.001, seed=3)
    g = geometry_of(cap, build_scene_cloud(cap))
    first = sim_objects.objects_for_replay(g)
    again = sim_objects.objects_for_replay(replace(g, points=g.points.copy()))
    assert len(first.objects) == 2 and all(a is b for a, b in zip(first.objects, again.objects))
    moved = g.points.copy()
    moved[0, 2] += 0.01
    other = sim_objects.objects_for_replay(replace(g, points=moved))
    assert not any(a is b for a, b in zip(first.objects, other.objects))
    sim_objects._REBUILT.clear()
    fresh = sim_objects.objects_for_replay(g)
    for a, b in zip(first.objects, fresh.objects):
        assert a is not b and a.name == b.name and np.array_equal(a.T_base_object, b.T_base_object)
        assert all(np.array_equal(p, q) for p, q in zip(a.pieces, b.pieces))


def test_the_drawn_pieces_are_the_meshes_trimesh_concatenates():
    """The replay camera's mesh of a height-map reconstruction: pieces that are all boxes (built at once) give exactly
    the vertices, faces and vertex normals of ``trimesh.util.concatenate`` of one ``trimesh.creation.box`` per piece;
    columns that are boxes and prisms (a box turned against the grid) give one watertight mesh whose volume is the sum
    of the pieces' hulls; a piece that is neither is concatenated by trimesh itself."""
    from gflab.pointcloud import build_scene_cloud
    from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
    from gflab.pointcloud.reconstruct import box_vertices
    from gflab.sim import objects as sim_objects
    from gflab.sim.scene import _is_box, _is_prism, pieces_mesh
    from gflab.types import CameraIntrinsics
    from tests.pointcloud.test_stacks_bins import geometry_of

    boxes = [box_vertices(np.array([0.01 * k, 0.0, 0.02]), np.array([0.005, 0.01 + 0.002 * k, 0.02]))
             for k in range(5)]
    ours = pieces_mesh(boxes)
    theirs = trimesh.util.concatenate([trimesh.creation.box(bounds=np.stack([p.min(axis=0), p.max(axis=0)]))
                                       for p in boxes])
    np.testing.assert_array_equal(ours.vertices, theirs.vertices)
    np.testing.assert_array_equal(ours.faces, theirs.faces)
    np.testing.assert_array_equal(ours.vertex_normals, theirs.vertex_normals)

    K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    turned = [BoxSpec((0.06, 0.04, 0.05), (0.35, 0.0), 0.3)]
    cap = box_table_capture(turned, camera_pose((0.05, -0.2, 0.6), (0.35, 0.05, 0.0)), K, depth_noise=0.001, seed=3)
    (o,) = sim_objects.objects_for_replay(geometry_of(cap, build_scene_cloud(cap))).objects
    kinds = [_is_box(p) or _is_prism(p) for p in o.pieces]
    assert all(kinds) and sum(_is_prism(p) for p in o.pieces) >= 2
    mesh = pieces_mesh(o.pieces)
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(sum(trimesh.convex.convex_hull(p).volume for p in o.pieces), rel=1e-9)
    tet = np.array([[0, 0, 0], [0.02, 0, 0], [0, 0.02, 0], [0, 0, 0.02]], float)
    mixed = pieces_mesh([*boxes[:3], tet])
    assert len(mixed.vertices) == 3 * 8 + 4 and len(mixed.faces) == 3 * 12 + 4


def test_an_objects_hull_is_computed_once_and_handed_out_as_copies(monkeypatch):
    v = np.array([[0, 0, 0], [0.03, 0, 0], [0, 0.04, 0], [0, 0, 0.05], [0.03, 0.04, 0.05]], float)
    o = SimObject(name="box", T_base_object=np.eye(4), vertices=v, collision="hull")
    calls = []
    real = trimesh.convex.convex_hull
    monkeypatch.setattr(trimesh.convex, "convex_hull", lambda *a, **k: calls.append(1) or real(*a, **k))
    a, fa = o.hull()
    a[:] = 7.0  # the caller's copy
    b, fb = o.hull()
    assert len(calls) == 1 and not np.any(b == 7.0) and np.array_equal(fa, fb)
    assert {tuple(p) for p in b} == {tuple(p) for p in v}
