"""Capture folders: round trip, read-only loading, and one clear CaptureError per kind of bad input."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from gflab.capture import load_capture, save_capture, validate_capture
from gflab.errors import CaptureError
from gflab.geometry import look_at
from gflab.types import CameraIntrinsics, Capture




def _capture(H: int = 48, W: int = 64, with_T: bool = True) -> Capture:
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.4, 1.2, (H, W)).astype(np.float32)
    depth[:3, :5] = 0.0
    depth = (np.rint(depth * 1000) / 1000).astype(np.float32)
    K = CameraIntrinsics(W, H, 50.0, 51.0, W / 2 - 0.3, H / 2 + 0.2)
    T = look_at(np.array([0.3, -0.2, 0.6]), np.zeros(3)) if with_T else None
    return Capture(color, depth, K, T, scene={"objects": [{"name": "box"}]}, depth_scale=1000.0, device="test-cam")


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    return save_capture(_capture(), tmp_path / "cap")


def test_round_trip(folder: Path) -> None:
    src = _capture()
    cap = load_capture(folder)
    np.testing.assert_array_equal(cap.color, src.color)          # RGB survives OpenCV's BGR files
    np.testing.assert_allclose(cap.depth, src.depth, atol=5e-4)  # 1 mm quantisation
    assert cap.depth.dtype == np.float32 and np.all(cap.depth[:3, :5] == 0)
    assert cap.intrinsics == src.intrinsics
    np.testing.assert_allclose(cap.T_base_camera, src.T_base_camera)
    assert cap.scene == src.scene and cap.device == "test-cam" and cap.depth_scale == 1000.0
    # colour on disk is BGR: the red channel of the RGB array is the file's third channel
    raw = cv2.imread(str(folder / "color.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(raw[..., 2], src.color[..., 0])
    d16 = cv2.imread(str(folder / "depth.png"), cv2.IMREAD_UNCHANGED)
    assert d16.dtype == np.uint16
    cam = json.loads((folder / "camera.json").read_text())
    assert {"width", "height", "fx", "fy", "cx", "cy", "depth_scale", "T_base_camera", "device"} <= set(cam)


def test_save_is_atomic_and_refuses_overwrite(tmp_path: Path) -> None:
    dst = save_capture(_capture(), tmp_path / "cap")
    with pytest.raises(CaptureError, match="already exists"):
        save_capture(_capture(), dst)
    save_capture(_capture(with_T=False), dst, overwrite=True)
    assert load_capture(dst).T_base_camera is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cap"]  # no temp folders left behind


def test_load_never_modifies_files(folder: Path) -> None:
    def digest() -> dict[str, str]:
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}

    before = digest()
    mtimes = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    cap = load_capture(folder)
    cap.depth[:] = 0  # mutating the loaded arrays must not touch the files either
    assert digest() == before
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == mtimes


def _edit_camera(folder: Path, **changes) -> None:
    cam = json.loads((folder / "camera.json").read_text())
    for k, v in changes.items():
        if v is None:
            cam.pop(k, None)
        else:
            cam[k] = v
    (folder / "camera.json").write_text(json.dumps(cam))


@pytest.mark.parametrize("changes, pattern", [
    ({"depth_scale": None}, "missing key 'depth_scale'"),
    ({"depth_scale": 0}, "'depth_scale' must be positive"),
    ({"depth_scale": -1000}, "'depth_scale' must be positive"),
    ({"fx": 0.0}, "focal length 'fx' must be positive"),
    ({"cx": 100.0}, "cx=100.0 lies outside"),
    ({"cy": -3.0}, "cy=-3.0 lies outside"),
    ({"width": 65}, "disagrees with the images"),
    ({"fy": "fast"}, "'fy' must be a finite number"),
    ({"T_base_camera": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "must be 4×4"),
    ({"T_base_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "not a rigid transform"),
    ({"T_base_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]}, "last row"),
    ({"T_base_camera": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "det"),
])
def test_bad_camera_json(folder: Path, changes: dict, pattern: str) -> None:
    _edit_camera(folder, **changes)
    with pytest.raises(CaptureError, match=pattern) as e:
        load_capture(folder)
    assert "camera.json" in str(e.value)


def test_missing_files(folder: Path, tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="does not exist"):
        load_capture(tmp_path / "nowhere")
    for name in ("color.png", "depth.png", "camera.json"):
        f = tmp_path / f"c_{name}"
        shutil.copytree(folder, f)
        (f / name).unlink()
        with pytest.raises(CaptureError, match=f"{name}: file is missing"):
            load_capture(f)


def test_unreadable_png_and_json(folder: Path) -> None:
    (folder / "depth.png").write_bytes(b"not a png at all")
    with pytest.raises(CaptureError, match=r"depth\.png: not a readable PNG"):
        load_capture(folder)


@pytest.mark.parametrize("name", ["camera.json", "scene.json"])
def test_invalid_json(folder: Path, name: str) -> None:
    (folder / name).write_text("{'width': 64,")
    with pytest.raises(CaptureError, match=f"{name}: invalid JSON"):
        load_capture(folder)


def test_depth_not_16_bit(folder: Path) -> None:
    cv2.imwrite(str(folder / "depth.png"), np.full((48, 64), 100, np.uint8))
    with pytest.raises(CaptureError, match=r"depth\.png: depth must be 16-bit"):
        load_capture(folder)
    cv2.imwrite(str(folder / "depth.png"), np.full((48, 64, 3), 100, np.uint16))
    with pytest.raises(CaptureError, match="single-channel"):
        load_capture(folder)


def test_size_mismatch(folder: Path) -> None:
    cv2.imwrite(str(folder / "depth.png"), np.full((40, 64), 800, np.uint16))
    with pytest.raises(CaptureError, match=r"depth\.png: depth is 64×40 but color\.png is 64×48"):
        load_capture(folder)


def test_no_valid_depth(folder: Path) -> None:
    cv2.imwrite(str(folder / "depth.png"), np.zeros((48, 64), np.uint16))
    with pytest.raises(CaptureError, match="no valid pixel"):
        load_capture(folder)


def test_colour_must_be_8bit_rgb(folder: Path) -> None:
    cv2.imwrite(str(folder / "color.png"), np.zeros((48, 64), np.uint8))
    with pytest.raises(CaptureError, match=r"color\.png: colour must be an RGB image"):
        load_capture(folder)
    cv2.imwrite(str(folder / "color.png"), np.zeros((48, 64, 3), np.uint16))
    with pytest.raises(CaptureError, match="colour must be 8-bit"):
        load_capture(folder)


def test_validate_in_memory() -> None:
    cap = _capture()
    validate_capture(cap)
    bad = Capture(cap.color, cap.depth * 100.0, cap.intrinsics, depth_scale=1000.0)  # 120 m: not 16-bit-able
    with pytest.raises(CaptureError, match="does not fit 16 bits"):
        validate_capture(bad)
    with pytest.raises(CaptureError, match="uint8"):
        validate_capture(Capture(cap.color.astype(np.float32), cap.depth, cap.intrinsics))


@pytest.mark.parametrize("name, scale", [("arc_tote", 10000.0), ("arc_tote_empty", 10000.0),
                                         ("uoc_table_0", 1000.0), ("uoc_table_3", 1000.0)])
def test_shared_captures_load(name: str, scale: float, shared) -> None:
    p = shared("data", "captures", name)
    cap = load_capture(p)
    assert cap.shape == (480, 640) and cap.depth_scale == scale and cap.T_base_camera is None
    valid = cap.depth[cap.depth > 0]
    assert 0.3 < float(np.median(valid)) < 1.5  # metres: the depth scale was applied
