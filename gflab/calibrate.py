"""ChArUco hand-eye calibration: the camera's pose in the robot base (``T_base_camera``, eye-to-hand) or on the
flange (``T_flange_camera``, eye-in-hand).

Frames
    ``base``: the robot's ``base_link``. ``flange``: the arm's mounting flange, ``RobotSpec.flange_link`` (``link6``
    on the RM65-B; NOT the tcp, so a calibration survives a gripper change). ``camera``: OpenCV (x right, y down,
    z forward). ``board``: OpenCV's ChArUco board frame, origin at the top-left corner of the board's squares as
    printed, x right, y down, z into the board (a view of the printed face has z pointing away from the camera).

A calibration folder holds numbered pose folders ``NNN/``, each a gflab capture folder (``color.png``,
``camera.json``; depth optional) plus ``pose.json``: ``{"q": [6 joint angles, rad]}`` (gflab's forward kinematics
gives ``T_base_flange``), ``{"T_base_flange": 4×4, metres}``, or both (they must agree within
:data:`POSE_AGREE_MM` / :data:`POSE_AGREE_DEG`). Never the controller's Euler-angle tool pose: its tool and work frames
are not gflab's.

The recipe (:func:`calibrate_folder`): for each pose, ChArUco corners (``cv2.aruco.CharucoDetector``,
``matchImagePoints``) and the board's pose in the camera (``cv2.solvePnP``, IPPE then Levenberg-Marquardt);
images with fewer than :data:`MIN_CORNERS` corners are listed and skipped. Then ``cv2.calibrateHandEye`` (Park):

* eye-to-hand (camera fixed, board on the flange): ``T_flange_base_i · T_base_camera · T_camera_board_i`` is the
  constant board-on-flange pose, so the inverted arm poses go in as OpenCV's ``gripper2base`` and the result is
  ``T_base_camera``;
* eye-in-hand (camera on the wrist): ``T_base_flange_i · T_flange_camera · T_camera_board_i`` is the constant board
  pose in the base; the arm poses go in as they are and the result is ``T_flange_camera``.

``cv2.calibrateRobotWorldHandEye`` (Shah) solves the same poses as a cross-check (its difference is reported).
Residuals: the board's pose on the flange (eye-to-hand) or in the base (eye-in-hand) is computed per pose through
the result, averaged (translation mean, chordal rotation mean), and each pose's deviation from the mean is reported
in mm and degrees with its median and maximum.

Refusals (:class:`CalibrationError`): fewer than :data:`MIN_POSES` usable poses; arm rotations that span less
than :data:`MIN_SPAN_DEG` about two distinct axes; a median residual above :data:`MAX_MEDIAN_MM` or
:data:`MAX_MEDIAN_DEG`. A refused calibration writes nothing.

Only numpy is imported at module level (OpenCV, scipy and Pinocchio inside the functions).
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Sequence

import numpy as np

from gflab.capture import check_rigid, read_image
from gflab.errors import GflabError
from gflab.geometry import inv_T, rotation_angle

Mode = Literal["eye-to-hand", "eye-in-hand"]
MODES: tuple[str, ...] = ("eye-to-hand", "eye-in-hand")

MIN_CORNERS = 6
"""Images with fewer ChArUco corners than this are skipped."""
MIN_POSES = 5
"""Fewer usable poses than this: refused."""
MIN_SPAN_DEG = 30.0
"""The arm's orientations must span at least this about two distinct axes."""
MAX_MEDIAN_MM = 5.0
MAX_MEDIAN_DEG = 1.0
"""A median residual above either: refused."""
POSE_AGREE_MM = 2.0
POSE_AGREE_DEG = 0.5
"""``q`` and ``T_base_flange`` in one pose.json must agree this well."""

POSE_FILE = "pose.json"
COLOR_FILE = "color.png"
CAMERA_FILE = "camera.json"
METHOD = "park"
CROSS_CHECK_METHOD = "shah"

__all__ = [
    "CalibrationError", "BoardSpec", "parse_board", "render_board", "write_board_png", "BoardPrint",
    "Intrinsics", "read_intrinsics", "BoardObservation", "detect_board", "ArmPose", "arm_pose_from_doc",
    "read_arm_pose", "PoseSample", "load_pose_folders", "solve_hand_eye", "rotation_spans_deg", "mean_pose",
    "Calibration", "calibrate_poses", "calibrate_folder", "write_calibration", "check_picture", "load_calibration",
    "camera_pose_from_arm", "MODES", "MIN_CORNERS", "MIN_POSES", "MIN_SPAN_DEG", "MAX_MEDIAN_MM", "MAX_MEDIAN_DEG",
]


class CalibrationError(GflabError):
    """A calibration input is malformed, or the calibration is refused (too few poses, too little rotation,
    residuals too large)."""


# ----------------------------------------------------------------------------------------------------------------
# the board
# ----------------------------------------------------------------------------------------------------------------
_SPEC_RE = re.compile(r"^charuco:(\d+)x(\d+):([0-9.eE+-]+):([0-9.eE+-]+):(DICT_\w+)$")


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: ``cols × rows`` squares of ``square_m`` with ArUco markers of ``marker_m`` (metres) from the
    OpenCV dictionary ``dictionary`` (e.g. ``"DICT_5X5_100"``); ``legacy_pattern`` for boards made with OpenCV < 4.6
    (they differ only when ``rows`` is even)."""

    cols: int
    rows: int
    square_m: float
    marker_m: float
    dictionary: str
    legacy_pattern: bool = False

    @property
    def text(self) -> str:
        """The ``charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT`` spelling."""
        return f"charuco:{self.cols}x{self.rows}:{self.square_m:g}:{self.marker_m:g}:{self.dictionary}"

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the squares' area, metres."""
        return self.cols * self.square_m, self.rows * self.square_m

    @property
    def n_corners(self) -> int:
        """Number of inner (ChArUco) corners."""
        return (self.cols - 1) * (self.rows - 1)

    def cv_board(self) -> Any:
        """The ``cv2.aruco.CharucoBoard``."""
        import cv2

        board = cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_m, self.marker_m,
                                       cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)))
        board.setLegacyPattern(bool(self.legacy_pattern))
        return board

    def corner_points(self) -> np.ndarray:
        """(N, 3) inner-corner positions in the board frame (metres), in ChArUco id order."""
        return np.asarray(self.cv_board().getChessboardCorners(), np.float64).reshape(-1, 3)


def parse_board(spec: str, legacy_pattern: bool = False) -> BoardSpec:
    """Parse ``charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT`` (COLS × ROWS squares, metres, an OpenCV dictionary name).

    Raises:
        CalibrationError: naming the spec and the problem (syntax, sizes, unknown dictionary, too few markers).
    """
    import cv2

    m = _SPEC_RE.match(spec.strip())
    if m is None:
        raise CalibrationError(f"board {spec!r}: expected charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT, "
                               "e.g. charuco:7x5:0.04:0.03:DICT_5X5_100")
    cols, rows = int(m.group(1)), int(m.group(2))
    try:
        square, marker = float(m.group(3)), float(m.group(4))
    except ValueError:
        raise CalibrationError(f"board {spec!r}: square and marker sizes must be numbers (metres)") from None
    name = m.group(5)
    if cols < 3 or rows < 3:
        raise CalibrationError(f"board {spec!r}: needs at least 3×3 squares, got {cols}×{rows}")
    if not (0 < square <= 1.0) or not math.isfinite(square):
        raise CalibrationError(f"board {spec!r}: square size {square} m must lie in (0, 1] m")
    if not (0 < marker < square):
        raise CalibrationError(f"board {spec!r}: the marker ({marker} m) must be smaller than the square ({square} m)")
    if not hasattr(cv2.aruco, name):
        raise CalibrationError(f"board {spec!r}: unknown OpenCV ArUco dictionary {name!r} "
                               "(e.g. DICT_4X4_50, DICT_5X5_100, DICT_6X6_250)")
    try:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    except cv2.error:
        raise CalibrationError(f"board {spec!r}: {name!r} is not a predefined ArUco dictionary") from None
    n_markers = (cols * rows) // 2
    n_dict = int(dictionary.bytesList.shape[0])
    if n_markers > n_dict:
        raise CalibrationError(f"board {spec!r}: {cols}×{rows} squares need {n_markers} markers but {name} holds "
                               f"only {n_dict}")
    return BoardSpec(cols, rows, square, marker, name, bool(legacy_pattern))


@dataclass(frozen=True)
class BoardPrint:
    """A board image written to scale: ``path``, pixel size (w, h), DPI, and the printed page and board sizes (mm)."""

    path: Path
    size_px: tuple[int, int]
    dpi: float
    page_mm: tuple[float, float]
    board_mm: tuple[float, float]
    square_mm: float
    margin_mm: float


def render_board(board: BoardSpec, px_per_m: float, margin_m: float = 0.0) -> np.ndarray:
    """The board's printed face as an (H, W) uint8 image at ``px_per_m`` pixels per metre, with a white margin.

    The squares' area is ``round(cols · square_m · px_per_m)`` × ``round(rows · square_m · px_per_m)`` pixels
    (OpenCV's ``generateImage`` rounds each square edge to the nearest pixel, so the overall scale is exact to a
    pixel), starting at pixel ``(margin_px, margin_px)`` with ``margin_px = round(margin_m · px_per_m)``. A board
    point (x, y) in metres lies at pixel ``x · px_per_m + margin_px − 0.5`` (pixel centres at integers) when
    ``square_m · px_per_m`` is a whole number.
    """
    w = int(round(board.cols * board.square_m * px_per_m))
    h = int(round(board.rows * board.square_m * px_per_m))
    if min(w / board.cols, h / board.rows) < 8:
        raise CalibrationError(f"board {board.text}: {w / board.cols:.1f} px per square at {px_per_m:.0f} px/m is "
                               "too coarse (at least 8)")
    margin_px = int(round(margin_m * px_per_m))
    img = board.cv_board().generateImage((w, h), marginSize=0, borderBits=1)
    if img.shape != (h, w):
        raise CalibrationError(f"board {board.text}: OpenCV drew {img.shape[::-1]} px instead of {(w, h)}")
    if margin_px:
        img = np.pad(img, margin_px, constant_values=255)
    return img


def write_board_png(path: str | os.PathLike[str], board: BoardSpec, dpi: float = 300.0,
                    margin_m: float | None = None) -> BoardPrint:
    """Write the board to scale as a grey PNG at ``dpi`` (stored in the PNG's pHYs chunk), atomically.

    Args:
        path: output PNG.
        board: the board.
        dpi: print resolution, dots per inch.
        margin_m: white margin around the squares (default: half a square, at least 5 mm), metres.

    Returns:
        :class:`BoardPrint` with the printed sizes (mm) implied by the pixel size and the DPI.
    """
    from PIL import Image

    from gflab.fileio import atomic_path

    if not (50 <= dpi <= 2400):
        raise CalibrationError(f"{path}: --dpi {dpi:g} must lie in 50..2400")
    px_per_m = dpi / 0.0254
    if margin_m is None:
        margin_m = max(0.5 * board.square_m, 0.005)
    img = render_board(board, px_per_m, margin_m)
    margin_px = int(round(margin_m * px_per_m))
    w_px, h_px = img.shape[1] - 2 * margin_px, img.shape[0] - 2 * margin_px
    mm = 25.4 / dpi
    path = Path(path)
    with atomic_path(path) as tmp:
        Image.fromarray(img, mode="L").save(tmp, format="PNG", dpi=(dpi, dpi))
    return BoardPrint(path, (img.shape[1], img.shape[0]), float(dpi), (img.shape[1] * mm, img.shape[0] * mm),
                      (w_px * mm, h_px * mm), w_px * mm / board.cols, margin_px * mm)


# ----------------------------------------------------------------------------------------------------------------
# images and intrinsics
# ----------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: ``K`` 3×3 (pixels), ``dist`` OpenCV distortion coefficients (zeros if none), image size."""

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CalibrationError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CalibrationError(f"{path}: cannot read the file ({e})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{path}: invalid JSON ({e})") from None


def _finite(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(float(v))


def read_intrinsics(path: str | os.PathLike[str]) -> Intrinsics:
    """Read ``fx, fy, cx, cy, width, height`` and the optional ``"distortion"`` from a capture's ``camera.json``: the
    capture format's ``{"model", "coeffs"}`` (``none`` or ``brown_conrady``, which is OpenCV's k1 k2 p1 p2 k3; other
    models are refused here: undistort the images first) or a plain list in OpenCV order; ``depth_scale`` is not
    needed here."""
    path = Path(path)
    cam = _read_json(path)
    if not isinstance(cam, dict):
        raise CalibrationError(f"{path}: must hold a JSON object, got {type(cam).__name__}")
    vals: dict[str, float] = {}
    for k in ("fx", "fy", "cx", "cy", "width", "height"):
        if k not in cam:
            raise CalibrationError(f"{path}: missing key {k!r}")
        if not _finite(cam[k]):
            raise CalibrationError(f"{path}: {k!r} must be a finite number, got {cam[k]!r}")
        vals[k] = float(cam[k])
    for k in ("width", "height"):
        if vals[k] != int(vals[k]) or vals[k] <= 0:
            raise CalibrationError(f"{path}: {k!r} must be a positive integer, got {cam[k]!r}")
    if vals["fx"] <= 0 or vals["fy"] <= 0:
        raise CalibrationError(f"{path}: focal lengths must be positive, got fx={cam['fx']!r}, fy={cam['fy']!r}")
    dist = np.zeros(5)
    if cam.get("distortion") is not None:
        dist = _opencv_distortion(cam["distortion"], path)
    K = np.array([[vals["fx"], 0.0, vals["cx"]], [0.0, vals["fy"], vals["cy"]], [0.0, 0.0, 1.0]])
    return Intrinsics(K, dist, int(vals["width"]), int(vals["height"]))


def _opencv_distortion(d: Any, path: Path) -> np.ndarray:
    """OpenCV distortion coefficients of a ``camera.json`` ``"distortion"`` entry (see :func:`read_intrinsics`)."""
    if isinstance(d, dict):
        model, coeffs = d.get("model"), d.get("coeffs")
        if model in ("none", "brown_conrady") and isinstance(coeffs, list) and len(coeffs) == 5 and all(
                _finite(x) for x in coeffs):
            return np.zeros(5) if model == "none" else np.asarray(coeffs, np.float64)
        raise CalibrationError(f"{path}: 'distortion' model {model!r} with coeffs {coeffs!r}: calibration reads "
                               "'none' or 'brown_conrady' with 5 coefficients (undistort other models first)")
    if not isinstance(d, list) or len(d) not in (4, 5, 8, 12, 14) or not all(_finite(x) for x in d):
        raise CalibrationError(f"{path}: 'distortion' must be {{\"model\", \"coeffs\"}} or a list of 4, 5, 8, 12 or "
                               "14 numbers (OpenCV order)")
    return np.asarray(d, np.float64)


def _read_gray(path: Path) -> np.ndarray:
    import cv2

    img = read_image(path, CalibrationError, "image")
    if img.dtype != np.uint8:
        raise CalibrationError(f"{path}: colour must be 8-bit, got {img.dtype}")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return img


# ----------------------------------------------------------------------------------------------------------------
# detection and the board's pose in the camera
# ----------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BoardObservation:
    """The board seen in one image.

    Attributes:
        T_camera_board: 4×4 board pose in the camera (metres), or None when too few corners were found.
        ids: (N,) ChArUco corner ids found.
        corners_px: (N, 2) their pixel positions (x right, y down, pixel centres at integers).
        rms_px: reprojection RMS of the solved pose, pixels (nan without a pose).
    """

    T_camera_board: np.ndarray | None
    ids: np.ndarray
    corners_px: np.ndarray
    rms_px: float

    @property
    def n_corners(self) -> int:
        """Number of corners found."""
        return int(self.ids.shape[0])


def detect_board(gray: np.ndarray, board: BoardSpec, K: np.ndarray, dist: np.ndarray | None = None,
                 min_corners: int = MIN_CORNERS) -> BoardObservation:
    """Find the board's ChArUco corners in an (H, W) uint8 image and solve its pose in the camera.

    Corners: ``cv2.aruco.CharucoDetector.detectBoard``; 3-D/2-D pairs: ``board.matchImagePoints``; pose:
    ``cv2.solvePnP`` with IPPE (planar) refined by ``cv2.solvePnPRefineLM``. With fewer than ``min_corners`` corners,
    or corners all on one line, the observation has no pose.
    """
    import cv2

    if gray.ndim == 3:
        gray = cv2.cvtColor(gray, cv2.COLOR_RGB2GRAY)
    dist = np.zeros(5) if dist is None else np.asarray(dist, np.float64)
    cvb = board.cv_board()
    detector = cv2.aruco.CharucoDetector(cvb)
    ch_corners, ch_ids, _, _ = detector.detectBoard(gray)
    none = BoardObservation(None, np.zeros(0, int), np.zeros((0, 2)), float("nan"))
    if ch_ids is None or len(ch_ids) == 0:
        return none
    ids = ch_ids.reshape(-1).astype(int)
    px = ch_corners.reshape(-1, 2).astype(np.float64)
    if len(ids) < min_corners or cvb.checkCharucoCornersCollinear(ch_ids):
        return BoardObservation(None, ids, px, float("nan"))
    obj, img = cvb.matchImagePoints(ch_corners, ch_ids)
    obj = obj.reshape(-1, 3).astype(np.float64)
    img = img.reshape(-1, 2).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return BoardObservation(None, ids, px, float("nan"))
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.reshape(3)
    return BoardObservation(T, ids, px, rms)


# ----------------------------------------------------------------------------------------------------------------
# arm poses
# ----------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ArmPose:
    """The arm's pose at one image: ``T_base_flange`` (4×4, metres; flange = ``RobotSpec.flange_link``) and the
    joint angles ``q`` (6,) rad when the file gave them."""

    T_base_flange: np.ndarray
    q: np.ndarray | None = None


def _rigid(T: Any, where: str, key: str) -> np.ndarray:
    """``T`` as a rigid 4×4 (:func:`gflab.capture.check_rigid`, the one rigidity check) with a translation under
    10 m (metres expected)."""
    A = check_rigid(T, where, key, CalibrationError)
    if np.abs(A[:3, 3]).max() > 10.0:
        raise CalibrationError(f"{where}: {key}'s translation {A[:3, 3].tolist()} is over 10 m (metres expected)")
    return A


def arm_pose_from_doc(doc: Any, where: str) -> ArmPose:
    """An :class:`ArmPose` from a parsed ``pose.json`` document (``where`` names it in errors).

    ``q``: six finite joint angles in rad within the robot's limits; ``T_base_flange``: a rigid 4×4 in metres.
    With both, FK of ``q`` (flange frame) must agree within 2 mm and 0.5°, and FK's pose is used.
    """
    from gflab.robot.kinematics import get_robot

    if not isinstance(doc, dict):
        raise CalibrationError(f"{where}: must hold a JSON object with 'q' and/or 'T_base_flange'")
    if "q" not in doc and "T_base_flange" not in doc:
        raise CalibrationError(f"{where}: needs 'q' (six joint angles, rad) or 'T_base_flange' (4×4, metres)")
    T_given = _rigid(doc["T_base_flange"], where, "T_base_flange") if doc.get("T_base_flange") is not None else None
    if doc.get("q") is None:
        if T_given is None:
            raise CalibrationError(f"{where}: 'q' and 'T_base_flange' are both null")
        return ArmPose(T_given, None)
    robot = get_robot()
    q_raw = doc["q"]
    n = robot.spec.dof
    if not isinstance(q_raw, list) or len(q_raw) != n or not all(_finite(v) for v in q_raw):
        raise CalibrationError(f"{where}: 'q' must be a list of {n} finite numbers (joint angles, rad)")
    q = np.asarray(q_raw, np.float64)
    for i, name in enumerate(robot.spec.arm_joints):
        lo, hi = robot.q_lower[i], robot.q_upper[i]
        if not (lo - 1e-6 <= q[i] <= hi + 1e-6):
            raise CalibrationError(f"{where}: q[{i}] = {q[i]:g} lies outside {name}'s limits [{lo:g}, {hi:g}] rad "
                                   "(q must be in radians, as read from the controller)")
    T_fk = robot.fk(q, robot.spec.flange_link)
    if T_given is not None:
        d_mm = 1000.0 * float(np.linalg.norm(T_fk[:3, 3] - T_given[:3, 3]))
        d_deg = math.degrees(rotation_angle(T_fk[:3, :3], T_given[:3, :3]))
        if d_mm > POSE_AGREE_MM or d_deg > POSE_AGREE_DEG:
            raise CalibrationError(f"{where}: 'q' and 'T_base_flange' disagree by {d_mm:.1f} mm / {d_deg:.2f}° "
                                   f"(limits {POSE_AGREE_MM:g} mm / {POSE_AGREE_DEG:g}°; gflab's FK of q to "
                                   f"{robot.spec.flange_link}); give one of them or fix the other")
    return ArmPose(T_fk, q)


def read_arm_pose(path: str | os.PathLike[str]) -> ArmPose:
    """Read an arm-pose JSON file: ``{"q": [6 rad]}``, ``{"T_base_flange": 4×4}`` or both (see
    :func:`arm_pose_from_doc`)."""
    path = Path(path)
    return arm_pose_from_doc(_read_json(path), str(path))


# ----------------------------------------------------------------------------------------------------------------
# pose folders
# ----------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PoseSample:
    """One pose folder: its ``name`` (``NNN``), ``path``, the arm pose, the intrinsics and the board observation."""

    name: str
    path: Path
    arm: ArmPose
    intrinsics: Intrinsics
    board: BoardObservation


def load_pose_folders(root: str | os.PathLike[str], board: BoardSpec
                      ) -> tuple[list[PoseSample], list[tuple[str, str]]]:
    """Read every numbered pose folder ``root/NNN/`` and detect the board in it.

    Returns:
        (usable samples in folder order, skipped ``(name, reason)`` pairs: too few corners found).

    Raises:
        CalibrationError: a missing root, no pose folder, a missing or malformed ``color.png``, ``camera.json``
            or ``pose.json`` (the file and the problem named).
    """
    root = Path(root)
    if not root.is_dir():
        raise CalibrationError(f"{root}: calibration folder does not exist" if not root.exists()
                               else f"{root}: must be a folder of numbered pose folders (NNN/)")
    dirs = sorted((p for p in root.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: (int(p.name), p.name))
    if not dirs:
        raise CalibrationError(f"{root}: no numbered pose folders (NNN/ holding {COLOR_FILE}, {CAMERA_FILE}, "
                               f"{POSE_FILE})")
    used: list[PoseSample] = []
    skipped: list[tuple[str, str]] = []
    for d in dirs:
        for name in (COLOR_FILE, CAMERA_FILE, POSE_FILE):
            if not (d / name).is_file():
                raise CalibrationError(f"{d / name}: file is missing (a pose folder needs {COLOR_FILE}, "
                                       f"{CAMERA_FILE}, {POSE_FILE})")
        arm = read_arm_pose(d / POSE_FILE)
        intr = read_intrinsics(d / CAMERA_FILE)
        gray = _read_gray(d / COLOR_FILE)
        if gray.shape != (intr.height, intr.width):
            raise CalibrationError(f"{d / CAMERA_FILE}: width×height {intr.width}×{intr.height} disagrees with "
                                   f"{COLOR_FILE} ({gray.shape[1]}×{gray.shape[0]})")
        obs = detect_board(gray, board, intr.K, intr.dist)
        if obs.T_camera_board is None:
            skipped.append((d.name, f"{obs.n_corners} ChArUco corners found (at least {MIN_CORNERS} needed, "
                                    "not all on one line)"))
            continue
        used.append(PoseSample(d.name, d, arm, intr, obs))
    return used, skipped


# ----------------------------------------------------------------------------------------------------------------
# hand-eye
# ----------------------------------------------------------------------------------------------------------------
def _split(Ts: Sequence[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    return [np.asarray(T[:3, :3], np.float64) for T in Ts], [np.asarray(T[:3, 3:4], np.float64) for T in Ts]


def _join(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t).reshape(3)
    return T


def solve_hand_eye(T_base_flange: Sequence[np.ndarray], T_camera_board: Sequence[np.ndarray], mode: str,
                   method: str = METHOD) -> np.ndarray:
    """``cv2.calibrateHandEye``: ``T_base_camera`` (eye-to-hand) or ``T_flange_camera`` (eye-in-hand), 4×4 metres.

    Args:
        T_base_flange: per pose, the flange in the base (4×4).
        T_camera_board: per pose, the board in the camera (4×4).
        mode: ``"eye-to-hand"`` (the arm poses are inverted before the call) or ``"eye-in-hand"``.
        method: an OpenCV hand-eye method name (park, tsai, horaud, andreff, daniilidis).
    """
    import cv2

    flag = getattr(cv2, f"CALIB_HAND_EYE_{method.upper()}")
    arm = [inv_T(T) for T in T_base_flange] if mode == "eye-to-hand" else list(T_base_flange)
    Ra, ta = _split(arm)
    Rb, tb = _split(T_camera_board)
    R, t = cv2.calibrateHandEye(Ra, ta, Rb, tb, method=flag)
    return _join(R, t)


def _robot_world_cross_check(T_base_flange: Sequence[np.ndarray], T_camera_board: Sequence[np.ndarray],
                             mode: str) -> np.ndarray:
    """``cv2.calibrateRobotWorldHandEye`` (Shah) on the same poses: the same transform as :func:`solve_hand_eye`.

    OpenCV solves ``A_i X = Z B_i`` with A = T_camera_board. Eye-in-hand: B = T_flange_base, Z = T_camera_flange;
    eye-to-hand: B = T_base_flange, Z = T_camera_base.
    """
    import cv2

    Ra, ta = _split(T_camera_board)
    B = list(T_base_flange) if mode == "eye-to-hand" else [inv_T(T) for T in T_base_flange]
    Rb, tb = _split(B)
    _, _, Rz, tz = cv2.calibrateRobotWorldHandEye(Ra, ta, Rb, tb, method=cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH)
    return inv_T(_join(Rz, tz))


def mean_pose(Ts: Sequence[np.ndarray]) -> np.ndarray:
    """Mean of rigid transforms: mean translation, chordal L2 mean rotation (the sum of rotations projected on
    SO(3) by SVD)."""
    Ts = np.asarray(Ts, np.float64)
    U, _, Vt = np.linalg.svd(Ts[:, :3, :3].sum(axis=0))
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return _join(R, Ts[:, :3, 3].mean(axis=0))


def rotation_spans_deg(rotations: Sequence[np.ndarray]) -> np.ndarray:
    """How far a set of orientations spreads about its principal axes, degrees, largest first (3,).

    Each rotation's vector ``log(R̄ᵀ R_i)`` (relative to the chordal mean R̄) is projected on the principal axes of
    those vectors; a span is max − min of the projections. Two spans ≥ 30° means rotations about two distinct axes.
    ``rotations``: (N, 3, 3).
    """
    from scipy.spatial.transform import Rotation

    Rs = np.asarray(rotations, np.float64)
    Rm = mean_pose([_join(R, np.zeros(3)) for R in Rs])[:3, :3]
    w = Rotation.from_matrix(np.einsum("ji,njk->nik", Rm, Rs)).as_rotvec()
    wc = w - w.mean(axis=0)
    _, _, Vt = np.linalg.svd(wc, full_matrices=True)
    proj = w @ Vt.T
    return np.sort(np.degrees(proj.max(axis=0) - proj.min(axis=0)))[::-1].copy()


@dataclass
class Calibration:
    """A hand-eye calibration (see the module docstring for frames).

    Attributes:
        mode: ``"eye-to-hand"`` or ``"eye-in-hand"``.
        T: ``T_base_camera`` (eye-to-hand) or ``T_flange_camera`` (eye-in-hand), 4×4 metres.
        method: the OpenCV hand-eye method.
        board: the board spec text; ``legacy_pattern`` with it.
        flange_frame: the robot link the arm poses refer to.
        poses: names of the poses used; ``skipped``: (name, reason) of those left out.
        T_board: mean board pose on the flange (``T_flange_board``, eye-to-hand) or in the base (``T_base_board``).
        residual_mm, residual_deg: per used pose, its board pose's deviation from ``T_board``.
        rotation_spans_deg: spans of the arm's orientations about their principal axes (3,).
        cross_check_mm, cross_check_deg: difference from ``calibrateRobotWorldHandEye`` (Shah).
        corners, rms_px: per used pose, corners found and the board pose's reprojection RMS.
        path: the file it was read from or written to.
    """

    mode: str
    T: np.ndarray
    method: str = METHOD
    board: str = ""
    legacy_pattern: bool = False
    flange_frame: str = "link6"
    poses: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    T_board: np.ndarray | None = None
    residual_mm: list[float] = field(default_factory=list)
    residual_deg: list[float] = field(default_factory=list)
    rotation_spans_deg: list[float] = field(default_factory=list)
    cross_check_mm: float = float("nan")
    cross_check_deg: float = float("nan")
    corners: list[int] = field(default_factory=list)
    rms_px: list[float] = field(default_factory=list)
    path: Path | None = None

    @property
    def key(self) -> str:
        """``"T_base_camera"`` or ``"T_flange_camera"``: the name of :attr:`T`."""
        return "T_base_camera" if self.mode == "eye-to-hand" else "T_flange_camera"

    @property
    def board_key(self) -> str:
        """``"T_flange_board"`` or ``"T_base_board"``: the name of :attr:`T_board`."""
        return "T_flange_board" if self.mode == "eye-to-hand" else "T_base_board"

    def board_poses(self, T_base_flange: Sequence[np.ndarray], T_camera_board: Sequence[np.ndarray]
                    ) -> list[np.ndarray]:
        """Per pose, the board on the flange (eye-to-hand) or in the base (eye-in-hand) through :attr:`T`."""
        if self.mode == "eye-to-hand":
            return [inv_T(Tf) @ self.T @ Tc for Tf, Tc in zip(T_base_flange, T_camera_board)]
        return [Tf @ self.T @ Tc for Tf, Tc in zip(T_base_flange, T_camera_board)]

    def to_json(self) -> dict[str, Any]:
        """The ``calibration.json`` document."""
        mm, deg = np.asarray(self.residual_mm), np.asarray(self.residual_deg)
        return {
            "mode": self.mode,
            self.key: np.round(self.T, 9).tolist(),
            "method": f"cv2.calibrateHandEye ({self.method})",
            "board": self.board,
            "legacy_pattern": self.legacy_pattern,
            "frames": {"base": "robot base_link", "flange": self.flange_frame,
                       "camera": "OpenCV (x right, y down, z forward)",
                       "board": "OpenCV ChArUco (origin top-left of the squares, x right, y down, z into the board)"},
            "poses_used": list(self.poses),
            "poses_skipped": [{"pose": n, "reason": r} for n, r in self.skipped],
            "rotation_spans_deg": [round(float(v), 3) for v in self.rotation_spans_deg],
            "residuals": {
                "board_pose": self.board_key,
                self.board_key: None if self.T_board is None else np.round(self.T_board, 9).tolist(),
                "per_pose": [{"pose": n, "translation_mm": round(float(a), 4), "rotation_deg": round(float(b), 5),
                              "corners": int(c), "reprojection_rms_px": round(float(r), 4)}
                             for n, a, b, c, r in zip(self.poses, mm, deg, self.corners, self.rms_px)],
                "median_mm": round(float(np.median(mm)), 4) if mm.size else None,
                "max_mm": round(float(mm.max()), 4) if mm.size else None,
                "median_deg": round(float(np.median(deg)), 5) if deg.size else None,
                "max_deg": round(float(deg.max()), 5) if deg.size else None,
            },
            "cross_check": {"method": f"cv2.calibrateRobotWorldHandEye ({CROSS_CHECK_METHOD})",
                            "translation_mm": round(float(self.cross_check_mm), 4),
                            "rotation_deg": round(float(self.cross_check_deg), 5)},
        }


def calibrate_poses(T_base_flange: Sequence[np.ndarray], T_camera_board: Sequence[np.ndarray], mode: str,
                    names: Sequence[str] | None = None, where: str = "calibration") -> Calibration:
    """Hand-eye calibration of matched arm and board poses, with the refusals.

    Args:
        T_base_flange: (N) 4×4 flange poses in the base.
        T_camera_board: (N) 4×4 board poses in the camera.
        mode: ``"eye-to-hand"`` or ``"eye-in-hand"``.
        names: pose names for messages (default ``0..N-1``).
        where: what to name in error messages (the calibration folder).

    Raises:
        CalibrationError: fewer than :data:`MIN_POSES` poses, rotation spans below :data:`MIN_SPAN_DEG` about two
            axes, or a median residual above :data:`MAX_MEDIAN_MM` / :data:`MAX_MEDIAN_DEG`.
    """
    if mode not in MODES:
        raise CalibrationError(f"{where}: mode must be one of {', '.join(MODES)}, got {mode!r}")
    n = len(T_base_flange)
    if len(T_camera_board) != n:
        raise CalibrationError(f"{where}: {n} arm poses but {len(T_camera_board)} board poses")
    names = [str(i) for i in range(n)] if names is None else list(names)
    if n < MIN_POSES:
        raise CalibrationError(f"{where}: refused: {n} usable pose{'s' * (n != 1)}, at least {MIN_POSES} needed")
    spans = rotation_spans_deg([T[:3, :3] for T in T_base_flange])
    if spans[1] < MIN_SPAN_DEG:
        raise CalibrationError(f"{where}: refused: the arm's orientations span {spans[0]:.1f}° and {spans[1]:.1f}° "
                               f"about their two main axes; at least {MIN_SPAN_DEG:g}° about two distinct axes "
                               "needed (tilt the board or camera about two axes between poses)")
    T = solve_hand_eye(T_base_flange, T_camera_board, mode)
    cal = Calibration(mode=mode, T=T, poses=names, rotation_spans_deg=[float(s) for s in spans])
    boards = cal.board_poses(T_base_flange, T_camera_board)
    cal.T_board = mean_pose(boards)
    cal.residual_mm = [1000.0 * float(np.linalg.norm(B[:3, 3] - cal.T_board[:3, 3])) for B in boards]
    cal.residual_deg = [math.degrees(rotation_angle(B[:3, :3], cal.T_board[:3, :3])) for B in boards]
    med_mm, med_deg = float(np.median(cal.residual_mm)), float(np.median(cal.residual_deg))
    if med_mm > MAX_MEDIAN_MM or med_deg > MAX_MEDIAN_DEG:
        worst = int(np.argmax(np.asarray(cal.residual_mm) / MAX_MEDIAN_MM + np.asarray(cal.residual_deg)
                              / MAX_MEDIAN_DEG))
        raise CalibrationError(f"{where}: refused: median residual {med_mm:.1f} mm / {med_deg:.2f}° (limits "
                               f"{MAX_MEDIAN_MM:g} mm / {MAX_MEDIAN_DEG:g}°; worst pose {names[worst]}: "
                               f"{cal.residual_mm[worst]:.1f} mm / {cal.residual_deg[worst]:.2f}°); check the mode, "
                               "the board spec and that each pose.json matches its image")
    X2 = _robot_world_cross_check(T_base_flange, T_camera_board, mode)
    cal.cross_check_mm = 1000.0 * float(np.linalg.norm(X2[:3, 3] - T[:3, 3]))
    cal.cross_check_deg = math.degrees(rotation_angle(X2[:3, :3], T[:3, :3]))
    return cal


def calibrate_folder(root: str | os.PathLike[str], mode: str, board: BoardSpec) -> tuple[Calibration,
                                                                                          list[PoseSample]]:
    """Calibrate from a folder of numbered pose folders (nothing is written; see :func:`write_calibration`).

    Returns:
        (the calibration, the usable pose samples).
    """
    from gflab.robot.spec import robot_spec

    root = Path(root)
    samples, skipped = load_pose_folders(root, board)
    where = str(root)
    if len(samples) < MIN_POSES:
        extra = f" ({len(skipped)} skipped: " + "; ".join(f"{n}: {r}" for n, r in skipped) + ")" if skipped else ""
        raise CalibrationError(f"{where}: refused: {len(samples)} usable pose{'s' * (len(samples) != 1)}, at least "
                               f"{MIN_POSES} needed{extra}")
    cal = calibrate_poses([s.arm.T_base_flange for s in samples], [s.board.T_camera_board for s in samples], mode,
                          [s.name for s in samples], where)
    cal.board, cal.legacy_pattern = board.text, board.legacy_pattern
    cal.flange_frame = robot_spec().flange_link
    cal.skipped = skipped
    cal.corners = [s.board.n_corners for s in samples]
    cal.rms_px = [s.board.rms_px for s in samples]
    return cal, samples


# ----------------------------------------------------------------------------------------------------------------
# the check picture and the output
# ----------------------------------------------------------------------------------------------------------------
def _draw_axes(img: np.ndarray, T_camera_frame: np.ndarray, K: np.ndarray, dist: np.ndarray, length: float,
               label: str, thickness: int) -> bool:
    """Draw a frame's x (red), y (green), z (blue) axes; False (nothing drawn) when it is not in front."""
    import cv2

    P = np.array([[0, 0, 0], [length, 0, 0], [0, length, 0], [0, 0, length]], np.float64)
    Pc = P @ T_camera_frame[:3, :3].T + T_camera_frame[:3, 3]
    if np.any(Pc[:, 2] <= 0.02):
        return False
    uv, _ = cv2.projectPoints(Pc, np.zeros(3), np.zeros(3), K, dist)
    uv = uv.reshape(-1, 2)
    if not np.all(np.isfinite(uv)) or np.abs(uv).max() > 1e5:
        return False
    o = tuple(int(round(v)) for v in uv[0])
    for k, color in ((1, (255, 0, 0)), (2, (0, 200, 0)), (3, (0, 80, 255))):
        cv2.line(img, o, tuple(int(round(v)) for v in uv[k]), color, thickness, cv2.LINE_AA)
    cv2.putText(img, label, (o[0] + 4, o[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1, cv2.LINE_AA)
    return True


def _text_band(img: np.ndarray, lines: Sequence[str]) -> None:
    """White text on a darkened band at the top of ``img`` (in place)."""
    import cv2

    h = 8 + 18 * len(lines)
    img[:h] = (img[:h].astype(np.float32) * 0.35).astype(np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(img, line, (8, 18 + 18 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)


def _overview(cal: Calibration, samples: Sequence[PoseSample], board: BoardSpec, size: tuple[int, int]) -> np.ndarray:
    """A virtual camera's view of the whole set-up in the base frame: the base xy plane (10 cm grid), the base
    frame, every flange frame, the camera(s) and the mean board (outline)."""
    import cv2

    from gflab.geometry import look_at

    w, h = size
    img = np.full((h, w, 3), 40, np.uint8)
    Tf = [s.arm.T_base_flange for s in samples]
    if cal.mode == "eye-to-hand":
        cams = [cal.T]
        T_base_board = Tf[0] @ cal.T_board if cal.T_board is not None else None
    else:
        cams = [T @ cal.T for T in Tf]
        T_base_board = cal.T_board
    pts = np.array([np.zeros(3)] + [T[:3, 3] for T in Tf] + [T[:3, 3] for T in cams])
    c = pts.mean(axis=0)
    r = float(np.linalg.norm(pts - c, axis=1).max()) + 0.1
    d = np.array([1.0, -1.3, 0.9])
    T_base_view = look_at(c + d / np.linalg.norm(d) * (2.6 * r + 0.3), c)
    T_view_base = inv_T(T_base_view)
    f = 0.9 * w
    Kv = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
    zero = np.zeros(5)

    def line(p0: np.ndarray, p1: np.ndarray, color: tuple[int, int, int], thick: int = 1) -> None:
        P = np.array([p0, p1]) @ T_view_base[:3, :3].T + T_view_base[:3, 3]
        if np.all(P[:, 2] > 0.02):
            uv = P[:, :2] / P[:, 2:] * f + [w / 2, h / 2]
            cv2.line(img, tuple(int(round(v)) for v in uv[0]), tuple(int(round(v)) for v in uv[1]), color, thick,
                     cv2.LINE_AA)

    lo = np.floor((np.minimum(pts.min(axis=0), 0) - 0.1) * 10) / 10
    hi = np.ceil((np.maximum(pts.max(axis=0), 0) + 0.1) * 10) / 10
    for x in np.arange(lo[0], hi[0] + 1e-9, 0.1):
        line(np.array([x, lo[1], 0]), np.array([x, hi[1], 0]), (75, 75, 75))
    for y in np.arange(lo[1], hi[1] + 1e-9, 0.1):
        line(np.array([lo[0], y, 0]), np.array([hi[0], y, 0]), (75, 75, 75))
    _draw_axes(img, T_view_base, Kv, zero, 0.15, "base", 2)
    for s, T in zip(samples, Tf):
        _draw_axes(img, T_view_base @ T, Kv, zero, 0.05, s.name, 1)
    for i, T in enumerate(cams):
        _draw_axes(img, T_view_base @ T, Kv, zero, 0.05, "camera" if i == 0 else "", 1)
        if cal.mode == "eye-in-hand":
            line(Tf[i][:3, 3], T[:3, 3], (200, 200, 0))
    if T_base_board is not None:
        bw, bh = board.size_m
        P = np.array([[0, 0, 0], [bw, 0, 0], [bw, bh, 0], [0, bh, 0]]) @ T_base_board[:3, :3].T + T_base_board[:3, 3]
        for k in range(4):
            line(P[k], P[(k + 1) % 4], (255, 255, 255), 2)
    _text_band(img, ["overview in the base frame (10 cm grid on z = 0): base, flange per pose, camera, board"])
    return img


def check_picture(cal: Calibration, samples: Sequence[PoseSample], board: BoardSpec) -> np.ndarray:
    """An (H, 2W, 3) uint8 RGB picture of the result: left the first pose's image, right an overview.

    Left, through the calibration: the robot base frame (10 cm axes, "base") and every pose's flange frame (4 cm
    axes, its name) where they are in front of the camera; the board corners found (green circles) and where the
    calibration puts them (red crosses, via the mean board pose); the transform and the residuals as text. Right: a
    virtual view of the base frame, the flange frames, the camera(s) and the board. Axes: x red, y green, z blue.
    """
    import cv2

    s0 = samples[0]
    gray = _read_gray(s0.path / COLOR_FILE)
    img = cv2.cvtColor(gray, cv2.COLOR_GRAY2RGB)
    K, dist = s0.intrinsics.K, s0.intrinsics.dist
    if cal.mode == "eye-to-hand":
        T_camera_base = inv_T(cal.T)
    else:
        T_camera_base = inv_T(s0.arm.T_base_flange @ cal.T)
    thick = max(1, int(round(img.shape[1] / 400)))
    _draw_axes(img, T_camera_base, K, dist, 0.10, "base", thick + 1)
    for s in samples:
        _draw_axes(img, T_camera_base @ s.arm.T_base_flange, K, dist, 0.04, s.name, thick)
    if cal.T_board is not None:
        if cal.mode == "eye-to-hand":
            T_camera_board = T_camera_base @ s0.arm.T_base_flange @ cal.T_board
        else:
            T_camera_board = T_camera_base @ cal.T_board
        pts = board.corner_points()[s0.board.ids]
        Pc = pts @ T_camera_board[:3, :3].T + T_camera_board[:3, 3]
        if np.all(Pc[:, 2] > 0):
            uv, _ = cv2.projectPoints(Pc, np.zeros(3), np.zeros(3), K, dist)
            for p in uv.reshape(-1, 2):
                cv2.drawMarker(img, (int(round(p[0])), int(round(p[1]))), (255, 0, 0), cv2.MARKER_CROSS, 9, 1)
        for p in s0.board.corners_px:
            cv2.circle(img, (int(round(p[0])), int(round(p[1]))), 4, (0, 220, 0), 1, cv2.LINE_AA)
    t = cal.T[:3, 3]
    mm, deg = np.asarray(cal.residual_mm), np.asarray(cal.residual_deg)
    _text_band(img, [f"{cal.mode}: {cal.key} t = ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m",
                     f"{len(cal.poses)} poses; residual median {np.median(mm):.2f} mm / {np.median(deg):.3f} deg, "
                     f"max {mm.max():.2f} mm / {deg.max():.3f} deg",
                     f"pose {s0.name}: green o corners found, red + predicted; axes x red, y green, z blue"])
    return np.concatenate([img, _overview(cal, samples, board, (img.shape[1], img.shape[0]))], axis=1)


def check_picture_path(out: str | os.PathLike[str]) -> Path:
    """Where the check picture of the calibration file ``out`` goes: ``<stem>_check.png`` next to it."""
    out = Path(out)
    return out.with_name(out.stem + "_check.png")


def write_calibration(cal: Calibration, out: str | os.PathLike[str], samples: Sequence[PoseSample],
                      board: BoardSpec) -> tuple[Path, Path]:
    """Write ``calibration.json`` and its check picture (``<stem>_check.png``), each atomically.

    The picture is drawn and encoded before either file is written. Returns (json path, picture path).
    """
    import cv2

    from gflab.fileio import atomic_write_bytes, atomic_write_json

    out = Path(out)
    doc = cal.to_json()
    ok, png = cv2.imencode(".png", cv2.cvtColor(check_picture(cal, samples, board), cv2.COLOR_RGB2BGR))
    if not ok:
        raise CalibrationError(f"{out}: could not encode the check picture")
    pic = check_picture_path(out)
    for p in (out, pic):
        if p.is_dir():
            raise CalibrationError(f"{p}: is a folder; --out must name a JSON file")
    had_pic = pic.exists()
    try:
        atomic_write_bytes(pic, png.tobytes())
        atomic_write_json(out, doc)
    except OSError as e:
        if not had_pic and pic.exists() and not out.exists():
            pic.unlink()
        raise CalibrationError(f"{out}: cannot write the calibration ({e.strerror or e})") from None
    cal.path = out
    return out, pic


# ----------------------------------------------------------------------------------------------------------------
# using a calibration
# ----------------------------------------------------------------------------------------------------------------
def load_calibration(path: str | os.PathLike[str]) -> Calibration:
    """Read a ``calibration.json`` written by ``gflab calibrate`` (mode and its transform; the rest as stored)."""
    path = Path(path)
    doc = _read_json(path)
    if not isinstance(doc, dict):
        raise CalibrationError(f"{path}: must hold a JSON object (a calibration written by gflab calibrate)")
    mode = doc.get("mode")
    if mode not in MODES:
        raise CalibrationError(f"{path}: 'mode' must be one of {', '.join(MODES)}, got {mode!r}")
    key = "T_base_camera" if mode == "eye-to-hand" else "T_flange_camera"
    if doc.get(key) is None:
        raise CalibrationError(f"{path}: an {mode} calibration needs {key!r}")
    T = _rigid(doc[key], str(path), key)
    cal = Calibration(mode=mode, T=T, board=str(doc.get("board", "")), path=path,
                      legacy_pattern=bool(doc.get("legacy_pattern", False)),
                      poses=[str(p) for p in doc.get("poses_used", [])])
    frames = doc.get("frames")
    if isinstance(frames, dict) and isinstance(frames.get("flange"), str):
        cal.flange_frame = frames["flange"]
    return cal


def camera_pose_from_arm(calibration: Calibration | str | os.PathLike[str],
                         arm_pose: ArmPose | str | os.PathLike[str] | None) -> np.ndarray:
    """``T_base_camera`` (4×4, metres) of a capture taken with the arm at ``arm_pose``.

    Args:
        calibration: a :class:`Calibration` or the path of its ``calibration.json``.
        arm_pose: an :class:`ArmPose` or the path of an arm-pose JSON file (``{"q": [6 rad]}`` or
            ``{"T_base_flange": 4×4}``); required for an eye-in-hand calibration, must be None for eye-to-hand
            (a fixed camera's pose does not depend on the arm).

    Returns:
        eye-in-hand: ``T_base_flange · T_flange_camera``; eye-to-hand: the calibration's ``T_base_camera``.
    """
    cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
    where = str(cal.path) if cal.path is not None else "calibration"
    if cal.mode == "eye-to-hand":
        if arm_pose is not None:
            raise CalibrationError(f"{where}: an eye-to-hand calibration (fixed camera) gives T_base_camera "
                                   "directly; an arm pose is only for eye-in-hand calibrations")
        return cal.T.copy()
    if arm_pose is None:
        raise CalibrationError(f"{where}: an eye-in-hand calibration needs the arm's pose at capture time "
                               "(q or T_base_flange)")
    arm = arm_pose if isinstance(arm_pose, ArmPose) else read_arm_pose(arm_pose)
    return arm.T_base_flange @ cal.T
