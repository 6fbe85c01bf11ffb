"""Hand-eye calibration against known answers: the board rendered into a camera at poses from the RM65-B's forward
kinematics, in both modes, recovered within 2 mm and 0.2°; one board pose computed by hand; the refusals through the
command line; the printed board's round trip."""

from __future__ import annotations

import json
import math
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from gflab.calibrate import (
    MIN_POSES,
    ArmPose,
    BoardSpec,
    CalibrationError,
    arm_pose_from_doc,
    calibrate_folder,
    calibrate_poses,
    camera_pose_from_arm,
    detect_board,
    load_calibration,
    parse_board,
    render_board,
    rotation_spans_deg,
)
from gflab.geometry import inv_T, look_at, make_T, rot_x, rot_y, rot_z, rotation_angle
from gflab.robot.kinematics import fk, get_robot

GFLAB = str(Path(sys.executable).parent / "gflab")
BOARD = "charuco:7x5:0.03:0.022:DICT_5X5_100"
W, H = 640, 480
K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
FLANGE = get_robot().spec.flange_link
#: Arm configurations the scenes start from: the flange 0.45 m out at 0.4 m height pointing along +x (eye-to-hand),
#: and the home pose, flange pointing down (eye-in-hand).
Q0_E2H = np.array([0.0, -0.44, -1.48, 0.0, 0.35, 0.0])
Q0_E2I = np.asarray(get_robot().spec.q_home, float)
TEX_PX_PER_M = 8000.0  # 240 px per 30 mm square: an exact texture scale
TEX_MARGIN_M = 0.01


# ----------------------------------------------------------------------------------------------------------------
# the synthetic camera
# ----------------------------------------------------------------------------------------------------------------
def render_view(board: BoardSpec, T_camera_board: np.ndarray, rng: np.random.Generator | None = None,
                noise: float = 2.0, background: int = 90) -> np.ndarray:
    """(H, W) uint8 image of the board's printed face (with a white paper margin) seen at ``T_camera_board``.

    The plane is drawn by its homography at 4× the size (pixel centres U = 4u + 1.5) and shrunk with INTER_AREA,
    then grey-level noise of ``noise`` (std) is added.
    """
    tex = render_board(board, TEX_PX_PER_M, TEX_MARGIN_M)
    m = round(TEX_MARGIN_M * TEX_PX_PER_M)
    # texture pixel (i, j) (centre at integers) -> board point ((i + 0.5 - m) / ppm, (j + 0.5 - m) / ppm)
    S = np.array([[1 / TEX_PX_PER_M, 0, (0.5 - m) / TEX_PX_PER_M], [0, 1 / TEX_PX_PER_M, (0.5 - m) / TEX_PX_PER_M],
                  [0, 0, 1]])
    K4 = K.copy()
    K4[:2, :2] *= 4
    K4[:2, 2] = 4 * K[:2, 2] + 1.5
    Hm = K4 @ np.column_stack([T_camera_board[:3, 0], T_camera_board[:3, 1], T_camera_board[:3, 3]]) @ S
    big = cv2.warpPerspective(tex, Hm, (4 * W, 4 * H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=background)
    img = cv2.resize(big, (W, H), interpolation=cv2.INTER_AREA).astype(np.float64)
    if rng is not None and noise > 0:
        img += rng.normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def in_view(board: BoardSpec, T_camera_board: np.ndarray, px: int = 15, max_tilt_deg: float = 55.0) -> bool:
    """The whole paper (board + margin) lies inside the image, in front, with the printed face turned to the
    camera within ``max_tilt_deg``."""
    w, h = board.size_m
    e = TEX_MARGIN_M
    P = np.array([[-e, -e, 0], [w + e, -e, 0], [w + e, h + e, 0], [-e, h + e, 0]])
    Pc = P @ T_camera_board[:3, :3].T + T_camera_board[:3, 3]
    if np.any(Pc[:, 2] < 0.25):
        return False
    uv = (Pc[:, :2] / Pc[:, 2:]) @ K[:2, :2].T + K[:2, 2]
    if np.any(uv < px) or np.any(uv[:, 0] > W - 1 - px) or np.any(uv[:, 1] > H - 1 - px):
        return False
    c = T_camera_board[:3, :3] @ np.array([w / 2, h / 2, 0]) + T_camera_board[:3, 3]
    # the board's z points into the board: away from a camera that sees the printed face
    return float(T_camera_board[:3, 2] @ c / np.linalg.norm(c)) > math.cos(math.radians(max_tilt_deg))


def scene_eye_to_hand(board: BoardSpec, n: int, rng: np.random.Generator):
    """A fixed camera and the board on the flange; random joint sets around :data:`Q0_E2H` that keep the printed
    face in view. Returns (true T_base_camera, true T_flange_board, [(q, T_base_flange, T_camera_board)])."""
    robot = get_robot()
    centre = np.array([*np.array(board.size_m) / 2, 0.0])
    R = rot_x(math.pi) @ rot_z(0.3)  # printed face along +z of the flange (board z = -flange z), turned 0.3 rad
    T_flange_board = make_T(R, np.array([0.004, -0.006, 0.012]) - R @ centre)
    T_base_board0 = fk(Q0_E2H, FLANGE) @ T_flange_board
    c0 = transform(T_base_board0, centre)
    d = -T_base_board0[:3, 2] + np.array([0.0, 0.25, 0.35])
    T_base_camera = look_at(c0 + 0.55 * d / np.linalg.norm(d), c0)
    poses = []
    while len(poses) < n:
        q = Q0_E2H + rng.uniform(-1, 1, 6) * np.array([0.3, 0.25, 0.25, 0.6, 0.5, 1.2])
        if not robot.within_limits(q):
            continue
        T_base_flange = fk(q, FLANGE)
        T_camera_board = inv_T(T_base_camera) @ T_base_flange @ T_flange_board
        if in_view(board, T_camera_board):
            poses.append((q, T_base_flange, T_camera_board))
    return T_base_camera, T_flange_board, poses


def scene_eye_in_hand(board: BoardSpec, n: int, rng: np.random.Generator):
    """A camera on the flange and the board fixed in the base; views 15–45° off the board's normal, 0.35–0.55 m
    away, turned to joint sets by gflab's IK (the truth is then FK of those joints). Returns (true T_flange_camera,
    true T_base_board, [(q, T_base_flange, T_camera_board)])."""
    from gflab.errors import IKError
    from gflab.robot.ik import solve_ik

    robot = get_robot()
    centre = np.array([*np.array(board.size_m) / 2, 0.0])
    T_flange_camera = make_T(rot_z(0.4) @ rot_x(-0.12) @ rot_y(0.08), [0.055, -0.02, 0.035])
    T_camera_board0 = make_T(rot_z(0.25), -rot_z(0.25) @ centre + [0.0, 0.0, 0.45])
    T_base_board = fk(Q0_E2I, FLANGE) @ T_flange_camera @ T_camera_board0
    T_flange_tcp = inv_T(fk(Q0_E2I, FLANGE)) @ fk(Q0_E2I)
    c = transform(T_base_board, centre)
    n_out = -T_base_board[:3, 2]
    e1 = np.cross(n_out, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n_out, e1)
    poses = []
    while len(poses) < n:
        a, phi = math.radians(rng.uniform(15, 45)), rng.uniform(-math.pi, math.pi)
        d = math.cos(a) * n_out + math.sin(a) * (math.cos(phi) * e1 + math.sin(phi) * e2)
        T_base_camera = look_at(c + rng.uniform(0.35, 0.55) * d, c + rng.uniform(-0.03, 0.03, 3), up=[1.0, 0, 0])
        T_base_camera = T_base_camera @ make_T(rot_z(rng.uniform(-0.8, 0.8)))
        try:
            q = solve_ik(T_base_camera @ inv_T(T_flange_camera) @ T_flange_tcp, q_ref=Q0_E2I)
        except IKError:
            continue
        if not robot.within_limits(q):
            continue
        T_base_flange = fk(q, FLANGE)
        T_camera_board = inv_T(T_base_flange @ T_flange_camera) @ T_base_board
        if in_view(board, T_camera_board):
            poses.append((q, T_base_flange, T_camera_board))
    return T_flange_camera, T_base_board, poses


def transform(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return T[:3, :3] @ p + T[:3, 3]


def write_pose(root: Path, name: str, img: np.ndarray, pose: dict) -> Path:
    d = root / name
    d.mkdir(parents=True)
    cv2.imwrite(str(d / "color.png"), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    cam = {"width": W, "height": H, "fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "depth_scale": 1000.0}
    (d / "camera.json").write_text(json.dumps(cam))
    (d / "pose.json").write_text(json.dumps(pose))
    return d


def err_mm_deg(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    return 1000.0 * float(np.linalg.norm(A[:3, 3] - B[:3, 3])), math.degrees(rotation_angle(A[:3, :3], B[:3, :3]))


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([GFLAB, *args], capture_output=True, text=True, timeout=120)


def files_under(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture(scope="module")
def board() -> BoardSpec:
    return parse_board(BOARD)


@pytest.fixture(scope="module")
def e2h(board, tmp_path_factory):
    """12 eye-to-hand pose folders (q only, except 003 with q and T_base_flange) and one (099) without the board."""
    rng = np.random.default_rng(1)
    truth, T_flange_board, poses = scene_eye_to_hand(board, 12, rng)
    root = tmp_path_factory.mktemp("e2h")
    for i, (q, Tf, Tcb) in enumerate(poses):
        doc = {"q": q.tolist(), "T_base_flange": Tf.tolist()} if i == 3 else {"q": q.tolist()}
        write_pose(root, f"{i:03d}", render_view(board, Tcb, rng), doc)
    write_pose(root, "099", np.clip(rng.normal(128, 20, (H, W)), 0, 255).astype(np.uint8), {"q": Q0_E2H.tolist()})
    return root, truth, T_flange_board, poses


@pytest.fixture(scope="module")
def e2i(board, tmp_path_factory):
    """12 eye-in-hand pose folders (q only)."""
    rng = np.random.default_rng(1)
    truth, T_base_board, poses = scene_eye_in_hand(board, 12, rng)
    root = tmp_path_factory.mktemp("e2i")
    for i, (q, Tf, Tcb) in enumerate(poses):
        write_pose(root, f"{i:03d}", render_view(board, Tcb, rng), {"q": q.tolist()})
    return root, truth, T_base_board, poses


# ----------------------------------------------------------------------------------------------------------------
# tests
# ----------------------------------------------------------------------------------------------------------------
def test_board_spec_parsing():
    b = parse_board("charuco:7x5:0.04:0.03:DICT_5X5_100")
    assert (b.cols, b.rows, b.square_m, b.marker_m, b.dictionary) == (7, 5, 0.04, 0.03, "DICT_5X5_100")
    assert b.text == "charuco:7x5:0.04:0.03:DICT_5X5_100" and b.n_corners == 24
    assert np.allclose(b.size_m, (0.28, 0.20))
    # OpenCV's board frame: corner 0 one square right and down of the top-left, ids row by row
    P = b.corner_points()
    assert np.allclose(P[0], [0.04, 0.04, 0]) and np.allclose(P[1], [0.08, 0.04, 0]) and np.allclose(P[6], [0.04, 0.08, 0])
    for bad, what in [("chessboard:7x5:0.04:0.03:DICT_5X5_100", "expected charuco"),
                      ("charuco:7x5:0.03:0.04:DICT_5X5_100", "smaller than the square"),
                      ("charuco:7x5:0.04:0.03:DICT_9X9_100", "unknown OpenCV ArUco dictionary"),
                      ("charuco:15x15:0.02:0.015:DICT_4X4_50", "holds only 50")]:
        with pytest.raises(CalibrationError, match=what):
            parse_board(bad)


def test_board_half_a_metre_ahead_by_hand(board):
    """Board axes aligned with the camera's, its centre 0.5 m straight ahead: a 30 mm square spans 600 · 0.03 / 0.5
    = 36 px; corner 0 at board (0.03, 0.03) is camera (−0.075, −0.045, 0.5) -> pixel (319.5 − 90, 239.5 − 54)."""
    T = make_T(np.eye(3), [-0.105, -0.075, 0.5])
    img = render_view(board, T, np.random.default_rng(0))
    obs = detect_board(img, board, K)
    assert obs.n_corners == 24
    by_id = dict(zip(obs.ids.tolist(), obs.corners_px))
    assert np.allclose(by_id[0], [229.5, 185.5], atol=0.05)
    assert np.allclose(by_id[1], [265.5, 185.5], atol=0.05)    # x right
    assert np.allclose(by_id[6], [229.5, 221.5], atol=0.05)    # y down, ids row by row
    assert np.allclose(by_id[23], [409.5, 293.5], atol=0.05)   # (0.18, 0.12) -> (0.075, 0.045, 0.5)
    mm, deg = err_mm_deg(obs.T_camera_board, T)
    assert mm < 0.3 and deg < 0.05 and obs.rms_px < 0.05


def test_eye_to_hand_recovers_T_base_camera(e2h, board):
    root, truth, T_flange_board, _ = e2h
    cal, samples = calibrate_folder(root, "eye-to-hand", board)
    assert [s.name for s in samples] == [f"{i:03d}" for i in range(12)]
    assert [n for n, _ in cal.skipped] == ["099"] and "corners found" in cal.skipped[0][1]
    assert cal.rotation_spans_deg[1] >= 30.0
    mm, deg = err_mm_deg(cal.T, truth)
    assert mm < 2.0 and deg < 0.2, (mm, deg)
    # the mean board pose on the flange is the true one; residuals are small
    bmm, bdeg = err_mm_deg(cal.T_board, T_flange_board)
    assert bmm < 2.0 and bdeg < 0.2, (bmm, bdeg)
    assert np.median(cal.residual_mm) < 1.0 and np.median(cal.residual_deg) < 0.1
    assert cal.cross_check_mm < 2.0 and cal.cross_check_deg < 0.2
    # a fixed camera: its pose does not depend on the arm, and an arm pose is refused
    assert np.allclose(camera_pose_from_arm(cal, None), cal.T)
    with pytest.raises(CalibrationError, match="eye-to-hand"):
        camera_pose_from_arm(cal, ArmPose(np.eye(4)))


def test_eye_in_hand_through_the_command_line(e2i, board, tmp_path):
    root, truth, T_base_board, poses = e2i
    out = tmp_path / "cal" / "hand.json"
    res = run_cli("calibrate", str(root), "--mode", "eye-in-hand", "--board", BOARD, "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "eye-in-hand (12 poses" in res.stdout and str(out) in res.stdout
    doc = json.loads(out.read_text())
    assert doc["mode"] == "eye-in-hand" and doc["board"] == BOARD and "park" in doc["method"]
    assert doc["poses_used"] == [f"{i:03d}" for i in range(12)] and doc["poses_skipped"] == []
    mm, deg = err_mm_deg(np.array(doc["T_flange_camera"]), truth)
    assert mm < 2.0 and deg < 0.2, (mm, deg)
    r = doc["residuals"]
    assert r["board_pose"] == "T_base_board" and len(r["per_pose"]) == 12
    assert r["median_mm"] <= r["max_mm"] and r["median_mm"] < 1.0 and r["median_deg"] < 0.1
    bmm, bdeg = err_mm_deg(np.array(r["T_base_board"]), T_base_board)
    assert bmm < 2.0 and bdeg < 0.2
    pic = cv2.imread(str(tmp_path / "cal" / "hand_check.png"))
    assert pic is not None and pic.shape == (H, 2 * W, 3)  # the first image and the overview
    # a capture taken at pose 005: T_base_camera = T_base_flange · T_flange_camera
    q5, Tf5, _ = poses[5]
    arm = tmp_path / "arm.json"
    arm.write_text(json.dumps({"q": q5.tolist()}))
    T_base_camera = camera_pose_from_arm(out, arm)
    mm, deg = err_mm_deg(T_base_camera, Tf5 @ truth)
    assert mm < 3.0 and deg < 0.2
    assert np.allclose(camera_pose_from_arm(load_calibration(out), ArmPose(Tf5)), T_base_camera, atol=1e-9)
    with pytest.raises(CalibrationError, match="needs the arm's pose"):
        camera_pose_from_arm(out, None)


def _refused(root: Path, *extra: str) -> subprocess.CompletedProcess:
    before = files_under(root)
    res = run_cli("calibrate", str(root), "--mode", "eye-to-hand", "--board", BOARD, *extra)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert files_under(root) == before  # nothing written
    return res


def test_refuses_three_poses(e2h, tmp_path):
    root = e2h[0]
    for name in ("000", "001", "002"):
        shutil.copytree(root / name, tmp_path / name)
    res = _refused(tmp_path)
    assert "refused: 3 usable poses" in res.stderr and f"at least {MIN_POSES}" in res.stderr


def test_refuses_poses_at_one_orientation(e2h, board, tmp_path):
    """Eight arm poses that only translate the flange (given as T_base_flange): no rotation to calibrate from."""
    _, truth, T_flange_board, _ = e2h
    rng = np.random.default_rng(3)
    T0 = fk(Q0_E2H, FLANGE)
    for i in range(8):
        Tf = T0.copy()
        Tf[:3, 3] += rng.uniform(-0.04, 0.04, 3)
        Tcb = inv_T(truth) @ Tf @ T_flange_board
        assert in_view(board, Tcb)
        write_pose(tmp_path, f"{i:03d}", render_view(board, Tcb, rng), {"T_base_flange": Tf.tolist()})
    res = _refused(tmp_path)
    assert "refused: the arm's orientations span" in res.stderr and "two distinct axes" in res.stderr


def test_refuses_a_corrupted_pose_json(e2h, tmp_path):
    root = e2h[0]
    for i in range(12):
        shutil.copytree(root / f"{i:03d}", tmp_path / f"{i:03d}")
    bad = tmp_path / "004" / "pose.json"
    bad.write_text(bad.read_text()[:25])
    res = _refused(tmp_path, "--out", str(tmp_path / "cal.json"))
    assert str(bad) in res.stderr and "invalid JSON" in res.stderr
    assert not (tmp_path / "cal.json").exists()


def test_pose_json_checks():
    q = np.array([0.1, -0.4, -1.2, 0.2, 0.5, -0.3])
    Tf = fk(q, FLANGE)
    assert np.allclose(arm_pose_from_doc({"q": q.tolist()}, "p").T_base_flange, Tf)
    # both given and agreeing (1 mm off): accepted, FK's pose used
    T1 = Tf.copy()
    T1[0, 3] += 0.001
    assert np.allclose(arm_pose_from_doc({"q": q.tolist(), "T_base_flange": T1.tolist()}, "p").T_base_flange, Tf)
    T5 = Tf.copy()
    T5[:3, :3] = T5[:3, :3] @ rot_z(math.radians(1.0))
    with pytest.raises(CalibrationError, match=r"disagree by 0\.0 mm / 1\.00°"):
        arm_pose_from_doc({"q": q.tolist(), "T_base_flange": T5.tolist()}, "p")
    with pytest.raises(CalibrationError, match="must be in radians"):
        arm_pose_from_doc({"q": np.degrees(q).tolist()}, "p")
    with pytest.raises(CalibrationError, match="list of 6 finite numbers"):
        arm_pose_from_doc({"q": [0.0] * 5}, "p")
    with pytest.raises(CalibrationError, match="not a rigid transform"):
        arm_pose_from_doc({"T_base_flange": np.diag([2.0, 1.0, 1.0, 1.0]).tolist()}, "p")


def test_refuses_large_residuals_and_few_poses_in_the_library(e2h):
    """Exact board poses but arm poses off by ~1 cm: the median residual is above 5 mm."""
    _, truth, _, poses = e2h
    Tf = [p[1] for p in poses]
    Tcb = [p[2] for p in poses]
    exact = calibrate_poses(Tf, Tcb, "eye-to-hand")
    assert err_mm_deg(exact.T, truth)[0] < 1e-6 and max(exact.residual_mm) < 1e-6
    rng = np.random.default_rng(0)
    noisy = [make_T(T[:3, :3], T[:3, 3] + rng.normal(0, 0.01, 3)) for T in Tf]
    with pytest.raises(CalibrationError, match="refused: median residual"):
        calibrate_poses(noisy, Tcb, "eye-to-hand")
    with pytest.raises(CalibrationError, match="refused: 4 usable poses"):
        calibrate_poses(Tf[:4], Tcb[:4], "eye-to-hand")


def test_rotation_spans():
    Rs = [rot_x(math.radians(a)) for a in (-20, 0, 25)] + [rot_y(math.radians(b)) for b in (-10, 5)]
    spans = rotation_spans_deg(Rs)
    assert spans[0] == pytest.approx(45.0, abs=1.5) and spans[1] == pytest.approx(15.0, abs=1.5) and spans[2] < 1.0


def _png_phys(path: Path) -> tuple[int, int, int]:
    data = path.read_bytes()
    i = 8
    while i < len(data):
        n, kind = struct.unpack(">I4s", data[i:i + 8])
        if kind == b"pHYs":
            return struct.unpack(">IIB", data[i + 8:i + 17])
        i += 12 + n
    raise AssertionError("no pHYs chunk")


def test_board_png_round_trip(tmp_path):
    """The written board is detected in the PNG with every corner where the print's scale puts it, and the PNG
    holds the DPI (pHYs in pixels per metre)."""
    spec = "charuco:5x4:0.02:0.015:DICT_4X4_50"
    out = tmp_path / "board.png"
    res = run_cli("calibrate-board", str(out), "--board", spec, "--dpi", "200")
    assert res.returncode == 0, res.stderr
    m = re.search(r"board ([0-9.]+) x ([0-9.]+) mm", res.stdout)
    assert m and "200 dpi" in res.stdout, res.stdout
    assert abs(float(m.group(1)) - 100.0) < 0.15 and abs(float(m.group(2)) - 80.0) < 0.15  # to a pixel (0.13 mm)
    ppm = round(200 / 0.0254)
    assert _png_phys(out) == (ppm, ppm, 1)  # pixels per metre, unit = metre
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    margin = round(0.01 * 200 / 0.0254)  # half a square, 10 mm
    assert img.shape == (round(0.08 * 200 / 0.0254) + 2 * margin, round(0.10 * 200 / 0.0254) + 2 * margin)
    f = 200 / 0.0254
    b = parse_board(spec)
    obs = detect_board(img, b, np.array([[f, 0, margin - 0.5], [0, f, margin - 0.5], [0, 0, 1.0]]))
    assert obs.n_corners == b.n_corners and obs.T_camera_board is not None
    # every corner where the print scale puts it (each square edge is rounded to a whole pixel: within 0.5 px)
    xy = b.corner_points()[obs.ids][:, :2]
    assert np.abs(obs.corners_px - (xy * f + margin - 0.5)).max() < 0.55
    A = np.column_stack([xy, np.ones(len(xy))])
    fit = np.linalg.lstsq(A, obs.corners_px, rcond=None)[0]
    assert fit[0, 0] == pytest.approx(f, rel=1.5e-3) and fit[1, 1] == pytest.approx(f, rel=1.5e-3)


def test_intrinsics_read_the_capture_formats_distortion(tmp_path):
    """camera.json's {"model", "coeffs"} (as `gflab capture` writes it) and a plain OpenCV list both read; a model
    OpenCV's pinhole solver cannot use is refused by name."""
    import json

    from gflab.calibrate import CalibrationError, read_intrinsics

    f = tmp_path / "camera.json"
    base = dict(fx=600, fy=600, cx=320, cy=240, width=640, height=480)
    f.write_text(json.dumps({**base, "distortion": {"model": "brown_conrady", "coeffs": [0.1, -0.2, 0.0, 0.0, 0.3]}}))
    assert read_intrinsics(f).dist.tolist() == [0.1, -0.2, 0.0, 0.0, 0.3]
    f.write_text(json.dumps({**base, "distortion": {"model": "none", "coeffs": [0, 0, 0, 0, 0]}}))
    assert read_intrinsics(f).dist.tolist() == [0.0] * 5
    f.write_text(json.dumps({**base, "distortion": [0.1, 0.0, 0.0, 0.0]}))
    assert read_intrinsics(f).dist.tolist() == [0.1, 0.0, 0.0, 0.0]
    f.write_text(json.dumps({**base, "distortion": {"model": "kannala_brandt4", "coeffs": [0.1, 0, 0, 0, 0]}}))
    with pytest.raises(CalibrationError, match="kannala_brandt4"):
        read_intrinsics(f)
