"""GraspMapDataset and eval_view: shapes, label-independent test views, transforms back to the original image."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gflab.data.common import GraspSample
from gflab.data.dataset import GraspMapDataset, eval_view, view_box
from gflab.data.jacquard import JacquardDataset
from gflab.types import Grasp2D


class _ListDataset:
    def __init__(self, samples):
        self.samples = samples
        self.object_ids = [s.object_id for s in samples]

    def __len__(self):
        return len(self.samples)

    def __getitem__(self, i):
        return self.samples[i]


def _cornell_like(seed: int = 0) -> GraspSample:
    """A 480×640 image with a box near the centre and three grasps across it."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = np.full((480, 640), 0.8, np.float32)
    depth[200:280, 280:360] = 0.75
    depth[rng.random((480, 640)) < 0.05] = 0.0
    mask = np.zeros((480, 640), bool)
    mask[200:280, 280:360] = True
    grasps = [Grasp2D((319.5 + dx, 239.5), math.pi / 2, 100, 20) for dx in (-20, 0, 20)]
    return GraspSample(rgb, depth, mask, grasps, f"o{seed}", f"pcd{seed:04d}", "mem")


def test_eval_view_crop_and_pad_transforms():
    s = _cornell_like()
    assert view_box((480, 640), "crop") == (80, 0, 480, 480)
    assert view_box((480, 640), "pad") == (0, -80, 640, 640)
    for view, side in (("crop", 480), ("pad", 640)):
        x, grasps, tf = eval_view(s, 224, view=view)
        assert x.shape == (4, 224, 224) and x.dtype == np.float32 and np.isfinite(x).all()
        k = 224 / side
        g = grasps[1]
        assert g.center == pytest.approx((111.5, 111.5)) and g.width == pytest.approx(100 * k)
        assert abs(wrap_angle_diff(g.angle, math.pi / 2)) < 1e-9
        assert tf.scale == pytest.approx(k)
        for a, b in zip(s.grasps, grasps):
            back = tf.to_original(b)
            assert back.center == pytest.approx(a.center) and back.width == pytest.approx(a.width)
            assert back.jaw == pytest.approx(a.jaw) and abs(wrap_angle_diff(back.angle, a.angle)) < 1e-9
        assert tf.points_to_original(np.array([111.5, 111.5])) == pytest.approx((319.5, 239.5))


def wrap_angle_diff(a: float, b: float) -> float:
    return (a - b + math.pi / 2) % math.pi - math.pi / 2


def test_eval_view_ignores_labels():
    s = _cornell_like()
    moved = GraspSample(s.rgb, s.depth, s.mask, [Grasp2D((30, 30), 0.0, 40, 10)], "o", "i", "mem")
    x1, _, t1 = eval_view(s, 96)
    x2, _, t2 = eval_view(moved, 96)
    assert np.array_equal(x1, x2) and np.array_equal(t1.M, t2.M)


def test_map_dataset_items_and_targets():
    base = _ListDataset([_cornell_like(i) for i in range(3)])
    ds = GraspMapDataset(base, [2, 0], size=64, train=False, width_norm=30.0)
    assert len(ds) == 2
    x, y, idx = ds[0]
    assert idx == 2 and x.shape == (4, 64, 64) and x.dtype == torch.float32
    assert set(y) == {"quality", "cos", "sin", "width"} and all(v.shape == (1, 64, 64) for v in y.values())
    q = y["quality"][0]
    assert q[31, 31] == 1.0 and q[2, 2] == 0.0
    # vertical opening axis: cos 2θ = -1; width 100 px · 64/480 = 13.3 px / 30
    assert y["cos"][0, 31, 31] == pytest.approx(-1.0) and y["sin"][0, 31, 31] == pytest.approx(0.0, abs=1e-6)
    assert y["width"][0, 31, 31] == pytest.approx(100 * 64 / 480 / 30, rel=1e-4)
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=2)))
    assert batch[0].shape == (2, 4, 64, 64) and batch[1]["quality"].shape == (2, 1, 64, 64)
    assert batch[2].tolist() == [2, 0]


def test_train_mode_augments_deterministically():
    base = _ListDataset([_cornell_like(0)])
    a = GraspMapDataset(base, size=64, train=True, width_norm=30.0, seed=5)
    b = GraspMapDataset(base, size=64, train=True, width_norm=30.0, seed=5)
    xa = [a[0][0] for _ in range(3)]
    xb = [b[0][0] for _ in range(3)]
    assert all(torch.equal(u, v) for u, v in zip(xa, xb))
    assert not torch.equal(xa[0], xa[1])  # successive draws differ
    a.set_epoch(1)
    assert not torch.equal(a[0][0], xa[0])
    no_aug = GraspMapDataset(base, size=64, train=True, width_norm=30.0, augment=False)
    ev = GraspMapDataset(base, size=64, train=False, width_norm=30.0)
    assert torch.equal(no_aug[0][0], ev[0][0])
    # the augmented labels still sit on the (augmented) object
    for _ in range(5):
        v = a.sample(0)
        c = np.round([g.center for g in v.grasps]).astype(int)
        assert v.rgb.shape == (64, 64, 3) and v.mask[c[:, 1], c[:, 0]].all()


def test_on_tiny_jacquard(tiny_jacquard):
    base = JacquardDataset(tiny_jacquard)
    ds = GraspMapDataset(base, size=32, train=True, width_norm=20.0, seed=0)
    for k in range(len(ds)):
        x, y, idx = ds[k]
        assert torch.isfinite(x).all() and idx == k
        assert float(y["quality"].sum()) > 0


def test_splits_deterministic_disjoint_and_validation_from_train_only():
    from gflab.data.splits import image_split, object_split, validation_split

    ids = [f"obj{i // 4:02d}" for i in range(100)]  # 25 objects × 4 images
    tr, te = image_split(100, 0.1, seed=1)
    assert len(te) == 10 and len(tr) == 90 and not set(tr) & set(te)
    assert np.array_equal(te, image_split(100, 0.1, seed=1)[1]) and not np.array_equal(te, image_split(100, 0.1, 2)[1])
    otr, ote = object_split(ids, 0.2, seed=0)
    assert len({ids[i] for i in ote}) == 5 and not {ids[i] for i in otr} & {ids[i] for i in ote}
    # independent of item order
    perm = np.random.default_rng(0).permutation(100)
    _, ote_p = object_split([ids[i] for i in perm], 0.2, seed=0)
    assert {ids[perm[i]] for i in ote_p} == {ids[i] for i in ote}
    a, v = validation_split(otr, 0.1, seed=0, object_ids_per_item=ids)
    assert set(a) | set(v) == set(otr) and not set(v) & set(ote) and not {ids[i] for i in a} & {ids[i] for i in v}
