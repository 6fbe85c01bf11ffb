"""Dense synthetic scenes (issue 26 §4): 8-20 objects touching, stacks of two, totes and small tables, for the captures
`gflab bench sim --kind dense` replays and for `gflab synth --kind dense`; the standard capture scenes unchanged."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import pytest

from gflab.data.synth import captures as C
from gflab.data.synth import scene as S
from gflab.errors import DatasetError


def _base_points(d: Path, cam: dict, depth: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Base-frame points (N, 3) of the depth pixels ``sel`` (H, W bool) of capture ``d``, metres."""
    v, u = np.nonzero(sel & (depth > 0))
    z = depth[v, u] / 1000.0
    pc = np.stack([(u - cam["cx"]) * z / cam["fx"], (v - cam["cy"]) * z / cam["fy"], z], 1)
    T = np.array(cam["T_base_camera"])
    return pc @ T[:3, :3].T + T[:3, 3]


def _world_vertices(d: Path, rec: dict) -> np.ndarray:
    import trimesh

    T = np.array(rec["T_base_object"])
    return trimesh.load(d / rec["mesh"], force="mesh").vertices @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize("seed,support", [(1, "tote"), (3, "small table"), (4, "table")])
def test_dense_capture_scene(tmp_path, seed, support):
    """Known answers of three dense captures: 8-20 objects inside the support, the stacked ones exactly on the flat
    top of the one below (the ray cast surface under them), the others on z = 0 with footprints that may touch but not
    overlap, every object seen; the depth shows the tote's walls or the floor 70 cm below the small table; the replay
    reads the objects, and a tote's four walls as static bodies."""
    import cv2
    import trimesh
    from shapely.geometry import MultiPoint, box

    from gflab.data.synth.rays import RayScene
    from gflab.sim.objects import objects_from_scene_json

    t0 = time.perf_counter()
    d = C.make_capture_scene(tmp_path / "cap", seed, kind="dense")
    assert time.perf_counter() - t0 < 60  # seconds, not minutes (4-8 s on the 2 shared cores)
    sj = json.loads((d / "scene.json").read_text())
    cam = json.loads((d / "camera.json").read_text())
    depth = cv2.imread(str(d / "depth.png"), cv2.IMREAD_UNCHANGED)
    mask = cv2.imread(str(d / "mask.png"), cv2.IMREAD_UNCHANGED)
    objs = sj["objects"]
    assert sj["scene_kind"] == "dense" and sj["support"]["kind"] == support
    assert 8 <= len(objs) <= 20
    assert sum(o["n_reference_grasps"] >= 5 for o in objs) >= 3
    region = box(*sj["support"]["region_xy_m"])
    verts = [_world_vertices(d, o) for o in objs]
    feet = [MultiPoint(v[:, :2]).convex_hull for v in verts]
    on_support = [i for i, o in enumerate(objs) if o["rests_on"] is None]
    stacked = [i for i, o in enumerate(objs) if o["rests_on"] is not None]
    assert stacked, "every one of these seeds has a stack"
    for i in on_support:
        assert abs(verts[i][:, 2].min()) < 1e-4 and feet[i].buffer(-1e-4).within(region)
        for j in on_support:
            if j > i:
                assert feet[i].intersection(feet[j]).area < 2e-6  # touching allowed, no overlap (2 mm² of rounding)
    for i in stacked:
        j = objs[i]["rests_on"]
        assert objs[j]["rests_on"] is None and feet[i].within(feet[j].buffer(1e-4))
        rs = RayScene()
        rs.add_triangles(verts[j], trimesh.load(d / objs[j]["mesh"], force="mesh").faces)
        c = np.array(objs[i]["T_base_object"])[:2, 3]
        hit = rs.cast(np.array([c[0], c[1], 1.0]), np.array([0.0, 0.0, -1.0]))
        assert abs((1.0 - hit["t"]) - verts[i][:, 2].min()) < 0.0015  # rests on the surface right under it
        assert verts[i][:, 2].min() > 0.01
    # every object in view: its centre projects into the image and 150 of its pixels show
    T_cam_base = np.linalg.inv(np.array(cam["T_base_camera"]))
    for o in objs:
        p = T_cam_base @ np.append(np.array(o["T_base_object"])[:3, 3], 1.0)
        u, v = cam["fx"] * p[0] / p[2] + cam["cx"], cam["fy"] * p[1] / p[2] + cam["cy"]
        assert p[2] > 0 and 0 <= u < 640 and 0 <= v < 480
        assert (mask == o["mask_value"]).sum() >= 150
    pts = _base_points(d, cam, depth, mask == 0)
    if support == "tote":
        wall = sj["support"]["wall_height_m"]
        assert 0.08 <= wall <= 0.12 and len(sj["support"]["static_boxes"]) == 5
        assert ((pts[:, 2] > 0.04) & (pts[:, 2] < wall + 0.01)).sum() > 500  # the walls are seen
    elif support == "small table":
        assert sj["table"]["floor_z"] == pytest.approx(-0.70)
        assert (np.abs(pts[:, 2] + 0.70) < 0.02).sum() > 1000  # the floor around the table
        x0, x1 = sj["table"]["extent_x_m"]
        y0, y1 = sj["table"]["extent_y_m"]
        assert 0.49 <= x1 - x0 <= 0.61 and 0.44 <= y1 - y0 <= 0.61
    top = (np.abs(pts[:, 2]) < 0.006).mean() if support != "small table" else (np.abs(pts[:, 2]) < 0.006).sum()
    assert top > (0.3 if support != "small table" else 1000)  # the support's top is seen at z = 0
    sim = objects_from_scene_json(d)
    assert [s.name for s in sim][:len(objs)] == [o["id"] for o in objs]
    walls = sim[len(objs):]
    assert all(w.meta.get("static") for w in walls)
    assert len(walls) == (4 if support == "tote" else 0)  # a tote's walls; its floor and a table's boxes are the table


def test_dense_draws_over_ten_seeds():
    """Over ten seeds the dense layouts hold 8-20 objects, mostly with stacks, on all three supports; each in
    seconds."""
    from gflab.data.synth.labels import LabelGripper
    from gflab.data.synth.objects import list_objects

    pool = list_objects("test", kinds=("rnd", "proc", "home"))
    spec = LabelGripper.for_robot()
    kinds, stacks, counts = [], [], []
    for seed in range(10):
        t0 = time.perf_counter()
        lay = C.dense_layout(C.dense_rng(seed, "test"), pool, spec)
        assert lay is not None and time.perf_counter() - t0 < 30
        kinds.append(lay.scene.extra["support"].kind)
        stacks.append(sum(r is not None for r in lay.rests_on))
        counts.append(len(lay.scene.objects))
    assert set(kinds) == set(S.SUPPORT_KINDS), kinds
    assert all(8 <= n <= 20 for n in counts) and max(counts) >= 14, counts
    assert sum(s > 0 for s in stacks) >= 5, stacks


def test_a_small_object_rests_on_a_flat_top_not_on_a_ball():
    """Known answers: a 9 cm box's flat top is its highest face (the grid covers most of its footprint), a 3 cm box
    put on it rests exactly on that face with its footprint inside the lower one's; a ball offers no such top."""
    rng = np.random.default_rng(0)
    lower = S.place_object(rng, "proc-039", 0.09, (0.3, 0.0))  # a box, 9 x 6.5 x 3.9 cm
    z_top, xy, flat = S.flat_top(lower)
    assert z_top == pytest.approx(lower.world_vertices()[:, 2].max(), abs=1e-6)
    assert 0.8 < flat.sum() * 0.0015 ** 2 / S.footprint(lower).area < 1.0
    for _ in range(3):
        top = S.stack_object(rng, lower, "proc-017", 0.03)
        assert top is not None
        assert top.world_vertices()[:, 2].min() == pytest.approx(z_top, abs=1e-9)
        assert S.footprint(top).within(S.footprint(lower))
    ball = S.place_object(rng, "proc-004", 0.08, (0.3, 0.0))
    assert S.stack_object(rng, ball, "proc-017", 0.03) is None


def test_dense_refuses_a_count():
    with pytest.raises(DatasetError, match="draws its own count"):
        C.make_capture_scene(Path("/nonexistent/x"), 1, kind="dense", n_objects=5)
    with pytest.raises(DatasetError, match="standard or dense"):
        C.make_capture_scene(Path("/nonexistent/x"), 1, kind="pile")


def _digest(d: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(Path(d).rglob("*")):
        if p.is_file():
            h.update(p.relative_to(d).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_standard_capture_scenes_are_unchanged(tmp_path):
    """The standard capture scenes are the benchmark's trial sets: their files (all of them, meshes included) are those
    of before the dense kind (SHA-256 of seed 4 with one object, recorded then; Open3D's ray caster, as recorded)."""
    from gflab.data.synth.rays import default_engine

    if default_engine() != "open3d":
        pytest.skip("the recorded files were ray cast by Open3D")
    d = C.make_capture_scene(tmp_path / "s", 4, n_objects=1)
    assert _digest(d) == "7d6ef16a6d860a4ef8a09b0fe625cf9f8906d806446b5b504ed013d19002db7c"
    assert "support" not in json.loads((d / "scene.json").read_text())


def test_a_camera_rejected_unrendered_leaves_the_stream_as_a_render():
    """skip_render draws what render_open3d draws (with and without noise), so the standard scenes' later draws stay
    those made when every camera was rendered; object_ids is the render's instance map."""
    from gflab.data.synth import render as R

    rng = np.random.default_rng(3)
    sc = S.make_table_scene(rng, [S.place_object(rng, "proc-039", 0.08, (0.3, 0.0))])
    rs = R.build_raycasting_scene(sc)
    cam = S.oblique_camera(rng, np.array([0.3, 0.0, 0.02]), width=64, height=48, fx=60.0, fy=60.0)
    for noise in (True, False):
        a, b = np.random.default_rng(9), np.random.default_rng(9)
        res = R.render_open3d(sc, cam, a, noise=noise, rs=rs)
        C.skip_render(b, cam, noise)
        assert a.random() == b.random()
        assert np.array_equal(C.object_ids(sc, cam, rs), res.ids) and (res.ids == 1).sum() > 20


def test_synth_dense_training_scenes(tmp_path):
    """`gflab synth --kind dense`: the dense layout seen by workspace cameras; labels on their objects' pixels; the
    manifest counts it; the top-down camera and the sapien renderer are refused."""
    import cv2

    from gflab.data.synth.generate import generate_dataset, read_grasps_txt

    out = tmp_path / "ds"
    generate_dataset(out, n_scenes=1, split="train", seed=2, kind="dense", size=160, progress=False)
    sj = json.loads((out / "synth-train-000000" / "scene.json").read_text())
    assert sj["kind"] == "dense" and 8 <= len(sj["objects"]) <= 20 and sj["support"]["kind"] in S.SUPPORT_KINDS
    assert all("rests_on" in o for o in sj["objects"])
    rows = read_grasps_txt(out / "synth-train-000000" / "0_synth-train-000000_grasps.txt")
    mask = cv2.imread(str(out / "synth-train-000000" / "0_synth-train-000000_mask.png"), cv2.IMREAD_UNCHANGED) > 0
    assert len(rows) > 20
    assert np.mean([mask[int(round(g.center[1])), int(round(g.center[0]))] for g in rows]) > 0.9
    assert json.loads((out / "manifest.json").read_text())["counts"]["dense"] == 1
    with pytest.raises(DatasetError, match="workspace camera"):
        generate_dataset(tmp_path / "t", 1, "train", 0, kind="dense", camera="topdown", progress=False)
    with pytest.raises(DatasetError, match="open3d only"):
        generate_dataset(tmp_path / "u", 1, "train", 0, kind="dense", renderer="sapien", progress=False)
