"""RealSense capture through librealsense's own code path, without a camera, and the lens-distortion undo.

A recording is written here with librealsense itself: a ``rs.software_device`` with a depth sensor (z16, the
``depth_units`` option) and a colour sensor (rgb8), frames of the shipped synthetic capture injected with
``on_video_frame`` and recorded by ``rs.recorder`` to a ``.db3``. ``gflab capture --recording`` reads it back through
the playback device like a camera, and the capture it writes must be the injected one.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO

rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the realsense extra) is not installed")

import cv2  # noqa: E402

from gflab.capture import load_capture  # noqa: E402
from gflab.distortion import distortion_map, undistort_capture_arrays  # noqa: E402
from gflab.devices.realsense import NO_DEVICE_MESSAGE, read_recording  # noqa: E402
from gflab.errors import CaptureError, GflabError  # noqa: E402
from gflab.types import CameraIntrinsics  # noqa: E402

SAMPLE = REPO / "samples" / "scene01"
SERIAL = "GFLAB0001"
N_FRAMES = 3
GFLAB = [sys.executable, "-m", "gflab"]


def _sample() -> tuple[dict, np.ndarray, np.ndarray]:
    cam = json.loads((SAMPLE / "camera.json").read_text())
    color = cv2.imread(str(SAMPLE / "color.png"), cv2.IMREAD_COLOR)[..., ::-1].copy()
    depth = cv2.imread(str(SAMPLE / "depth.png"), cv2.IMREAD_UNCHANGED)
    return cam, color, depth


def frame_depth(depth: np.ndarray, k: int) -> np.ndarray:
    """The depth injected as frame k: the sample's, valid pixels raised by k units (so frames differ)."""
    return np.where(depth > 0, depth + k, 0).astype(np.uint16)


def _intrinsics(w: int, h: int, fx: float, fy: float, cx: float, cy: float) -> "rs.intrinsics":
    K = rs.intrinsics()
    K.width, K.height, K.fx, K.fy, K.ppx, K.ppy = w, h, fx, fy, cx, cy
    K.model, K.coeffs = rs.distortion.none, [0.0] * 5
    return K


def write_recording(path: Path, half_depth: bool = False) -> Path:
    """Record N_FRAMES frame pairs of the sample with librealsense's recorder (see the module docstring).

    ``half_depth``: the depth stream at half the colour resolution (so reading it needs ``rs.align``); otherwise
    the depth stream has the colour's intrinsics and an identity extrinsic (already registered).
    """
    cam, color, depth = _sample()
    W, H = cam["width"], cam["height"]
    Kc = _intrinsics(W, H, cam["fx"], cam["fy"], cam["cx"], cam["cy"])
    if half_depth:  # pixel centres at integers: colour u <-> depth (u + 0.5) / 2 - 0.5
        Kd = _intrinsics(W // 2, H // 2, cam["fx"] / 2, cam["fy"] / 2, (cam["cx"] + 0.5) / 2 - 0.5,
                         (cam["cy"] + 0.5) / 2 - 0.5)
    else:
        Kd = Kc
    dev = rs.software_device()
    dev.register_info(rs.camera_info.name, "gflab software RealSense")
    dev.register_info(rs.camera_info.serial_number, SERIAL)
    depth_sensor, color_sensor = dev.add_sensor("Depth"), dev.add_sensor("Color")

    def stream(kind, uid, K, fmt, bpp):
        s = rs.video_stream()
        s.type, s.index, s.uid, s.width, s.height, s.fps, s.bpp, s.fmt, s.intrinsics = (
            kind, 0, uid, K.width, K.height, 30, bpp, fmt, K)
        return s

    dprof = depth_sensor.add_video_stream(stream(rs.stream.depth, 0, Kd, rs.format.z16, 2), True)
    depth_sensor.add_read_only_option(rs.option.depth_units, 1.0 / cam["depth_scale"])
    cprof = color_sensor.add_video_stream(stream(rs.stream.color, 1, Kc, rs.format.rgb8, 3), True)
    ext = rs.extrinsics()
    ext.rotation, ext.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0, 0.0, 0.0]
    dprof.register_extrinsics_to(cprof, ext)
    dev.create_matcher(rs.matchers.dlr_c)

    rec = rs.recorder(str(path), dev)
    sensors = rec.query_sensors()
    got: list[int] = []
    for s in sensors:
        s.open(s.get_stream_profiles()[0])
        s.start(lambda f: got.append(1))
    keep = []  # librealsense reads the pixels after on_video_frame returns: keep them alive
    for k in range(N_FRAMES):
        d = frame_depth(depth, k)
        if half_depth:
            d = np.ascontiguousarray(d[::2, ::2])
        for sensor, prof, arr, bpp in ((depth_sensor, dprof, d, 2), (color_sensor, cprof, color, 3)):
            f = rs.software_video_frame()
            arr = np.ascontiguousarray(arr)
            keep.append(arr)
            f.pixels, f.bpp, f.stride = arr, bpp, arr.shape[1] * bpp
            f.timestamp, f.domain, f.frame_number = k * 1000.0 / 30, rs.timestamp_domain.hardware_clock, k
            f.profile = prof.as_video_stream_profile()
            sensor.on_video_frame(f)
        time.sleep(0.03)
    deadline = time.monotonic() + 5.0
    while len(got) < 2 * N_FRAMES and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(got) == 2 * N_FRAMES, f"the recorder passed on {len(got)} of {2 * N_FRAMES} injected frames"
    for s in sensors:
        s.stop()
        s.close()
    del sensors, rec  # the recorder writes the file when released
    assert path.is_file() and path.stat().st_size > 0
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("rec") / "scene01.db3")


@pytest.fixture(scope="module")
def captured(recording, tmp_path_factory) -> Path:
    """``gflab capture OUT --recording scene01.db3 --frame 1 --T-base-camera T.json`` (the sample's own pose)."""
    tmp = tmp_path_factory.mktemp("cap")
    T = json.loads((SAMPLE / "camera.json").read_text())["T_base_camera"]
    (tmp / "T.json").write_text(json.dumps(T))
    out = tmp / "capture"
    r = gflab("capture", str(out), "--recording", str(recording), "--frame", "1", "--T-base-camera",
              str(tmp / "T.json"))
    assert r.returncode == 0, r.stderr
    return out


def gflab(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    return subprocess.run([*GFLAB, *args], capture_output=True, text=True, cwd=cwd or REPO, env=env, timeout=300)


# ------------------------------------------------------------------------------------------------------------------
# the recording round trip
# ------------------------------------------------------------------------------------------------------------------
def test_playback_returns_the_injected_frames_bit_for_bit(recording):
    cam, color, depth = _sample()
    for k in (0, N_FRAMES - 1):
        f = read_recording(recording, frame=k)
        assert f.alignment == "registered"
        assert f.depth_raw.dtype == np.uint16 and np.array_equal(f.depth_raw, frame_depth(depth, k))
        assert np.array_equal(f.color, color)
        K = f.intrinsics
        assert (K.width, K.height, K.fx, K.fy, K.cx, K.cy) == (cam["width"], cam["height"], cam["fx"], cam["fy"],
                                                               cam["cx"], cam["cy"])
        assert f.depth_scale == cam["depth_scale"] == 1000
        assert abs(f.depth_units_m - 0.001) < 1e-9
        assert f.serial == SERIAL and f.distortion_model == "none" and f.distortion_coeffs == (0.0,) * 5


def test_capture_from_recording_gives_back_the_capture(captured):
    cam, color, depth = _sample()
    cap = load_capture(captured)
    assert np.array_equal(cv2.imread(str(captured / "depth.png"), cv2.IMREAD_UNCHANGED), frame_depth(depth, 1))
    np.testing.assert_array_equal(cap.depth, frame_depth(depth, 1).astype(np.float32) / np.float32(1000.0))
    assert np.array_equal(cap.color, color)
    K = cap.intrinsics
    assert (K.width, K.height, K.fx, K.fy, K.cx, K.cy) == (cam["width"], cam["height"], cam["fx"], cam["fy"],
                                                           cam["cx"], cam["cy"])
    assert cap.depth_scale == cam["depth_scale"]
    # the 6-decimal rotation is projected onto SO(3) at load (gflab.capture.check_rigid): within 1e-6 of what was
    # written
    np.testing.assert_allclose(cap.T_base_camera, cam["T_base_camera"], atol=1e-6)
    doc = json.loads((captured / "camera.json").read_text())
    assert doc["serial"] == SERIAL
    assert doc["distortion"] == {"model": "none", "coeffs": [0.0] * 5}
    assert SERIAL in doc["device"] and "frame 1" in doc["device"]


@pytest.mark.slow
def test_grasp_runs_on_the_recorded_capture(captured, tmp_path):
    run = tmp_path / "run"
    r = gflab("grasp", str(captured), "--no-sim", "--out", str(run))
    assert r.returncode == 0, r.stderr
    doc = json.loads((run / "grasp.json").read_text())
    assert doc["mounting"] == "capture" and doc["plan"] is not None
    assert (run / "trajectory.npz").is_file()


def test_frame_out_of_range_is_refused_and_nothing_written(recording, tmp_path):
    out = tmp_path / "cap"
    r = gflab("capture", str(out), "--recording", str(recording), "--frame", str(N_FRAMES))
    assert r.returncode == 1
    assert f"--frame {N_FRAMES} is out of range" in r.stderr and f"has {N_FRAMES} frame set(s)" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists() and not any(tmp_path.iterdir())


def test_depth_on_another_grid_goes_through_rs_align(tmp_path):
    _, color, depth = _sample()
    f = read_recording(write_recording(tmp_path / "half.db3", half_depth=True), frame=0)
    assert f.alignment == "rs.align" and f.depth_raw.shape == depth.shape and np.array_equal(f.color, color)
    # each half-resolution depth pixel covers a 2x2 block of colour pixels: the aligned depth is the nearest
    # upsampling, up to rs.align keeping the nearest surface where footprints overlap
    up = np.repeat(np.repeat(depth[::2, ::2], 2, 0), 2, 1)
    both = (f.depth_raw > 0) & (up > 0)
    assert both.mean() > 0.85 * (depth > 0).mean()
    close = np.abs(f.depth_raw.astype(int) - up.astype(int))[both] <= 10  # within 1 cm
    assert close.mean() > 0.98


def test_no_camera_is_one_line_exit_1_nothing_written(tmp_path):
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense camera is connected")
    out = tmp_path / "cap"
    r = gflab("capture", str(out))
    assert r.returncode == 1
    assert r.stderr.strip() == f"gflab: error: {NO_DEVICE_MESSAGE}"
    assert not out.exists()


def test_bad_T_base_camera_is_refused_and_nothing_written(recording, tmp_path):
    bad = np.eye(4)
    bad[0, 0] = 2.0
    (tmp_path / "bad.json").write_text(json.dumps(bad.tolist()))
    (tmp_path / "cal.json").write_text(json.dumps({"mode": "eye-in-hand", "T_flange_camera": np.eye(4).tolist()}))
    for f, words in (("bad.json", "not a rigid transform"), ("cal.json", "eye-in-hand")):
        out = tmp_path / "cap"
        r = gflab("capture", str(out), "--recording", str(recording), "--T-base-camera", str(tmp_path / f))
        assert r.returncode == 1 and words in r.stderr, r.stderr
        assert not out.exists()


def test_existing_output_needs_overwrite(recording, tmp_path):
    out = tmp_path / "cap"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = gflab("capture", str(out), "--recording", str(recording))
    assert r.returncode == 1 and "--overwrite" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    r = gflab("capture", str(out), "--recording", str(recording), "--frame", "2", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert np.array_equal(cv2.imread(str(out / "depth.png"), cv2.IMREAD_UNCHANGED), frame_depth(_sample()[2], 2))


def test_not_a_recording_is_refused(tmp_path):
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a bag")
    with pytest.raises(GflabError, match="junk.db3"):
        read_recording(junk)
    with pytest.raises(GflabError, match="recording not found"):
        read_recording(tmp_path / "missing.db3")


# ------------------------------------------------------------------------------------------------------------------
# distortion
# ------------------------------------------------------------------------------------------------------------------
K = CameraIntrinsics(160, 120, 140.0, 138.0, 79.3, 61.2)
BC = [0.12, -0.25, 0.0015, -0.001, 0.08]
STRONG = [0.5, -0.2, 0.004, -0.003, 0.05]  # a few pixels at the depth edges of the test image


def _rs_intrinsics(model, coeffs):
    I = _intrinsics(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
    I.model, I.coeffs = model, list(coeffs)
    return I


def _pixels():
    rng = np.random.default_rng(0)
    return np.column_stack([rng.integers(0, K.width, 40), rng.integers(0, K.height, 40)])


def test_zero_coefficients_or_no_model_change_nothing():
    color = np.zeros((K.height, K.width, 3), np.uint8)
    depth = np.ones((K.height, K.width), np.uint16)
    for model, coeffs in (("brown_conrady", [0] * 5), ("inverse_brown_conrady", [0.0] * 5), ("none", BC)):
        c, d = undistort_capture_arrays(color, depth, K, model, coeffs)
        assert c is color and d is depth


def test_a_model_gflab_cannot_undo_is_refused_by_name():
    color = np.zeros((K.height, K.width, 3), np.uint8)
    depth = np.ones((K.height, K.width), np.uint16)
    for model in ("ftheta", "distortion.ftheta", "polynomial9"):
        with pytest.raises(CaptureError, match=f"cap/camera.json: .*{model.split('.')[-1]}"):
            undistort_capture_arrays(color, depth, K, model, BC, where="cap/camera.json")
    with pytest.raises(CaptureError, match="5"):
        undistort_capture_arrays(color, depth, K, "brown_conrady", [0.1, 0.2])


def test_maps_agree_with_opencv_and_librealsense():
    mx, my = distortion_map(K, "brown_conrady", BC)
    Kmat = np.array([[K.fx, 0, K.cx], [0, K.fy, K.cy], [0, 0, 1]])
    cx, cy = cv2.initUndistortRectifyMap(Kmat, np.array(BC), None, Kmat, (K.width, K.height), cv2.CV_32FC1)
    assert max(np.abs(mx - cx).max(), np.abs(my - cy).max()) < 1e-3
    for model, name, coeffs in ((rs.distortion.brown_conrady, "brown_conrady", BC),
                                (rs.distortion.modified_brown_conrady, "modified_brown_conrady", BC),
                                (rs.distortion.inverse_brown_conrady, "inverse_brown_conrady", BC),
                                (rs.distortion.kannala_brandt4, "kannala_brandt4", [-0.02, 0.01, -0.004, 0.001, 0])):
        mx, my = distortion_map(K, name, coeffs)
        I = _rs_intrinsics(model, coeffs)
        for u, v in _pixels():
            x, y = (u - K.cx) / K.fx, (v - K.cy) / K.fy
            pu, pv = rs.rs2_project_point_to_pixel(I, [x, y, 1.0])
            assert abs(pu - mx[v, u]) < 2e-3 and abs(pv - my[v, u]) < 2e-3, name
            if name in ("brown_conrady", "inverse_brown_conrady"):  # librealsense deprojects these two
                xr, yr, _ = rs.rs2_deproject_pixel_to_point(I, [float(mx[v, u]), float(my[v, u])], 1.0)
                assert abs(xr * K.fx + K.cx - u) < 2e-2 and abs(yr * K.fy + K.cy - v) < 2e-2, name


def test_undistort_recovers_a_known_pinhole_image():
    H, W = K.height, K.width
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    color = np.stack([128 + 60 * np.sin(u / 13.0), 128 + 60 * np.cos(v / 11.0), 64 + u / 4.0], -1).astype(np.uint8)
    depth = np.full((H, W), 900, np.uint16)
    depth[30:90, 40:120] = 650
    depth[50:70, 60:80] = 500
    # the distorted picture a Brown-Conrady lens takes of it: each distorted pixel sees the pinhole point
    # cv2.undistortPoints finds for it
    Kmat = np.array([[K.fx, 0, K.cx], [0, K.fy, K.cy], [0, 0, 1]])
    pts = np.stack([u.ravel(), v.ravel()], -1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pts, Kmat, np.array(STRONG), P=Kmat).reshape(H, W, 2).astype(np.float32)
    dist_color = cv2.remap(color, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    dist_depth = cv2.remap(depth, und[..., 0], und[..., 1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT)
    c, d = undistort_capture_arrays(dist_color, dist_depth, K, "brown_conrady", STRONG)
    assert c.dtype == np.uint8 and d.dtype == np.uint16 and d.shape == depth.shape
    inner = (slice(10, H - 10), slice(10, W - 10))
    before = np.abs(dist_color[inner].astype(int) - color[inner]).mean()
    after = np.abs(c[inner].astype(int) - color[inner]).mean()
    assert after < 2.0 and after < before / 3
    assert set(np.unique(d)) <= {0, 500, 650, 900}  # nearest neighbour: no depth between two surfaces
    moved = dist_depth[inner] != depth[inner]  # where the lens put another surface
    assert moved.sum() > 300
    assert (d[inner] == depth[inner]).mean() > 0.99 and (d[inner][moved] == depth[inner][moved]).mean() > 0.9
    _, f = undistort_capture_arrays(dist_color, dist_depth.astype(np.float32) / 1000, K, "brown_conrady", STRONG)
    assert f.dtype == np.float32 and np.array_equal(f, d.astype(np.float32) / 1000)


def test_camera_pose_from_a_calibration(recording, tmp_path):
    from gflab.calibrate import camera_pose_from_arm
    from gflab.robot.spec import robot_spec

    T = np.array(json.loads((SAMPLE / "camera.json").read_text())["T_base_camera"])
    T_flange_camera = np.eye(4)
    T_flange_camera[:3, 3] = [0.05, -0.03, 0.04]
    (tmp_path / "fixed.json").write_text(json.dumps({"mode": "eye-to-hand", "T_base_camera": T.tolist()}))
    wrist = {"mode": "eye-in-hand", "T_flange_camera": T_flange_camera.tolist()}
    (tmp_path / "wrist.json").write_text(json.dumps(wrist))
    (tmp_path / "arm.json").write_text(json.dumps({"q": robot_spec().q_home.tolist()}))
    for cal, pose, expected in (("fixed.json", None, T),
                                ("wrist.json", "arm.json", camera_pose_from_arm(tmp_path / "wrist.json",
                                                                                tmp_path / "arm.json"))):
        out = tmp_path / f"cap_{cal}"
        args = ["--calibration", str(tmp_path / cal)] + (["--arm-pose", str(tmp_path / pose)] if pose else [])
        r = gflab("capture", str(out), "--recording", str(recording), *args)
        assert r.returncode == 0, r.stderr
        # written as given, read back made exactly rigid (the sample's 6-decimal rotation moves by < 1e-6)
        np.testing.assert_allclose(load_capture(out).T_base_camera, expected, atol=1e-6)
    assert not np.allclose(expected, T_flange_camera)  # the arm's pose was applied
    r = gflab("capture", str(tmp_path / "bad"), "--recording", str(recording), "--calibration",
              str(tmp_path / "fixed.json"), "--arm-pose", str(tmp_path / "arm.json"))
    assert r.returncode == 1 and "eye-to-hand" in r.stderr and not (tmp_path / "bad").exists()


# ------------------------------------------------------------------------------------------------------------------
# pairing a recording's frames by time
# ------------------------------------------------------------------------------------------------------------------
def test_frames_pair_by_time_within_half_a_period():
    from gflab.devices.realsense import _pair_frames

    def key(depth: bool, n: int, t: float):
        return (depth, n, t)

    # colour 0 has no depth partner (depth 0 is 20 ms away, more than half of 33.3 ms); colour 1 and 2 pair with
    # depth frames 3 ms and 1 ms off; arrival order and a frame delivered twice do not matter
    times = [(key(False, 2, 66.7), 30), (key(True, 0, 20.0), 30), (key(False, 0, 0.0), 30),
             (key(True, 1, 36.3), 30), (key(False, 1, 33.3), 30), (key(True, 2, 67.7), 30), (key(True, 2, 67.7), 30)]
    assert _pair_frames(times) == [(key(True, 1, 36.3), key(False, 1, 33.3)), (key(True, 2, 67.7), key(False, 2, 66.7))]
    # a 15 fps depth stream serves two 30 fps colour frames: the tolerance is half the longer period (33.3 ms)
    times = [(key(True, 0, 0.0), 15), (key(False, 0, 0.0), 30), (key(False, 1, 33.3), 30)]
    assert [c[1] for _, c in _pair_frames(times)] == [0, 1]
    assert _pair_frames([(key(False, 0, 0.0), 30)]) == []


def test_a_frame_set_is_settled_once_depth_has_passed_it_by_a_period():
    from gflab.devices.realsense import _settled

    pair0 = [((True, 0, 0.0), 30), ((False, 0, 0.0), 30)]
    assert not _settled(pair0, 0)  # a nearer depth frame could still come
    assert not _settled(pair0 + [((True, 1, 30.0), 30)], 0)  # 30 ms later: less than a 33.3 ms period
    assert _settled(pair0 + [((True, 1, 34.0), 30)], 0)
    assert not _settled(pair0 + [((True, 1, 34.0), 30)], 1)  # frame set 1 has no colour frame yet
    assert not _settled([((False, 0, 0.0), 30), ((False, 1, 33.3), 30)], 0)  # no depth at all

