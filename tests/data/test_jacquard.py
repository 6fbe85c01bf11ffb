"""Jacquard loader: counts, depth units, splits and the grasp-angle convention checked by geometry on real samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gflab.data.jacquard import JacquardDataset, read_jacquard_grasps
from gflab.data.splits import image_split, object_split, validation_split
from gflab.errors import DatasetError
from gflab.types import Grasp2D

SAMPLES = ("data", "jacquard_samples")


@pytest.fixture(scope="module")
def real(shared) -> JacquardDataset:
    return JacquardDataset(shared(*SAMPLES))


@pytest.fixture(scope="module")
def real_samples(real):
    return [real[i] for i in range(len(real))]


# ---------------------------------------------------------------------------------------------- real samples
def test_counts_and_ids(real):
    assert len(real) == 13
    assert len(set(real.object_ids)) == 3
    rows = 0
    for i in range(len(real)):
        text = real.files(i)["grasps"].read_text()
        rows += sum(1 for ln in text.splitlines() if ln.strip())
    assert sum(len(real.grasps(i)) for i in range(len(real))) == rows == 1005
    obj, img = real.items[0]
    assert img.endswith("_" + obj) and real.object_ids[0] == obj
    assert len({i for _, i in real.items}) == 13


def test_sample_arrays_and_depth_units(real, real_samples):
    for s in real_samples:
        assert s.rgb.shape == (1024, 1024, 3) and s.rgb.dtype == np.uint8
        assert s.depth.shape == (1024, 1024) and s.depth.dtype == np.float32
        assert s.mask.dtype == bool and 0.001 < s.mask.mean() < 0.5
        valid = s.depth[s.depth > 0]
        assert valid.size > 0.9 * s.depth.size
        # metres: Jacquard's camera looks down on a plane from ~1-2 m; the object is nearer than the plane
        assert 0.5 < np.median(valid) < 3.0
        assert np.median(s.depth[s.mask]) < np.median(s.depth[~s.mask & (s.depth > 0)])
    stereo = JacquardDataset(real.root, depth="stereo")[0]
    assert not np.any(stereo.depth < 0) and np.isfinite(stereo.depth).all()
    d_p, d_s = real_samples[0].depth, stereo.depth
    both = (d_p > 0) & (d_s > 0)
    assert abs(np.median(d_p[both] - d_s[both])) < 0.02  # same scene, same units


def _jaw_off_rate(samples, sign: float) -> float:
    off = n = 0
    for s in samples:
        H, W = s.shape
        for g in s.grasps:
            gg = Grasp2D(g.center, sign * g.angle, g.width, g.jaw)
            for x, y in np.round(gg.jaw_endpoints()).astype(int):
                off += not (0 <= x < W and 0 <= y < H and s.mask[y, x])
                n += 1
    return off / n


def test_angle_convention_by_geometry(real_samples):
    """Centres lie on the object; the jaw endpoints lie off it far more often than with the angle sign flipped.

    Fails if Grasp2D.from_jacquard_row read theta with the wrong sign (the two rates swap: 0.63 vs 0.83).
    """
    centres = [(s, np.round(np.array([g.center for g in s.grasps])).astype(int)) for s in real_samples]
    on = np.concatenate([s.mask[c[:, 1], c[:, 0]] for s, c in centres])
    # measured 0.8995: two compact objects at 100 %, a chair at 86 % where grasps straddle two parallel legs
    assert on.mean() >= 0.88
    per_obj: dict[str, list[bool]] = {}
    for s, c in centres:
        per_obj.setdefault(s.object_id, []).extend(s.mask[c[:, 1], c[:, 0]].tolist())
    assert sorted(np.mean(v) for v in per_obj.values())[1] >= 0.99  # at least two objects: all centres on them
    # every opening segment crosses the object (a grasp between the chair's legs still closes on them)
    crossing = []
    for s in real_samples:
        for g in s.grasps:
            t = np.linspace(-0.5, 0.5, 41)[:, None]
            pts = np.round(np.asarray(g.center) + t * g.width * g.axis).astype(int)
            ok = (pts[:, 0] >= 0) & (pts[:, 0] < s.shape[1]) & (pts[:, 1] >= 0) & (pts[:, 1] < s.shape[0])
            crossing.append(bool(s.mask[pts[ok, 1], pts[ok, 0]].any()))
    assert np.mean(crossing) >= 0.99
    off, off_flipped = _jaw_off_rate(real_samples, +1.0), _jaw_off_rate(real_samples, -1.0)
    assert off >= 0.75, off
    assert off - off_flipped >= 0.1, (off, off_flipped)


def test_splits_on_real(real):
    tr, te = image_split(len(real), 0.1, seed=0)
    assert len(te) == 1 and len(tr) == 12 and not set(tr) & set(te)
    assert np.array_equal(image_split(real.items, 0.1, seed=0)[1], te)
    a, b = object_split(real.object_ids, 0.1, seed=3)
    a2, b2 = object_split(real.object_ids, 0.1, seed=3)
    assert np.array_equal(a, a2) and np.array_equal(b, b2)
    assert sorted(np.concatenate([a, b]).tolist()) == list(range(13))
    objs_a = {real.object_ids[i] for i in a}
    objs_b = {real.object_ids[i] for i in b}
    assert len(objs_b) == 1 and not objs_a & objs_b
    trv, val = validation_split(a, 0.2, seed=0)
    assert set(trv) | set(val) == set(a) and not set(trv) & set(val) and len(val) >= 1
    from gflab.data import DatasetConfig, make_dataset

    splits = make_dataset(DatasetConfig(kind="jacquard", root=str(real.root)))
    assert [len(a) for a in splits.all] == [13]
    test_objs = {real.object_ids[i] for i in splits.test.indices}
    assert len(test_objs) == 1 and not test_objs & {real.object_ids[i] for i in splits.train.indices}


def test_eval_view_on_real_sample(real_samples):
    from gflab.data.dataset import eval_view

    s = real_samples[3]
    x, grasps, tf = eval_view(s, 224)
    assert x.shape == (4, 224, 224) and x.dtype == np.float32 and np.isfinite(x).all()
    assert len(grasps) == len(s.grasps)
    g0, v0 = s.grasps[0], grasps[0]
    k = 224 / 1024
    assert v0.width == pytest.approx(g0.width * k) and v0.angle == pytest.approx(g0.angle)
    assert v0.center[0] == pytest.approx((g0.center[0] + 0.5) * k - 0.5)
    back = tf.to_original(v0)
    assert np.allclose(back.center, g0.center) and back.width == pytest.approx(g0.width)


# ---------------------------------------------------------------------------------------------- written here
def test_tiny_dataset_round_trip(tiny_jacquard):
    ds = JacquardDataset(tiny_jacquard, depth="stereo")
    assert len(ds) == 12 and len(set(ds.object_ids)) == 4
    s = ds[0]
    assert s.object_id == "obj00" and s.image_id == "0_obj00" and s.rgb.shape == (64, 64, 3)
    assert len(s.grasps) == 5 and s.depth.max() == pytest.approx(0.60)
    assert ds[-1].image_id == ds.items[-1][1]
    with pytest.raises(IndexError):
        ds[12]


def test_lzw_tiff_and_nested_root(tmp_path):
    import cv2
    import tifffile

    d = tmp_path / "Jacquard_Dataset_0" / "abc"
    d.mkdir(parents=True)
    depth = np.full((8, 10), 1.25, np.float32)
    depth[0, 0] = np.nan
    depth[0, 1] = -1.0
    tifffile.imwrite(d / "2_abc_perfect_depth.tiff", depth, compression="lzw")
    cv2.imwrite(str(d / "2_abc_RGB.png"), np.zeros((8, 10, 3), np.uint8))
    (d / "2_abc_grasps.txt").write_text("5.0;4.0;-30.0;6.0;2.0\n\n4;4;90;3;1\n")
    ds = JacquardDataset(tmp_path)
    s = ds[0]
    assert s.mask is None and s.depth[0, 0] == 0 and s.depth[0, 1] == 0 and s.depth[1, 1] == pytest.approx(1.25)
    assert s.grasps[0].angle == pytest.approx(math.radians(-30)) and s.grasps[1].angle == pytest.approx(-math.pi / 2)
    assert s.path == str(d)


def test_unfinished_scene_folders_are_not_read(tmp_path):
    """A generator stopped mid-scene leaves a hidden ``.tmp-*`` folder with part of its files: not data."""
    import shutil

    d = tmp_path / "abc"
    d.mkdir()
    (d / "0_abc_RGB.png").write_bytes(b"")
    (d / "0_abc_grasps.txt").write_text("5.0;4.0;-30.0;6.0;2.0\n")
    shutil.copytree(d, tmp_path / ".tmp-abc-123")  # the same files, unfinished: no depth yet
    (tmp_path / ".tmp-abc-123" / "0_abc_grasps.txt").rename(tmp_path / ".tmp-abc-123" / "1_abc_grasps.txt")
    ds = JacquardDataset(tmp_path)
    assert ds.items == [("abc", "0_abc")]


def test_the_same_scene_under_two_sub_folders_is_an_error_naming_both(tmp_path):
    for part in ("a", "b"):  # e.g. two synthetic datasets of other seeds: both name their first scene alike
        d = tmp_path / part / "synth-train-000000"
        d.mkdir(parents=True)
        (d / "0_synth-train-000000_grasps.txt").write_text("5.0;4.0;-30.0;6.0;2.0\n")
    with pytest.raises(DatasetError, match=r"0_synth-train-000000 is there twice .*a/synth-train-000000 and .*"
                                           r"b/synth-train-000000"):
        JacquardDataset(tmp_path)


def test_errors_name_the_path(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        JacquardDataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="empty"):
        JacquardDataset(tmp_path / "empty")
    bad = tmp_path / "bad" / "o"
    bad.mkdir(parents=True)
    (bad / "0_o_grasps.txt").write_text("1;2;3;4;5\n1;2;x;4;5\n")
    with pytest.raises(DatasetError, match=r"0_o_grasps.txt:2"):
        read_jacquard_grasps(bad / "0_o_grasps.txt")
    ds = JacquardDataset(tmp_path / "bad")
    with pytest.raises(DatasetError, match="0_o_RGB.png"):
        ds[0]
    with pytest.raises(ValueError):
        JacquardDataset(tmp_path / "bad", depth="lidar")
