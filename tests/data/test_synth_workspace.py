"""Synthetic data for the deployed view: workspace cameras, household shapes, empty tables, shards."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gflab.data.synth import objects as O
from gflab.data.synth.generate import SynthConfig, build_scene_folder, generate_dataset, read_grasps_txt


def _files(root: Path) -> dict[str, bytes]:
    """Every file of every scene folder under ``root`` (manifests excluded), by scene/name."""
    return {f"{p.parent.name}/{p.name}": p.read_bytes() for p in root.rglob("synth-*/*") if p.is_file()}


def test_shards_equal_the_unsharded_dataset(tmp_path):
    whole, together, apart = tmp_path / "whole", tmp_path / "together", tmp_path / "apart"
    generate_dataset(whole, n_scenes=5, split="train", seed=4, progress=False)
    for k in (1, 2):  # two shards written into one folder
        generate_dataset(together, n_scenes=5, split="train", seed=4, progress=False, shard=(k, 2))
    for k in (1, 2, 3):  # three shards in sub-folders of one root
        generate_dataset(apart / f"part{k}", n_scenes=5, split="train", seed=4, progress=False, shard=(k, 3))
    ref = _files(whole)
    # the labels of oblique views still sit on the objects: a rectangle's centre is on its object's pixels
    import cv2

    on = []
    for gfile in whole.rglob("*_grasps.txt"):
        mask = cv2.imread(str(gfile).replace("_grasps.txt", "_mask.png"), cv2.IMREAD_UNCHANGED) > 0
        for g in read_grasps_txt(gfile):
            x, y = np.round(g.center).astype(int)
            on.append(mask[y, x])
    assert len(on) > 50 and np.mean(on) > 0.9, (len(on), np.mean(on))
    assert len({k.split("/")[0] for k in ref}) == 5
    assert _files(together) == ref
    assert _files(apart) == ref
    assert sorted(p.name for p in together.glob("manifest*.json")) == ["manifest-shard-1-of-2.json",
                                                                      "manifest-shard-2-of-2.json"]
    from gflab.data.jacquard import JacquardDataset

    assert JacquardDataset(apart).items == JacquardDataset(whole).items
    with pytest.raises(Exception, match="shard"):
        generate_dataset(tmp_path / "bad", n_scenes=2, split="train", seed=4, progress=False, shard=(3, 2))


def test_workspace_camera_covers_the_deployed_views():
    from gflab.data.synth.scene import workspace_camera

    rng = np.random.default_rng(0)
    els, dists = [], []
    for _ in range(300):
        aim = rng.uniform(-0.1, 0.1, 2)
        cam = workspace_camera(rng, aim, size=224)
        T = cam.T_world_camera
        z_axis, eye = T[:3, 2], T[:3, 3]
        els.append(math.degrees(math.asin(-z_axis[2])))
        dists.append(float(np.linalg.norm(eye - np.r_[aim, 0.0])))
        uv, z = cam.project_world(np.r_[aim, 0.0][None])
        np.testing.assert_allclose(uv[0], [111.5, 111.5], atol=1e-6)  # aimed at the aim point
        # the image is 0.28-0.45 m wide at the aim point
        width = 224 * z[0] / cam.intrinsics.fx
        assert 0.28 - 1e-9 <= width <= 0.45 + 1e-9
    assert 35 <= min(els) < 40 and 85 < max(els) <= 90.0 + 1e-9
    assert 0.4 <= min(dists) and max(dists) <= 0.9


def test_household_families_are_in_both_splits_and_look_their_part():
    ids = O.list_objects("all", kinds=("home",))
    assert len(ids) == O.N_HOUSEHOLD
    fam = lambda split: {O.household_kind(int(i[5:])) for i in O.list_objects(split, kinds=("home",))}  # noqa: E731
    assert fam("train") == fam("test") == set(O.HOME_KINDS)
    assert O.list_objects("test") == [i for i in O.list_objects("test", kinds=("rnd", "proc", "home"))
                                      if not i.startswith("home")]  # the default catalogue is unchanged
    by_kind = {}
    for i in ids[:40]:
        by_kind.setdefault(O.household_kind(int(i[5:])), i)
    bowl = O.load_object_mesh(by_kind["bowl"])
    assert bowl.is_watertight and bowl.volume < 0.5 * bowl.convex_hull.volume  # hollow
    mug = O.load_object_mesh(by_kind["mug"])
    ext = mug.extents
    assert abs(ext[0] - ext[1]) > 0.1 * ext.max()  # the handle sticks out on one side
    plate = O.load_object_mesh(by_kind["plate"])
    assert plate.extents.min() < 0.15  # flat


def test_empty_tables_have_no_labels_and_scenes_can_be_crowded(tmp_path):
    cfg = SynthConfig(split="train", seed=0, p_empty=1.0)
    s = build_scene_folder(tmp_path / "e", "synth-train-000000", 0, cfg)
    assert s["kind"] == "empty" and s["objects"] == []
    assert read_grasps_txt(tmp_path / "e" / "0_synth-train-000000_grasps.txt") == []
    crowded = SynthConfig(split="train", seed=0, kind="clutter", workspace_objects=(8, 8))
    s = build_scene_folder(tmp_path / "c", "synth-train-000001", 1, crowded)
    assert len(s["objects"]) >= 6  # a few may not fit; touching is allowed
    assert s["views"][0]["rows"] > 0


def test_elevation_range_restricts_the_cameras_and_is_recorded(tmp_path):
    """``elevation=(35, 50)``: every camera's optical axis is 35–50° above the table, the same objects as with the
    default range, the manifest records the range (and refuses to extend the dataset with another), bad ranges and
    the top-down camera are refused."""
    import json

    from gflab.errors import DatasetError

    low, default = tmp_path / "low", tmp_path / "default"
    generate_dataset(low, n_scenes=4, split="train", seed=6, views=2, progress=False, elevation=(35.0, 50.0))
    generate_dataset(default, n_scenes=4, split="train", seed=6, views=2, progress=False)
    elevations = []
    for sj in sorted(low.glob("synth-*/scene.json")):
        scene = json.loads(sj.read_text())
        ref = json.loads((default / sj.parent.name / "scene.json").read_text())
        assert [o["id"] for o in scene["objects"]] == [o["id"] for o in ref["objects"]]
        for v in scene["views"]:
            z_axis = np.asarray(v["camera"]["T_world_camera"])[:3, 2]  # the optical axis in the world
            elevations.append(math.degrees(math.asin(-z_axis[2])))
    assert len(elevations) == 8 and 35.0 - 1e-3 <= min(elevations) and max(elevations) <= 50.0 + 1e-3
    man = json.loads((low / "manifest.json").read_text())
    assert man["options"]["elevation"] == [35.0, 50.0]
    assert "elevation" not in json.loads((default / "manifest.json").read_text())["options"]
    with pytest.raises(DatasetError):  # the same folder with other options
        generate_dataset(low, n_scenes=5, split="train", seed=6, views=2, progress=False, elevation=(35.0, 60.0))
    for bad in ((50.0, 40.0), (5.0, 30.0), (40.0, 95.0)):
        with pytest.raises(DatasetError, match="elevation"):
            generate_dataset(tmp_path / "bad", n_scenes=1, split="train", seed=6, progress=False, elevation=bad)
    with pytest.raises(DatasetError, match="workspace"):
        generate_dataset(tmp_path / "bad", n_scenes=1, split="train", seed=6, progress=False, camera="topdown",
                         elevation=(35.0, 50.0))
