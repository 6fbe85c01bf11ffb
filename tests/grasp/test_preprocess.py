"""The depth reference of the model input: the supporting plane, fitted without intrinsics, against known planes,
Open3D's plane segmentation and the shared real captures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gflab.grasp.preprocess import (INPUT_NORM, INPUT_NORM_TABLE, fit_support_plane, input_norm_of, normalize_rgbd,
                                    support_plane_depth)
from gflab.types import CameraIntrinsics

CAPTURES = Path(__file__).resolve().parents[3] / "shared" / "data" / "captures"
K = CameraIntrinsics(224, 224, 300.0, 300.0, 111.5, 111.5)


def _table_normal(elevation_deg: float, azimuth_deg: float = 30.0) -> np.ndarray:
    """Unit normal (camera frame, pointing away from the camera) of a table seen at this elevation."""
    tilt = math.radians(90.0 - elevation_deg)
    az = math.radians(azimuth_deg)
    return np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])


def _plane_depth(n: np.ndarray, offset: float) -> np.ndarray:
    """224×224 depth (m) of the plane n·X = offset (camera frame) along every pixel's ray."""
    vv, uu = np.mgrid[0:K.height, 0:K.width]
    rays = np.stack([(uu - K.cx) / K.fx, (vv - K.cy) / K.fy, np.ones_like(uu, float)], -1)
    return (offset / (rays @ n)).astype(np.float32)


def _scene(elevation_deg: float, top: tuple[slice, slice], height: float, noise: float = 0.001, seed: int = 0):
    """A table 0.6 m away (along its normal) with a box whose top face, ``height`` m above it, covers ``top``."""
    n = _table_normal(elevation_deg)
    table = _plane_depth(n, 0.6)
    depth = table.copy()
    depth[top] = _plane_depth(n, 0.6 - height)[top]
    rng = np.random.default_rng(seed)
    depth += rng.normal(0.0, noise, depth.shape).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = 0.0  # stereo holes
    return depth, table, n


def _rgb() -> np.ndarray:
    return np.full((K.height, K.width, 3), 128, np.uint8)


@pytest.mark.parametrize("elevation", [40.0, 60.0, 90.0])
def test_table_reads_zero_and_objects_their_depth_above_it(elevation):
    """Whatever the tilt, the table channel is ≈ 0 on the table and minus the depth gap on the box; the mean
    reference keeps the table's slope (centimetres across an oblique image)."""
    top = (slice(80, 140), slice(90, 150))
    depth, table, _ = _scene(elevation, top, 0.05)
    x = normalize_rgbd(_rgb(), depth, INPUT_NORM_TABLE)[0]
    ok = depth > 0
    on_table = ok.copy()
    on_table[top] = False
    assert np.percentile(np.abs(x[on_table]), 95) < 0.003
    gap = (depth - table)[top][ok[top]]
    np.testing.assert_allclose(x[top][ok[top]], gap, atol=0.004)
    assert np.all(gap < -0.04)  # the box's top is closer than the table behind it
    if elevation < 70:
        mean_ref = normalize_rgbd(_rgb(), depth, INPUT_NORM)[0]
        assert np.ptp(mean_ref[on_table]) > 0.1


def test_the_plane_matches_its_inverse_depth_and_open3d():
    """The fit is the plane's exact inverse depth (1/z affine in u, v), and back in 3-D (with the intrinsics it
    does not need) its normal is Open3D's ``segment_plane`` normal of the same cloud."""
    o3d = pytest.importorskip("open3d")
    depth, table, n = _scene(50.0, (slice(30, 90), slice(40, 100)), 0.08)
    a, b, c = fit_support_plane(depth)
    # exact: 1/z = (n_x (u - cx)/fx + n_y (v - cy)/fy + n_z) / offset
    want = np.array([n[0] / K.fx, n[1] / K.fy, n[2] - n[0] * K.cx / K.fx - n[1] * K.cy / K.fy]) / 0.6
    np.testing.assert_allclose([a, b, c], want, rtol=0.02, atol=2e-4)
    normal = np.array([a * K.fx, b * K.fy, a * K.cx + b * K.cy + c])
    normal /= np.linalg.norm(normal)
    vv, uu = np.nonzero(depth > 0)
    z = depth[vv, uu].astype(float)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
        np.stack([(uu - K.cx) * z / K.fx, (vv - K.cy) * z / K.fy, z], 1)))
    model, _ = cloud.segment_plane(0.006, 3, 300)
    ref = np.asarray(model[:3]) / np.linalg.norm(model[:3])
    assert math.degrees(math.acos(min(1.0, abs(float(ref @ normal))))) < 0.5
    assert math.degrees(math.acos(min(1.0, abs(float(n @ normal))))) < 0.5


def test_a_large_top_face_does_not_pass_for_the_table():
    """A box top covering most of the view is a plane too, but the table shows behind it: the support wins."""
    top = (slice(20, 200), slice(20, 200))  # 65 % of the image
    depth, table, _ = _scene(60.0, top, 0.04)
    ref = support_plane_depth(depth)
    assert ref is not None
    np.testing.assert_allclose(ref, table, atol=0.002)


def test_no_plane_falls_back_to_the_mean_and_the_fit_is_deterministic():
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.3, 1.5, (K.height, K.width)).astype(np.float32)
    assert fit_support_plane(depth) is None
    np.testing.assert_array_equal(normalize_rgbd(_rgb(), depth, INPUT_NORM_TABLE), normalize_rgbd(_rgb(), depth))
    scene, _, _ = _scene(45.0, (slice(50, 90), slice(50, 90)), 0.03)
    np.testing.assert_array_equal(fit_support_plane(scene), fit_support_plane(scene.copy()))


def test_unknown_normalisations_are_refused():
    assert input_norm_of({}) == INPUT_NORM
    assert input_norm_of({"input_norm": INPUT_NORM_TABLE}) == INPUT_NORM_TABLE
    with pytest.raises(ValueError, match="normalisation"):
        input_norm_of({"input_norm": "depth-minus-median"})
    with pytest.raises(ValueError, match="normalisation"):
        normalize_rgbd(_rgb(), np.ones((K.height, K.width), np.float32), "depth-minus-median")


@pytest.mark.skipif(not CAPTURES.is_dir(), reason="needs ../shared/data/captures")
@pytest.mark.parametrize("name", ["uoc_table_0", "uoc_table_2", "arc_tote_empty"])
def test_real_captures_table_or_tote_floor_agrees_with_open3d(name):
    """On the shared D435 captures the support found from depth alone is the largest plane Open3D segments from
    the metric cloud (the table, or the empty tote's floor): the same normal within 1°, and the pixels within
    1 cm of it are most of Open3D's inliers."""
    o3d = pytest.importorskip("open3d")
    from gflab.capture import load_capture

    cap = load_capture(CAPTURES / name)
    d = np.asarray(cap.depth, np.float32)
    k = cap.intrinsics
    a, b, c = fit_support_plane(d)
    normal = np.array([a * k.fx, b * k.fy, a * k.cx + b * k.cy + c])
    normal /= np.linalg.norm(normal)
    vv, uu = np.nonzero(np.isfinite(d) & (d > 0))
    z = d[vv, uu].astype(float)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
        np.stack([(uu - k.cx) * z / k.fx, (vv - k.cy) * z / k.fy, z], 1)))
    o3d.utility.random.seed(0)
    model, inliers = cloud.segment_plane(0.006, 3, 500)
    ref = np.asarray(model[:3]) / np.linalg.norm(model[:3])
    assert math.degrees(math.acos(min(1.0, abs(float(ref @ normal))))) < 1.0
    near = np.abs(z - support_plane_depth(d)[vv, uu]) < 0.01
    assert near[np.asarray(inliers)].mean() > 0.9
