"""Augmentation: images and grasp rectangles move together (known answers against numpy's rot90/flips)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gflab.data.augment import AugmentParams, affine_from_params, apply_params, augment
from gflab.data.common import GraspSample, transform_grasp, warp_depth
from gflab.types import Grasp2D, wrap_angle


def _bar_sample(H: int = 96, W: int = 96, seed: int = 0) -> GraspSample:
    """A rotated bar (the object) with grasps across it: centres on the bar, jaw endpoints off it."""
    import cv2

    rng = np.random.default_rng(seed)
    ang = 0.4
    bar = Grasp2D((W / 2 - 3, H / 2 + 2), ang, 50, 12)
    mask = np.zeros((H, W), np.uint8)
    cv2.fillPoly(mask, [np.round(bar.corners()).astype(np.int32).reshape(-1, 1, 2)], 1)
    rgb = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    rgb[mask > 0] = (220, 30, 30)
    depth = np.full((H, W), 0.7, np.float32)
    depth[mask > 0] = 0.65
    grasps = []
    for t in np.linspace(-0.35, 0.35, 7):
        c = (bar.center[0] + math.cos(ang) * t * 50, bar.center[1] + math.sin(ang) * t * 50)
        grasps.append(Grasp2D(c, ang + math.pi / 2, 24, 8))
    return GraspSample(rgb, depth, mask.astype(bool), grasps, "bar", "0_bar", "mem")


def _on_mask(s: GraspSample, pts: np.ndarray) -> np.ndarray:
    p = np.round(pts).astype(int)
    H, W = s.shape
    ok = (p[:, 0] >= 0) & (p[:, 0] < W) & (p[:, 1] >= 0) & (p[:, 1] < H)
    out = np.zeros(len(p), bool)
    out[ok] = s.mask[p[ok, 1], p[ok, 0]]
    return out


def test_rotation_90_known_answer():
    s = _bar_sample(64, 64)
    out = apply_params(s, AugmentParams(angle=math.pi / 2))
    # +90° turns +x towards +y: clockwise on screen, numpy's rot90 with k=-1
    assert np.abs(out.rgb.astype(int) - np.rot90(s.rgb, k=-1).astype(int)).max() <= 1
    assert np.array_equal(out.mask, np.rot90(s.mask, k=-1))
    g = Grasp2D((40.0, 20.0), 0.3, 20.0, 10.0)
    r = transform_grasp(g, affine_from_params(AugmentParams(angle=math.pi / 2), (64, 64)))
    # about the centre (31.5, 31.5): (x, y) -> (63 - y, x)
    assert r.center == pytest.approx((43.0, 40.0))
    assert r.angle == pytest.approx(wrap_angle(0.3 + math.pi / 2))
    assert (r.width, r.jaw) == pytest.approx((20.0, 10.0))


def test_flips_known_answer():
    s = _bar_sample(48, 64)
    h = apply_params(s, AugmentParams(flip_h=True))
    v = apply_params(s, AugmentParams(flip_v=True))
    assert np.array_equal(h.rgb, s.rgb[:, ::-1]) and np.array_equal(h.mask, s.mask[:, ::-1])
    assert np.array_equal(v.rgb, s.rgb[::-1]) and np.array_equal(v.depth, s.depth[::-1])
    for g, gh, gv in zip(s.grasps, h.grasps, v.grasps):
        assert gh.center == pytest.approx((63 - g.center[0], g.center[1]))
        assert gv.center == pytest.approx((g.center[0], 47 - g.center[1]))
        for flipped in (gh, gv):  # a mirror negates the angle (mod pi)
            d = (flipped.angle + g.angle + math.pi / 2) % math.pi - math.pi / 2
            assert abs(d) < 1e-9
            assert (flipped.width, flipped.jaw) == pytest.approx((g.width, g.jaw))
    # jaw endpoints stay off the (flipped) object exactly as often as before
    for out in (h, v):
        before = np.concatenate([~_on_mask(s, g.jaw_endpoints()) for g in s.grasps]).mean()
        after = np.concatenate([~_on_mask(out, g.jaw_endpoints()) for g in out.grasps]).mean()
        assert before == after == 1.0


def test_random_augment_keeps_labels_on_the_object():
    s = _bar_sample()
    n_centres = n_on = n_end = n_end_off = 0
    for seed in range(30):
        out = augment(s, np.random.default_rng(seed), zoom=(0.8, 1.2), crop=0.1)
        assert out.rgb.shape == s.rgb.shape and out.mask.shape == s.mask.shape
        c = np.array([g.center for g in out.grasps]).reshape(-1, 2)
        n_centres += len(c)
        n_on += _on_mask(out, c).sum()
        for g in out.grasps:
            e = _on_mask(out, g.jaw_endpoints())
            n_end += 2
            n_end_off += (~e).sum()
    assert n_centres > 150  # few grasps leave the image
    assert n_on / n_centres >= 0.98
    assert n_end_off / n_end >= 0.95


def test_zoom_scales_width_and_output_size():
    s = _bar_sample()
    out = apply_params(s, AugmentParams(zoom=1.2), out_shape=(48, 48), base_scale=0.5)
    assert out.rgb.shape == (48, 48, 3) and out.depth.shape == (48, 48)
    for g, o in zip(s.grasps, out.grasps):
        assert o.width == pytest.approx(g.width * 0.6) and o.jaw == pytest.approx(g.jaw * 0.6)


def test_depth_warp_never_blends_holes():
    rng = np.random.default_rng(1)
    d = rng.uniform(0.5, 0.9, (40, 40)).astype(np.float32)
    d[rng.random((40, 40)) < 0.2] = 0.0
    M = affine_from_params(AugmentParams(angle=0.37, zoom=1.1, shift=(2.0, -3.0)), (40, 40))
    w = warp_depth(d, M, (40, 40))
    v = w[w > 0]
    assert v.size > 0.6 * w.size
    assert v.min() >= 0.5 - 1e-6 and v.max() <= 0.9 + 1e-6


def test_deterministic_for_a_seed():
    s = _bar_sample()
    a = augment(s, np.random.default_rng(7))
    b = augment(s, np.random.default_rng(7))
    c = augment(s, np.random.default_rng(8))
    assert np.array_equal(a.rgb, b.rgb) and [g.center for g in a.grasps] == [g.center for g in b.grasps]
    assert not np.array_equal(a.rgb, c.rgb)
    assert s.grasps == _bar_sample().grasps  # the input is not modified


def test_strong_shrink_keeps_images_and_grasps_together():
    """A warp shrinking > 1.5× area-averages first; labels must still land on the object."""
    import cv2

    big = _bar_sample(96, 96)  # upsampled 2× to 192² (grasps moved with the pixel-centre convention)
    up = GraspSample(cv2.resize(big.rgb, (192, 192)), cv2.resize(big.depth, (192, 192)),
                     cv2.resize(big.mask.astype(np.uint8), (192, 192), interpolation=cv2.INTER_NEAREST).astype(bool),
                     [g.scaled(2.0, (0.5, 0.5)) for g in big.grasps], "bar", "0", "mem")
    out = apply_params(up, AugmentParams(angle=0.7, zoom=1.0), out_shape=(48, 48), base_scale=0.25)
    assert out.rgb.shape == (48, 48, 3)
    c = np.array([g.center for g in out.grasps])
    assert len(c) == 7 and _on_mask(out, c).all()
    assert out.grasps[0].width == pytest.approx(up.grasps[0].width * 0.25)
    assert abs(float(out.depth[out.mask].mean()) - 0.65) < 0.01
