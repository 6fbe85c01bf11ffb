"""Synthetic grasp data: determinism, resume, object split, label geometry, renderers, capture round trip."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gflab.data.synth import objects as O
from gflab.data.synth.generate import generate_dataset, read_grasps_txt, scene_id
from gflab.errors import DatasetError


def _images(root: Path):
    """(folder, N, stem) for every image of a generated dataset."""
    out = []
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        for g in sorted(d.glob("*_grasps.txt")):
            n = int(g.name.split("_")[0])
            out.append((d, n, f"{n}_{d.name}"))
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """A small mixed dataset of top-down views (test split, 2 views per scene); workspace views: test_synth_workspace."""
    root = tmp_path_factory.mktemp("synth") / "ds"
    generate_dataset(root, n_scenes=6, split="test", seed=3, kind="mixed", views=2, progress=False, camera="topdown")
    return root


# ------------------------------------------------------------------------------------- objects and split
def test_object_split_is_disjoint_and_fixed():
    train, test = set(O.list_objects("train")), set(O.list_objects("test"))
    assert not train & test
    assert train | test == set(O.list_objects("all"))
    assert len(test) == (O.N_RANDOM_URDFS + O.N_PROCEDURAL) // 10 - sum(O.object_split(b) == 'test' for b in O.BROKEN)
    assert all(int(i.split("-")[1]) % 10 == 0 for i in test)
    # every procedural kind is represented in both splits
    kinds = lambda ids: {O.procedural_kind(int(i[5:])) for i in ids if i.startswith("proc")}  # noqa: E731
    assert kinds(test) == kinds(train) == set(O.PROC_KINDS)
    with pytest.raises(DatasetError):
        O.object_split("banana-1")


def test_larger_catalogue_keeps_the_standard_ids_and_the_split():
    kinds = ("rnd", "proc", "home")
    for split in ("train", "test"):
        std, more = O.list_objects(split, kinds), O.list_objects(split, kinds, catalogue="large")
        assert set(std) < set(more)
        assert all((int(i.split("-")[1]) % 10 == 0) == (split == "test") for i in more)
    new = sorted(set(O.list_objects("all", kinds, catalogue="large")) - set(O.list_objects("all", kinds)))
    assert len(new) == 1500 + 900
    assert {O.household_kind(int(i[5:])) for i in new if i.startswith("home")} == set(O.HOME_KINDS)
    for oid in new[::97]:  # a sample of the new shapes: real meshes, normalised, not copies of standard ones
        m = O.load_object_mesh(oid)
        assert len(m.faces) > 0 and abs(m.extents.max() - 1) < 1e-9, oid
    a, b = O.load_object_mesh("proc-003"), O.load_object_mesh("proc-503")  # other seeds: other shapes
    assert not np.allclose(sorted(a.extents), sorted(b.extents))
    with pytest.raises(DatasetError, match="proc-2000"):
        O.load_object_mesh("proc-2000")
    with pytest.raises(DatasetError, match="catalogue 'huge'"):
        O.list_objects("train", kinds, catalogue="huge")


def test_catalogue_is_recorded_and_earlier_more_shapes_manifests_resume(tmp_path):
    """``catalogue="large"`` is recorded in the manifest (``standard`` is not: standard manifests are unchanged);
    a dataset whose manifest an earlier gflab wrote with ``"more_shapes": true`` resumes as the large catalogue,
    its manifest's options kept as they were, and refuses the standard catalogue."""
    kinds = ("rnd", "proc", "home")
    std = tmp_path / "std"
    generate_dataset(std, n_scenes=1, split="train", seed=5, progress=False)
    assert "catalogue" not in json.loads((std / "manifest.json").read_text())["options"]
    root = tmp_path / "ds"
    generate_dataset(root, n_scenes=2, split="train", seed=5, progress=False, catalogue="large")
    man_path = root / "manifest.json"
    man = json.loads(man_path.read_text())
    assert man["options"]["catalogue"] == "large"
    assert man["counts"]["objects_in_split"] == len(O.list_objects("train", kinds, catalogue="large"))
    earlier = {k: v for k, v in man["options"].items() if k != "catalogue"} | {"more_shapes": True}
    man_path.write_text(json.dumps(dict(man, options=earlier)))  # as an earlier gflab wrote it
    first = {f.name: f.read_bytes() for f in (root / scene_id("train", 0)).iterdir()}
    generate_dataset(root, n_scenes=3, split="train", seed=5, progress=False, catalogue="large")
    man = json.loads(man_path.read_text())
    assert man["options"] == earlier and man["counts"]["scenes"] == 3
    assert man["counts"]["objects_in_split"] == len(O.list_objects("train", kinds, catalogue="large"))
    assert {f.name: f.read_bytes() for f in (root / scene_id("train", 0)).iterdir()} == first
    with pytest.raises(DatasetError, match="more_shapes"):
        generate_dataset(root, n_scenes=3, split="train", seed=5, progress=False)
    with pytest.raises(DatasetError, match="catalogue 'huge'"):
        generate_dataset(tmp_path / "bad", n_scenes=1, split="train", seed=5, progress=False, catalogue="huge")


def test_every_catalogue_mesh_loads():
    for oid in O.list_objects("all"):
        m = O.load_object_mesh(oid)
        assert len(m.faces) > 0 and np.isfinite(m.vertices).all() and abs(m.extents.max() - 1) < 1e-9, oid
    with pytest.raises(DatasetError):
        O.load_object_mesh(next(iter(O.BROKEN)))


def test_meshes_are_normalised_and_rest_stably():
    for oid in ("rnd-000", "rnd-123", "proc-005", "proc-009", "proc-016"):
        m = O.load_object_mesh(oid, scale=0.1)
        assert m.is_watertight, oid
        assert abs(m.extents.max() - 0.1) < 1e-9
        np.testing.assert_allclose(m.center_mass, 0, atol=1e-6)
        Ts, p = O.stable_poses(oid)
        assert abs(p.sum() - 1) < 1e-9
        v = O.load_object_mesh(oid).vertices @ Ts[0][:3, :3].T + Ts[0][:3, 3]
        assert abs(v[:, 2].min()) < 1e-9  # resting on z = 0


def test_resting_poses_are_physically_stable(tmp_path):
    """Drop every resting pose of a dozen random objects (at their scene scale) in SAPIEN: none tips over."""
    sapien = pytest.importorskip("sapien")
    from gflab.data.synth import scene as S
    from gflab.geometry import T_to_pq_wxyz, pq_wxyz_to_T

    rng = np.random.default_rng(7)
    tilts = []
    for oid in rng.choice(O.list_objects("all"), 12, replace=False):
        Ts, _ = O.stable_poses(str(oid))
        scale = S.sample_scale(rng, obj_id=str(oid))
        path = tmp_path / f"{oid}.obj"
        O.load_object_mesh(str(oid), scale).export(path)
        sc = sapien.Scene([sapien.physx.PhysxCpuSystem()])
        sc.set_timestep(1 / 240)
        sc.add_ground(0.0, render=False)
        bodies = []
        for k, T in enumerate(Ts):
            b = sc.create_actor_builder()
            b.add_convex_collision_from_file(str(path), density=500)
            T0 = T.copy()
            T0[:3, 3] *= scale
            T0[0, 3] = 0.5 * k
            p, q = T_to_pq_wxyz(T0)
            b.initial_pose = sapien.Pose(p + np.array([0, 0, 0.001]), q)
            a = b.build(name=f"o{k}")
            a.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent).set_cmass_local_pose(sapien.Pose())
            bodies.append((a, T0))
        for _ in range(240):
            sc.step()
        for a, T0 in bodies:
            R1 = pq_wxyz_to_T(a.pose.p, a.pose.q)[:3, :3]
            tilts.append(math.degrees(math.acos(np.clip(R1[2] @ T0[2, :3], -1, 1))))
    assert len(tilts) > 30 and max(tilts) < 10, sorted(tilts)[-5:]


def test_dataset_uses_only_its_split(dataset):
    man = json.loads((dataset / "manifest.json").read_text())
    assert man["objects_used"] and all(O.object_split(o) == "test" for o in man["objects_used"])
    for d in dataset.iterdir():
        if d.is_dir():
            sj = json.loads((d / "scene.json").read_text())
            assert all(O.object_split(o["id"]) == "test" for o in sj["objects"])
    assert man["counts"]["images"] == 12 and man["counts"]["scenes"] == 6


# ------------------------------------------------------------------------------------- determinism/resume
def test_same_seed_gives_identical_files(tmp_path, dataset):
    other = tmp_path / "again"
    generate_dataset(other, n_scenes=2, split="test", seed=3, kind="mixed", views=2, jobs=1, progress=False,
                     camera="topdown")
    for sid in (scene_id("test", 0), scene_id("test", 1)):
        for f in sorted((other / sid).iterdir()):
            assert f.read_bytes() == (dataset / sid / f.name).read_bytes(), f.name
    diff = tmp_path / "diff"
    generate_dataset(diff, n_scenes=1, split="test", seed=4, kind="mixed", views=2, progress=False)
    sid = scene_id("test", 0)
    assert (diff / sid / f"0_{sid}_RGB.png").read_bytes() != (dataset / sid / f"0_{sid}_RGB.png").read_bytes()


def test_resume_skips_finished_scenes(tmp_path):
    root = tmp_path / "r"
    generate_dataset(root, n_scenes=2, split="train", seed=1, kind="single", progress=False)
    s0 = root / scene_id("train", 0)
    stamp = {f.name: f.stat().st_mtime_ns for f in s0.iterdir()}
    # an interrupted scene: folder without scene.json, and a stale temp folder
    broken = root / scene_id("train", 2)
    broken.mkdir()
    (broken / "junk.txt").write_text("x")
    (root / ".tmp-synth-train-000003-999").mkdir()
    generate_dataset(root, n_scenes=4, split="train", seed=1, kind="single", progress=False)
    assert {f.name: f.stat().st_mtime_ns for f in s0.iterdir()} == stamp
    assert (broken / "scene.json").is_file() and not (broken / "junk.txt").exists()
    assert (root / scene_id("train", 3) / "scene.json").is_file()
    assert not list(root.glob(".tmp-*"))
    assert json.loads((root / "manifest.json").read_text())["counts"]["scenes"] == 4
    with pytest.raises(DatasetError):  # other options into the same folder
        generate_dataset(root, n_scenes=4, split="train", seed=2, kind="single", progress=False)


def test_parallel_jobs_match_serial(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    generate_dataset(a, n_scenes=3, split="train", seed=9, kind="single", jobs=1, progress=False)
    generate_dataset(b, n_scenes=3, split="train", seed=9, kind="single", jobs=2, progress=False)
    for i in range(3):
        sid = scene_id("train", i)
        assert (a / sid / f"0_{sid}_grasps.txt").read_bytes() == (b / sid / f"0_{sid}_grasps.txt").read_bytes()


# ------------------------------------------------------------------------------------- label geometry
def test_labels_match_the_rendered_images(dataset):
    import cv2
    import tifffile

    on, off, total_rows = [], [], 0
    for d, n, stem in _images(dataset):
        mask = cv2.imread(str(d / f"{stem}_mask.png"), cv2.IMREAD_UNCHANGED) > 0
        depth = tifffile.imread(d / f"{stem}_perfect_depth.tiff")
        stereo = tifffile.imread(d / f"{stem}_stereo_depth.tiff")
        rgb = cv2.imread(str(d / f"{stem}_RGB.png"))
        assert rgb.shape == (224, 224, 3) and depth.dtype == np.float32 and stereo.dtype == np.float32
        # depth is camera z: off the objects it equals the analytic depth of the table plane z = 0
        view = json.loads((d / "scene.json").read_text())["views"][n]
        cam = view["camera"]
        T = np.array(cam["T_world_camera"])
        u, v = np.meshgrid(np.arange(224.0), np.arange(224.0))
        dirs = np.stack([(u - cam["cx"]) / cam["fx"], (v - cam["cy"]) / cam["fy"], np.ones_like(u)], -1) @ T[:3, :3].T
        z_plane = -T[2, 3] / dirs[..., 2]
        np.testing.assert_allclose(depth[~mask], z_plane[~mask], rtol=1e-4)
        assert np.all(depth[mask] < z_plane[mask])  # objects are closer than the plane
        assert (stereo == 0).mean() > 0.001 and np.median(np.abs(stereo - depth)[stereo > 0]) < 0.003
        gs = read_grasps_txt(d / f"{stem}_grasps.txt")
        assert len(gs) == view["rows"]
        total_rows += len(gs)
        for g in gs:
            x, y = np.round(g.center).astype(int)
            on.append(mask[y, x])
            for ex, ey in np.round(g.jaw_endpoints()).astype(int):
                if 0 <= ex < 224 and 0 <= ey < 224:
                    off.append(not mask[ey, ex])
    assert total_rows > 12 * 10
    assert np.mean(on) > 0.9, np.mean(on)  # grasp centres lie on the objects
    assert np.mean(off) > 0.8, np.mean(off)  # the jaws start off the objects


def test_box_labels_known_answer():
    """A 4 cm wide box at yaw 30° under a straight-down camera: every grasp closes across the 4 cm side."""
    from gflab.data.synth import labels as Lb
    from gflab.data.synth import render as R
    from gflab.data.synth import scene as S
    from gflab.geometry import look_at, make_T, rot_z
    from gflab.types import CameraIntrinsics

    import trimesh

    rng = np.random.default_rng(0)
    box = trimesh.creation.box(extents=[0.10, 0.04, 0.05])
    obj = S.SceneObject("proc-000", 0.1, box, make_T(rot_z(math.radians(30)), [0.0, 0.0, 0.025]),
                        S.random_appearance(rng))
    scene = S.make_table_scene(rng, [obj])
    g3 = Lb.antipodal_grasps(scene, 0, rng)
    assert len(g3) > 20
    closing = np.degrees(np.mod(np.arctan2(g3.axis[:, 1], g3.axis[:, 0]), np.pi))
    off = np.minimum(np.abs(closing - 120), 180 - np.abs(closing - 120))  # vs the box's short axis
    assert np.all(off <= math.degrees(math.atan(0.5)) + 1e-6)  # inside the friction cone
    assert off.max() > math.degrees(math.atan(0.5)) / 2  # the whole cone is sampled, not only its middle
    # contact distance along the closing line across the 4 cm side
    np.testing.assert_allclose(g3.width, 0.04 / np.cos(np.radians(off)), atol=1e-4)
    assert np.all(g3.depth >= 0.01 - 1e-9) and np.all(g3.center[:, 2] >= 0.006 - 1e-9)
    # camera straight down, image x = world x, image y = world -y  =>  image angle = -(world angle)
    cam = S.Camera(CameraIntrinsics(224, 224, 500.0, 500.0, 111.5, 111.5),
                   look_at(np.array([0.0, 0.0, 0.5]), np.zeros(3), np.array([0.0, 1.0, 0.0])))
    res = R.render_open3d(scene, cam, rng)
    g2, idx = Lb.project_grasps(g3, cam, ids=res.ids)
    assert len(g2) == len(g3)
    ang = np.array([math.degrees(g.angle) for g in g2])
    err = np.abs(((ang + closing[idx]) + 90) % 180 - 90)  # image angle = -(world closing angle), per grasp
    assert err.max() < 0.1
    # width in pixels: contact distance + 2 × 4 mm margin at the contact depth
    z = 0.5 - g3.center[:, 2]
    np.testing.assert_allclose([g.width for g in g2], 500 * (g3.width + 0.008) / z, rtol=0.02)
    # jaw size: the robot gripper's pad width (18 mm for the RM65-B's)
    np.testing.assert_allclose([g.jaw for g in g2], 500 * Lb.LabelGripper.for_robot().jaw / z, rtol=0.02)
    # too wide for the stroke in every direction: no grasps
    wide = S.SceneObject("proc-000", 0.1, trimesh.creation.box(extents=[0.12, 0.10, 0.05]),
                         make_T(None, [0.0, 0.0, 0.025]), S.random_appearance(rng))
    assert len(Lb.antipodal_grasps(S.make_table_scene(rng, [wide]), 0, rng)) == 0


def test_clutter_neighbours_block_grasps():
    """A box with a tall neighbour 1 cm away loses the grasps whose finger would land on the neighbour."""
    from gflab.data.synth import labels as Lb
    from gflab.data.synth import scene as S
    from gflab.geometry import make_T

    import trimesh

    rng = np.random.default_rng(1)
    a = S.SceneObject("proc-000", 0.1, trimesh.creation.box(extents=[0.10, 0.04, 0.05]),
                      make_T(None, [0.0, 0.0, 0.025]), S.random_appearance(rng))
    b = S.SceneObject("proc-010", 0.1, trimesh.creation.box(extents=[0.10, 0.04, 0.08]),
                      make_T(None, [0.0, 0.04 + 0.01, 0.04]), S.random_appearance(rng))
    alone = Lb.antipodal_grasps(S.make_table_scene(rng, [a]), 0, np.random.default_rng(5))
    both = Lb.antipodal_grasps(S.make_table_scene(rng, [a, b]), 0, np.random.default_rng(5))
    across = lambda g: np.abs(g.axis[:, 1]) > 0.8  # noqa: E731 - closing along y, towards b
    assert across(alone).sum() > 10 and across(both).sum() == 0


# ------------------------------------------------------------------------------------- loaders, renderers
def test_jacquard_loader_reads_synthetic_data(dataset):
    jq = pytest.importorskip("gflab.data.jacquard")
    ds = jq.JacquardDataset(dataset)
    assert len(ds) == 12
    s = ds[0]
    assert s.rgb.shape == (224, 224, 3) and s.depth.dtype == np.float32
    assert len(ds.grasps(0)) == len(read_grasps_txt(ds.files(0)["grasps"]))


def test_sapien_renderer_matches_open3d():
    from gflab.data.synth import render as R
    from gflab.data.synth import scene as S

    if not R.sapien_available():
        pytest.skip("no Vulkan device for SAPIEN rendering")
    rng = np.random.default_rng(2)
    scene = S.clutter_scene(rng, ["rnd-001", "proc-002", "rnd-003"])
    cam = S.topdown_camera(rng, np.zeros(3), size=96, view_width=(0.35, 0.4), tilt_deg=15)
    a = R.render_open3d(scene, cam, rng)
    b = R.render_sapien(scene, cam, rng)
    assert b.rgb.shape == (96, 96, 3) and b.rgb.dtype == np.uint8
    both = (a.depth > 0) & (b.depth > 0)
    assert both.mean() > 0.99
    assert np.median(np.abs(a.depth - b.depth)[both]) < 1e-4
    assert (a.ids == b.ids).mean() > 0.98 and set(np.unique(b.ids)) == set(np.unique(a.ids))


def test_sapien_dataset_path(tmp_path):
    from gflab.data.synth import render as R

    if not R.sapien_available():
        pytest.skip("no Vulkan device for SAPIEN rendering")
    generate_dataset(tmp_path / "s", n_scenes=1, split="train", seed=0, kind="single", size=64, renderer="sapien",
                     progress=False)
    sid = scene_id("train", 0)
    assert json.loads((tmp_path / "s" / sid / "scene.json").read_text())["renderer"] == "sapien"
    assert (tmp_path / "s" / sid / f"0_{sid}_RGB.png").is_file()


def test_bad_options_raise(tmp_path):
    for kw in ({"split": "val"}, {"kind": "pile"}, {"renderer": "blender"}):
        args = {"split": "train", "kind": "mixed", "renderer": "auto", **kw}
        with pytest.raises(DatasetError):
            generate_dataset(tmp_path / "x", 1, args["split"], 0, kind=args["kind"], renderer=args["renderer"],
                             progress=False)


# ------------------------------------------------------------------------------------- capture scenes
def test_capture_scene_round_trip(tmp_path):
    import cv2
    import trimesh

    from gflab.data.synth.captures import make_capture_scene

    path = make_capture_scene(tmp_path / "cap", seed=11, split="test", n_objects=3)
    cam = json.loads((path / "camera.json").read_text())
    assert {"width", "height", "fx", "fy", "cx", "cy", "depth_scale", "T_base_camera", "device"} <= set(cam)
    assert (cam["width"], cam["height"], cam["depth_scale"]) == (640, 480, 1000) and abs(cam["fx"] - 615) < 5
    color = cv2.imread(str(path / "color.png"), cv2.IMREAD_UNCHANGED)
    depth = cv2.imread(str(path / "depth.png"), cv2.IMREAD_UNCHANGED)
    mask = cv2.imread(str(path / "mask.png"), cv2.IMREAD_UNCHANGED)
    assert color.shape == (480, 640, 3) and depth.dtype == np.uint16 and depth.shape == (480, 640)
    assert 0.001 < (depth == 0).mean() < 0.2
    scene = json.loads((path / "scene.json").read_text())
    T_base_cam = np.array(cam["T_base_camera"])
    T_cam_base = np.linalg.inv(T_base_cam)
    K = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1]])
    assert len(scene["objects"]) == 3
    for o in scene["objects"]:
        assert O.object_split(o["id"]) == "test"
        T = np.array(o["T_base_object"])
        r = math.hypot(T[0, 3], T[1, 3])
        assert 0.25 <= r <= 0.38 and abs(T[1, 3]) <= 0.12
        mesh = trimesh.load(path / o["mesh"], force="mesh")
        v = mesh.vertices @ T[:3, :3].T + T[:3, 3]
        assert abs(v[:, 2].min()) < 1e-4  # rests on the table z = 0
        # the true centre projects onto the object's own mask
        p = T_cam_base @ np.append(T[:3, 3], 1.0)
        u, vv, _ = K @ (p[:3] / p[2])
        assert mask[int(round(vv)), int(round(u))] == o["mask_value"]
        # the measured depth on the mask agrees with the mesh surface seen by the camera (within noise)
        m = (mask == o["mask_value"]) & (depth > 0)
        z_cam = (v @ T_cam_base[:3, :3].T + T_cam_base[:3, 3])[:, 2]
        assert z_cam.min() - 0.01 < np.median(depth[m]) / 1000.0 < z_cam.max() + 0.01
        assert o["n_reference_grasps"] >= 5 and len(o["grasps_base"]) > 0
    # the table: off-mask depth deprojects to z ≈ 0 in the base frame
    vs, us = np.nonzero((mask == 0) & (depth > 0))
    sel = np.random.default_rng(0).choice(len(vs), 500, replace=False)
    z = depth[vs[sel], us[sel]] / 1000.0
    pc = np.stack([(us[sel] - cam["cx"]) * z / cam["fx"], (vs[sel] - cam["cy"]) * z / cam["fy"], z], 1)
    pb = pc @ T_base_cam[:3, :3].T + T_base_cam[:3, 3]
    assert np.median(np.abs(pb[:, 2])) < 0.004
    # deterministic for a seed
    again = make_capture_scene(tmp_path / "cap2", seed=11, split="test", n_objects=3)
    assert (again / "depth.png").read_bytes() == (path / "depth.png").read_bytes()


def test_test_objects_split_into_a_development_and_a_reporting_half():
    """The unseen objects' halves: disjoint, together the test split, by the fixed tens-digit rule; capture scenes of
    each half draw only its objects."""
    from gflab.data.synth.objects import list_objects, test_half

    test, dev, rep = (set(list_objects(s)) for s in ("test", "test-dev", "test-report"))
    assert dev and rep and not dev & rep and dev | rep == test
    assert test_half("proc-020") == "test-dev" and test_half("proc-030") == "test-report"
    assert test_half("proc-021") is None and test_half("rnd-110") == "test-report"
    assert abs(len(dev) - len(rep)) <= len(test) // 10
    with pytest.raises(DatasetError, match="test-dev, test-report"):
        list_objects("half")


def test_capture_scenes_of_a_test_half_use_its_objects(tmp_path):
    import json

    from gflab.data.synth.captures import make_capture_scene
    from gflab.data.synth.objects import test_half

    d = make_capture_scene(tmp_path / "s", 4, split="test-report", n_objects=3)
    ids = [o["id"] for o in json.loads((d / "scene.json").read_text())["objects"]]
    assert len(ids) == 3 and all(test_half(i) == "test-report" for i in ids)


@pytest.mark.slow
def test_capture_scenes_hold_every_count_the_cli_offers(tmp_path):
    """bench sim --n-objects 8 (the largest count the CLI takes) gets a layout: 8 objects in the reach band, each
    seen by the camera."""
    import json

    import cv2

    from gflab.data.synth.captures import REACH_BAND, make_capture_scene

    for seed in (100, 102):
        d = make_capture_scene(tmp_path / f"s{seed}", seed, n_objects=8)
        objs = json.loads((d / "scene.json").read_text())["objects"]
        assert len(objs) == 8
        r = [float(np.hypot(o["T_base_object"][0][3], o["T_base_object"][1][3])) for o in objs]
        assert all(REACH_BAND[0] <= x <= REACH_BAND[1] for x in r)
        mask = cv2.imread(str(d / "mask.png"), cv2.IMREAD_UNCHANGED)
        assert all((mask == k).sum() >= 400 for k in range(1, 9))


def test_datasets_of_a_test_half_use_only_its_objects(tmp_path):
    """``gflab synth --split test-dev`` / ``test-report``: every scene draws only that half's objects."""
    from gflab.data.synth.objects import test_half

    for half in ("test-dev", "test-report"):
        out = tmp_path / half
        generate_dataset(out, n_scenes=3, split=half, seed=5, kind="clutter", progress=False)
        man = json.loads((out / "manifest.json").read_text())
        assert man["options"]["split"] == half and man["counts"]["scenes"] == 3
        assert man["objects_used"] and {test_half(o) for o in man["objects_used"]} == {half}
        for d in sorted(p for p in out.iterdir() if p.is_dir()):
            assert d.name.startswith(f"synth-{half}-")
            assert {test_half(o["id"]) for o in json.loads((d / "scene.json").read_text())["objects"]} == {half}


def test_a_capture_scene_never_holds_one_object_twice(tmp_path):
    """Scene seed 744336725 (development objects, 3 objects; trial set 30 of bench sim) swaps two ungraspable
    objects at once, and both swaps once drew rnd-620: the scene held it twice (one mesh file for two scales) and its
    replay stopped on duplicate names. Each swap now draws an object not yet in the scene."""
    from gflab.data.synth.captures import make_capture_scene

    d = make_capture_scene(tmp_path / "s", 744336725, split="test-dev", n_objects=3)
    ids = [o["id"] for o in json.loads((d / "scene.json").read_text())["objects"]]
    assert len(ids) == 3 and len(set(ids)) == 3, ids
