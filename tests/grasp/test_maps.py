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


def test_angle_bin_of_known_angles():
    """Nearest bin centre k·π/K, angles taken mod π (θ and θ+π are the same grasp)."""
    from gflab.grasp.maps import angle_bin, bin_centres

    assert [angle_bin(math.radians(a), 12) for a in (0, 7, 8, 90, 172, 173, 180, -10, 185)] == \
        [0, 0, 1, 6, 11, 0, 0, 11, 0]
    assert np.allclose(np.degrees(bin_centres(6)), [0, 30, 60, 90, 120, 150])
    with pytest.raises(ValueError):
        angle_bin(0.0, 0)


def test_angle_from_bins_centre_neighbours_and_wrap():
    """The best bin alone gives its centre; a heavier neighbour pulls the angle towards it; bins 0 and K−1 are
    neighbours (0° and 165° average to about −7.5°, i.e. 172.5°)."""
    from gflab.grasp.maps import angle_from_bins

    v = np.zeros(12)
    v[4] = 1.0
    assert math.degrees(float(angle_from_bins(v))) == pytest.approx(60.0)
    v[3], v[5] = 0.2, 0.2
    assert math.degrees(float(angle_from_bins(v))) == pytest.approx(60.0)
    v[5] = 0.8
    assert 60.0 < math.degrees(float(angle_from_bins(v))) < 67.5
    w = np.zeros(12)
    w[0], w[11] = 1.0, 1.0
    assert math.degrees(float(angle_from_bins(w))) == pytest.approx(-7.5, abs=1e-6)
    maps = np.zeros((12, 2, 3))
    maps[6] = 1.0
    assert np.allclose(np.abs(angle_from_bins(maps)), math.pi / 2)


def test_angle_bins_keep_both_directions_where_rectangles_cross():
    """Two perpendicular grasps at one place: cos/sin keep only the last drawn, the bins keep both; decoding with
    the bins returns a direction that is one of the two (the better bin), never the average."""
    gts = [Grasp2D((100.0, 100.0), 0.0, 45.0, 20.0), Grasp2D((100.0, 100.0), math.pi / 2, 45.0, 20.0)]
    maps = encode_grasps(gts, (224, 224), width_norm=100.0, angle_bins=12)
    assert maps["bins"].shape == (12, 224, 224)
    assert maps["bins"][0, 100, 100] == 1.0 and maps["bins"][6, 100, 100] == 1.0
    assert maps["bins"][[1, 2, 3, 4, 5, 7, 8, 9, 10, 11], 100, 100].sum() == 0.0
    assert maps["cos"][100, 100] == pytest.approx(-1.0)  # the last drawn (90°) only
    assert np.array_equal(maps["bins"].max(axis=0), maps["quality"])  # the bins' union is the quality map
    plain = encode_grasps(gts, (224, 224), width_norm=100.0)
    assert all(np.array_equal(plain[k], maps[k]) for k in plain)  # the four maps do not change
    bins = maps["bins"].copy()
    bins[0] *= 0.9  # the predicted bins prefer 90° a little
    out = decode_maps(maps["quality"], maps["cos"], maps["sin"], maps["width"], 100.0, top_k=1, threshold=0.0,
                      bins=bins)
    assert abs(math.degrees(out[0].angle)) == pytest.approx(90.0, abs=0.5)
    bins = maps["bins"].copy()
    bins[6] *= 0.9
    out = decode_maps(maps["quality"], maps["cos"], maps["sin"], maps["width"], 100.0, top_k=1, threshold=0.0,
                      bins=bins)
    assert math.degrees(out[0].angle) == pytest.approx(0.0, abs=0.5)
    with pytest.raises(ValueError, match="K×224×224"):
        decode_maps(maps["quality"], maps["cos"], maps["sin"], maps["width"], 100.0, bins=bins[:, :10])


@pytest.mark.parametrize("angle_deg", [-80.0, -31.0, 0.0, 22.0, 52.5, 88.0])
def test_decode_from_encoded_bins_within_half_a_bin(angle_deg):
    """Decoding an encoded target through its bins gives the angle within half a bin (7.5° for 12 bins)."""
    gt = Grasp2D((90.0, 120.0), math.radians(angle_deg), 40.0, 20.0)
    maps = encode_grasps([gt], (224, 224), width_norm=100.0, angle_bins=12)
    out = decode_maps(maps["quality"], maps["cos"], maps["sin"], maps["width"], 100.0, top_k=1, threshold=0.0,
                      bins=maps["bins"])
    d = (out[0].angle - gt.angle + math.pi / 2) % math.pi - math.pi / 2
    assert abs(math.degrees(d)) <= 7.5 + 1e-6
    assert math.dist(out[0].center, gt.center) <= 2.5  # a flat 20-px region: the plateau within 5 px of the peak
