"""Encode/decode round trips and policy checks for the grasp maps."""

import math

import numpy as np
import pytest

from gflab.grasp.maps import decode_maps, encode_grasps, find_peaks
from gflab.grasp.preprocess import inpaint_depth, normalize_rgbd
from gflab.types import Grasp2D


@pytest.mark.parametrize("angle_deg", [-89.0, -45.0, -10.0, 0.0, 17.0, 60.0, 89.0])
def test_encode_decode_recovers_known_grasps(angle_deg):
    gts = [Grasp2D((60.5, 70.0), math.radians(angle_deg), 42.0, 20.0),
           Grasp2D((160.0, 150.0), math.radians(-angle_deg / 2), 30.0, 15.0)]
    maps = encode_grasps(gts, (224, 224), width_norm=100.0)
    out = decode_maps(maps["quality"], maps["cos"], maps["sin"], maps["width"], width_norm=100.0,
                      top_k=2, min_distance=10, threshold=0.1)
    assert len(out) == 2
    for gt in gts:
        best = min(out, key=lambda g: math.dist(g.center, gt.center))
        assert math.dist(best.center, gt.center) <= 1.0
        d = (best.angle - gt.angle + math.pi / 2) % math.pi - math.pi / 2
        assert abs(math.degrees(d)) <= 2.0
        assert abs(best.width - gt.width) <= 1.0
        assert best.jaw == pytest.approx(best.width / 2)


def test_encode_marks_centre_third_only():
    g = Grasp2D((50, 50), 0.0, 60.0, 20.0)
    m = encode_grasps([g], (100, 100), width_norm=100.0)
    q = m["quality"]
    assert q[50, 50] == 1.0
    assert q[50, 50 + 25] == 0.0  # inside the rectangle but outside its centre third
    assert q[50 + 12, 50] == 0.0  # beyond the jaw
    assert np.allclose(m["cos"][q > 0], 1.0) and np.allclose(m["sin"][q > 0], 0.0)
    assert np.allclose(m["width"][q > 0], 0.6)


def test_width_clipped_and_normaliser_validated():
    m = encode_grasps([Grasp2D((30, 30), 0.3, 300.0, 20.0)], (64, 64), width_norm=100.0)
    assert m["width"].max() == 1.0
    with pytest.raises(ValueError):
        encode_grasps([], (8, 8), width_norm=0)


def test_peaks_respect_min_distance_threshold_and_topk():
    q = np.zeros((50, 50), np.float32)
    q[10, 10], q[10, 13], q[40, 40], q[25, 5] = 0.9, 0.8, 0.7, 0.05
    assert find_peaks(q, min_distance=5, threshold=0.1, top_k=5) == [(10, 10), (40, 40)]
    assert find_peaks(q, min_distance=1, threshold=0.1, top_k=5) == [(10, 10), (10, 13), (40, 40)]
    assert find_peaks(q, min_distance=1, threshold=0.1, top_k=1) == [(10, 10)]
    assert find_peaks(q, min_distance=1, threshold=0.95, top_k=5) == []


def test_decode_with_zero_threshold_always_returns_one():
    z = np.zeros((32, 32), np.float32)
    out = decode_maps(z, z, z, z, threshold=0.0, top_k=1)
    assert len(out) == 1


def test_inpaint_and_normalize():
    d = np.full((40, 50), 0.8, np.float32)
    d[10:20, 10:20] = 0.0
    d[5, 5] = np.nan
    f = inpaint_depth(d)
    assert np.all(np.isfinite(f)) and np.allclose(f, 0.8, atol=1e-3)
    assert np.isnan(d[5, 5])  # the input is not modified
    rgb = np.zeros((40, 50, 3), np.uint8)
    rgb[..., 0] = 255
    x = normalize_rgbd(rgb, d)
    assert x.shape == (4, 40, 50) and x.dtype == np.float32
    assert abs(x[0].mean()) < 1e-5 and abs(x[1:].mean()) < 1e-5
    assert np.all(np.abs(x[0]) <= 1.0)
    with pytest.raises(ValueError):
        inpaint_depth(np.zeros((4, 4), np.float32))

