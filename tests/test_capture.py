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


# --------------------------------------------------------------------------------------------------------------
# calibrations written with few decimals, strings, implausible intrinsics (issue 28)
# --------------------------------------------------------------------------------------------------------------
GFLAB = str(Path(__import__("sys").executable).parent / "gflab")
SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "scene01"


def test_a_rounded_calibration_is_made_orthonormal_and_noted(folder: Path) -> None:
    from gflab.capture import NOTE_TOL, capture_notes, check_rigid

    T = np.asarray(load_capture(folder).T_base_camera)
    rounded = np.round(T, 4)
    R = rounded[:3, :3]
    assert 1e-5 < np.abs(R.T @ R - np.eye(3)).max() <= 1e-4  # passes the rigidity check, not IK's 1e-5
    _edit_camera(folder, T_base_camera=rounded.tolist())
    cap = load_capture(folder)
    R2 = cap.T_base_camera[:3, :3]
    assert np.abs(R2.T @ R2 - np.eye(3)).max() < 1e-12 and abs(np.linalg.det(R2) - 1) < 1e-12
    # the nearest rotation (the SVD's polar factor), translation untouched
    U, _, Vt = np.linalg.svd(R)
    np.testing.assert_allclose(R2, U @ Vt, atol=1e-15)
    np.testing.assert_array_equal(cap.T_base_camera[:3, 3], rounded[:3, 3])
    notes = capture_notes(cap)
    assert len(notes) == 1 and "camera.json" in notes[0] and "orthonormal" in notes[0]
    assert np.abs(cap.T_base_camera - rounded).max() > NOTE_TOL
    np.testing.assert_array_equal(check_rigid(T), T)  # an exactly rigid transform is kept bit for bit
    np.testing.assert_array_equal(check_rigid(cap.T_base_camera), cap.T_base_camera)  # the projection is final
    assert capture_notes(load_capture(SAMPLE)) == []  # 6 decimals: the correction stays under 1e-6


@pytest.mark.parametrize("changes, pattern", [
    ({"T_base_camera": [["1", 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "not strings"),
    ({"T_base_camera": [[True, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "not strings"),
    ({"fx": 1e-9}, "implausible"),
    ({"fy": 1e6}, "implausible"),
    ({"fx": 2.0}, "implausible"),  # 64 px wide: below 0.05 x the width
])
def test_strings_and_implausible_intrinsics_are_refused(folder: Path, changes: dict, pattern: str) -> None:
    _edit_camera(folder, **changes)
    with pytest.raises(CaptureError, match=pattern) as e:
        load_capture(folder)
    assert "camera.json" in str(e.value)


def test_implausible_focal_length_in_memory() -> None:
    c = _capture()
    bad = Capture(c.color, c.depth, CameraIntrinsics(64, 48, 1e-9, 51.0, 32.0, 24.0), c.T_base_camera)
    with pytest.raises(CaptureError, match="implausible"):
        validate_capture(bad)


def test_grasp_on_a_4_decimal_calibration_succeeds_and_says_so(tmp_path: Path) -> None:
    """IK needs an orthonormal rotation to 1e-5; the 4-decimal calibration is corrected and the run notes it."""
    import subprocess

    cap = tmp_path / "cap"
    shutil.copytree(SAMPLE, cap)
    cam = json.loads((cap / "camera.json").read_text())
    cam["T_base_camera"] = np.round(np.asarray(cam["T_base_camera"]), 4).tolist()
    (cap / "camera.json").write_text(json.dumps(cam))
    r = subprocess.run([GFLAB, "grasp", str(cap), "--no-sim", "--weights", "geometric", "--out", str(tmp_path / "run")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "run" / "grasp.json").read_text())
    assert doc["chosen"] is not None
    # no candidate failed for the arm's kinematics (inverse kinematics or reach): the rotation was usable
    assert not [a for a in doc["attempts"] if not a["ok"] and a["reason"] in ("ik", "reach")], doc["attempts"]
    assert any("orthonormal" in n for n in doc["notes"]) and "orthonormal" in r.stderr


def test_distortion_in_camera_json_is_undone_at_load(tmp_path):
    """camera.json's optional distortion: zero coefficients change nothing, Brown-Conrady ones are undone (the same as
    gflab.distortion on the raw arrays, intrinsics unchanged), a model gflab cannot undo is refused by name."""
    import json
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    from gflab.capture import load_capture
    from gflab.distortion import undistort_capture_arrays

    sample = Path(__file__).resolve().parents[1] / "samples" / "scene01"
    ref = load_capture(sample)
    cap = tmp_path / "cap"
    shutil.copytree(sample, cap)
    cam = json.loads((cap / "camera.json").read_text())

    def with_distortion(d):
        (cap / "camera.json").write_text(json.dumps({**cam, "distortion": d, "serial": "0123"}))

    with_distortion({"model": "brown_conrady", "coeffs": [0, 0, 0, 0, 0]})
    zero = load_capture(cap)
    assert np.array_equal(zero.color, ref.color) and np.array_equal(zero.depth, ref.depth)
    with_distortion({"model": "brown_conrady", "coeffs": [0.08, -0.02, 0.001, 0.0, 0.0]})
    und = load_capture(cap)
    import cv2

    raw_d = cv2.imread(str(sample / "depth.png"), cv2.IMREAD_UNCHANGED)
    c_exp, d_exp = undistort_capture_arrays(ref.color, raw_d, ref.intrinsics, "brown_conrady",
                                            [0.08, -0.02, 0.001, 0.0, 0.0])
    assert np.array_equal(und.color, c_exp)
    assert np.array_equal(und.depth, (d_exp.astype(np.float32) / np.float32(ref.depth_scale)))
    assert not np.array_equal(und.color, ref.color) and und.intrinsics == ref.intrinsics
    with_distortion({"model": "ftheta", "coeffs": [0.1, 0, 0, 0, 0]})
    r = subprocess.run([sys.executable, "-m", "gflab", "detect", str(cap)], capture_output=True, text=True)
    assert r.returncode == 1 and "ftheta" in r.stderr and "Traceback" not in r.stderr
