"""Cornell loader on files written here in the real format (no real Cornell data is available)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from gflab.data.cornell import CornellDataset, read_cornell_rectangles, read_object_map, read_pcd_depth
from gflab.data.splits import object_split
from gflab.errors import DatasetError

H, W = 480, 640
PCD_HEADER = """# .PCD v.7 - Point Cloud Data file format
FIELDS x y z rgb index
SIZE 4 4 4 4 4
TYPE F F F F U
COUNT 1 1 1 1 1
WIDTH {n}
HEIGHT 1
POINTS {n}
DATA ascii
"""


def _scene_range() -> np.ndarray:
    """Ground-truth range image (metres): a plane ~1.2 m away with a box 5 cm nearer."""
    v, u = np.mgrid[0:H, 0:W]
    r = 1.2 + 0.0002 * (v - H / 2)
    r[200:280, 280:360] -= 0.05
    return r.astype(np.float64)


def _write_pcd(path: Path, r_m: np.ndarray, holes: np.ndarray, nan_rows: np.ndarray) -> None:
    """Cornell-style PCD: points in millimetres in a frame that is not the camera's (x forward-ish)."""
    v, u = np.mgrid[0:H, 0:W]
    az = (u - W / 2) / 600.0
    el = (v - H / 2) / 600.0
    d = np.stack([np.ones_like(az), -az, -el], axis=-1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    p = d * (r_m * 1000.0)[..., None]
    idx = np.arange(H * W)
    keep = ~holes.reshape(-1)
    pts = p.reshape(-1, 3)[keep]
    rows = [f"{x:.4f} {y:.4f} {z:.4f} 4.2108e+06 {i}" for (x, y, z), i in zip(pts, idx[keep])]
    for k in np.flatnonzero(nan_rows.reshape(-1)[keep]):
        rows[k] = f"nan nan nan 0 {idx[keep][k]}"
    path.write_text(PCD_HEADER.format(n=len(rows)) + "\n".join(rows) + "\n")


def _write_cpos(path: Path) -> None:
    rects = [
        [(300, 240), (340, 240), (340, 250), (300, 250)],  # opening along +x, 40 × 10
        [(320, 220), (320, 260), (310, 260), (310, 220)],  # opening along +y
        [(1, 2), (float("nan"), float("nan")), (3, 4), (5, 6)],  # skipped
    ]
    path.write_text("".join(f"{x} {y}\n" for r in rects for x, y in r))


@pytest.fixture(scope="module")
def cornell_root(tmp_path_factory) -> Path:
    import cv2
    import tifffile

    root = tmp_path_factory.mktemp("cornell")
    rng = np.random.default_rng(0)
    r = _scene_range()
    for folder, num in (("01", 100), ("01", 101), ("02", 102), ("02", 207)):
        d = root / folder
        d.mkdir(exist_ok=True)
        stem = f"pcd{num:04d}"
        cv2.imwrite(str(d / f"{stem}r.png"), rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        _write_cpos(d / f"{stem}cpos.txt")
        if num == 100:
            holes = np.zeros((H, W), bool)
            holes[10:30, 10:40] = True
            nan_rows = np.zeros((H, W), bool)
            nan_rows[100, 100:120] = True
            _write_pcd(d / f"{stem}.txt", r, holes, nan_rows)
        else:
            depth = r.astype(np.float32)
            depth[0:5, 0:5] = np.nan
            tifffile.imwrite(d / f"{stem}d.tiff", depth * (1000.0 if num == 101 else 1.0))
    (root / "z.txt").write_text("100 7 mug\n100 7 mug\n101 7 mug\n102 9 shoe left\n207 3 banana 0\n")
    return root


def test_pcd_depth_metres_from_range(cornell_root):
    d = read_pcd_depth(cornell_root / "01" / "pcd0100.txt")
    r = _scene_range()
    ok = d > 0
    assert not ok[10:30, 10:40].any() and not ok[100, 100:120].any()  # holes and NaN points stay holes
    assert ok.sum() == H * W - 20 * 30 - 20
    assert np.abs(d[ok] - r[ok]).max() < 1e-4  # millimetres → metres, Euclidean range
    z = read_pcd_depth(cornell_root / "01" / "pcd0100.txt", mode="z")
    assert 0 < np.median(z[z > 0]) < np.median(d[ok])


def test_dataset_samples(cornell_root):
    with pytest.warns(UserWarning, match="blocks of 5"):
        ds = CornellDataset(cornell_root)
    assert len(ds) == 4 and [i for _, i in ds.items] == ["pcd0100", "pcd0101", "pcd0102", "pcd0207"]
    assert ds.object_ids == ["block0020", "block0020", "block0020", "block0041"]
    r = _scene_range()
    for i in range(4):
        s = ds[i]
        assert s.rgb.shape == (H, W, 3) and s.mask is None and s.depth.dtype == np.float32
        assert (s.depth > 0).all()  # inpainted
        assert np.median(np.abs(s.depth - r)) < 1e-4  # metres whatever the file's unit (d.tiff in mm for 101)
        assert abs(s.depth[20, 25] - r[20, 25]) < 0.01  # a filled hole is near its surroundings
        assert len(s.grasps) == 2
    g0, g1 = ds[0].grasps
    assert g0.center == pytest.approx((320, 245)) and g0.width == pytest.approx(40) and g0.jaw == pytest.approx(10)
    assert g0.angle == pytest.approx(0.0) and abs(abs(g1.angle) - math.pi / 2) < 1e-9
    raw = CornellDataset(cornell_root, object_map=cornell_root / "z.txt", inpaint=False)[1]
    assert raw.depth[0, 0] == 0 and raw.depth[10, 10] > 0


def test_object_map_and_object_split(cornell_root):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = CornellDataset(cornell_root, object_map=cornell_root / "z.txt")
    assert ds.object_ids == ["7", "7", "9", "3"]
    for seed in range(5):
        tr, te = object_split(ds.object_ids, 0.34, seed=seed)
        assert not {ds.object_ids[i] for i in tr} & {ds.object_ids[i] for i in te}
    assert read_object_map(cornell_root / "z.txt")[102] == "9"


def test_cache_tiffs(cornell_root, tmp_path):
    import shutil

    root = tmp_path / "c"
    shutil.copytree(cornell_root, root)
    with pytest.warns(UserWarning):
        ds = CornellDataset(root, inpaint=False)
    before = ds[0].depth
    assert ds.write_depth_tiffs() == 1 and (root / "01" / "pcd0100d.tiff").exists()
    assert np.array_equal(ds[0].depth, before)


def test_errors(tmp_path, cornell_root):
    with pytest.raises(DatasetError, match="does not exist"):
        CornellDataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="no Cornell images"):
        CornellDataset(tmp_path / "empty")
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2\n3 4\n5 6\n")
    with pytest.raises(DatasetError, match="multiple of 4"):
        read_cornell_rectangles(bad)
    partial = tmp_path / "z.txt"
    partial.write_text("100 7 mug\n")
    with pytest.raises(DatasetError, match="no object for image"):
        CornellDataset(cornell_root, object_map=partial)
    binary = tmp_path / "pcd0001.txt"
    binary.write_text("FIELDS x y z rgb index\nDATA binary\n")
    with pytest.raises(DatasetError, match="ascii"):
        read_pcd_depth(binary)
