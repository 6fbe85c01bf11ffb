"""Load, validate and save RGB-D capture folders.

A capture folder holds (see ``docs/DESIGN.md``):

=================  ======================================================================================
``color.png``      8-bit RGB, H×W (stored as any 8-bit PNG OpenCV reads; BGR on disk is converted to RGB,
                   an alpha channel is dropped)
``depth.png``      16-bit single-channel depth aligned to colour; ``depth / depth_scale`` = metres; 0 = invalid
``camera.json``    ``{"width", "height", "fx", "fy", "cx", "cy", "depth_scale"}`` (numbers, not strings; focal
                   lengths within :data:`FOCAL_RANGE` × the image width, the principal point inside the image);
                   optional ``"T_base_camera"`` (4×4 nested list of numbers, rigid within :data:`RIGID_TOL`; its
                   rotation is projected onto SO(3), see :func:`check_rigid`), optional ``"device"`` (free text)
``scene.json``     optional ground truth of synthetic scenes (free-form JSON object)
=================  ======================================================================================

Loading never writes to the folder. Every problem a user can fix raises :class:`gflab.errors.CaptureError` with
the offending file and the problem in the message. Saving writes into a temporary sibling folder and renames it
into place, so a crash never leaves a half-written capture.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from gflab.errors import CaptureError, GflabError
from gflab.types import CameraIntrinsics, Capture

COLOR_FILE = "color.png"
DEPTH_FILE = "depth.png"
CAMERA_FILE = "camera.json"
SCENE_FILE = "scene.json"

RIGID_TOL = 1e-4
"""Tolerance on ``RᵀR = I``, ``det R = 1`` and the last row ``[0, 0, 0, 1]`` of ``T_base_camera``."""

EXACT_TOL = 1e-12
"""A rotation block orthonormal within this is taken as it is (no projection, so its bits are kept)."""

NOTE_TOL = 1e-6
"""A rotation correction (largest entry change) above this is reported (:func:`capture_notes`)."""

FOCAL_RANGE = (0.05, 20.0)
"""Plausible focal lengths ``fx``, ``fy`` in pixels, as multiples of the image width (a 170° fisheye is about 0.15,
a 1° telephoto about 57 — gflab's depth cameras lie near 0.9–1.4)."""

__all__ = [
    "load_capture", "save_capture", "validate", "validate_capture", "read_camera_json", "check_rigid",
    "orthonormalize", "capture_notes", "COLOR_FILE", "DEPTH_FILE", "CAMERA_FILE", "SCENE_FILE",
]


# --------------------------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------------------------
def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CaptureError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CaptureError(f"{path}: cannot read the file ({e})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise CaptureError(f"{path}: invalid JSON ({e})") from None


def read_image(path: Path, error: type[Exception] = CaptureError, what: str = "PNG image") -> np.ndarray:
    """An image file as OpenCV decodes it (``IMREAD_UNCHANGED``: BGR(A) or grey, its own bit depth); a missing,
    unreadable or undecodable file raises ``error`` naming ``path`` (``what`` says what it should have been)."""
    import cv2

    if not path.is_file():
        raise error(f"{path}: file is missing")
    # imdecode from bytes: never touches the file beyond reading, and handles non-ASCII paths
    try:
        buf = np.frombuffer(path.read_bytes(), np.uint8)
    except OSError as e:
        raise error(f"{path}: cannot read the file ({e})") from None
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if img is None:
        raise error(f"{path}: not a readable {what}")
    return img


def _num(cam: dict, key: str, path: Path) -> float:
    if key not in cam:
        raise CaptureError(f"{path}: missing key {key!r}")
    v = cam[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise CaptureError(f"{path}: {key!r} must be a finite number, got {v!r}")
    return float(v)


def all_numbers(x: Any) -> bool:
    """Nested lists of numbers only (no strings, booleans or None)."""
    if isinstance(x, (list, tuple)):
        return all(all_numbers(y) for y in x)
    if isinstance(x, np.ndarray):
        return x.dtype.kind in "fiu"
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def orthonormalize(T: np.ndarray) -> tuple[np.ndarray, float]:
    """Project the rotation block of a 4×4 transform onto SO(3) (the nearest rotation in the Frobenius norm, by an
    SVD: ``R' = U diag(1, 1, det(U Vᵀ)) Vᵀ``) and set the last row to ``[0, 0, 0, 1]``.

    Returns (the corrected 4×4 float64 transform, the largest absolute change of an entry).
    """
    A = np.asarray(T, dtype=np.float64).copy()
    U, _, Vt = np.linalg.svd(A[:3, :3])
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(U @ Vt))) or 1.0])
    R = U @ D @ Vt
    B = A.copy()
    B[:3, :3] = R
    B[3] = (0.0, 0.0, 0.0, 1.0)
    return B, float(np.abs(B - A).max())


def check_rigid(T: Any, where: str = "T_base_camera", name: str = "T_base_camera",
                error: type[GflabError] = CaptureError) -> np.ndarray:
    """Return ``T`` as a 4×4 float64 rigid transform, or raise :class:`CaptureError` if it is not one.

    Rigid means: a 4×4 list of numbers (strings are refused), finite, last row ``[0, 0, 0, 1]``, rotation block
    orthonormal with det +1 (all within :data:`RIGID_TOL`). The accepted matrix is then made exactly rigid unless it
    already is within :data:`EXACT_TOL` (:func:`orthonormalize`: a calibration written with 4 decimals passes the check but is not orthonormal enough for
    IK, which needs 1e-5); :func:`capture_notes` reports a correction above :data:`NOTE_TOL`. ``where`` names the
    source in the message, ``name`` the matrix; ``error`` is the exception raised (e.g. a calibration error).
    """
    if not all_numbers(T):
        raise error(f"{where}: {name} must be a 4×4 list of numbers (not strings), got {_short(T)}")
    try:
        A = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{where}: {name} must be a 4×4 list of numbers") from None
    if A.shape != (4, 4):
        raise error(f"{where}: {name} must be 4×4, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise error(f"{where}: {name} has non-finite entries")
    if np.abs(A[3] - np.array([0.0, 0.0, 0.0, 1.0])).max() > RIGID_TOL:
        raise error(f"{where}: {name}'s last row must be [0, 0, 0, 1], got {A[3].tolist()}")
    R = A[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > RIGID_TOL or abs(float(np.linalg.det(R)) - 1.0) > RIGID_TOL:
        raise error(f"{where}: {name} is not a rigid transform (rotation block not orthonormal "
                           f"with det +1; |RᵀR − I| = {err:.2e}, det = {np.linalg.det(R):.4f})")
    if err <= EXACT_TOL and abs(float(np.linalg.det(R)) - 1.0) <= EXACT_TOL and np.array_equal(A[3], [0, 0, 0, 1]):
        return A  # already rigid to rounding: kept bit for bit (reproducible capture folders and replays)
    return orthonormalize(A)[0]


def _short(x: Any, n: int = 60) -> str:
    r = repr(x)
    return r if len(r) <= n else r[: n - 3] + "..."


def capture_notes(capture: Capture) -> list[str]:
    """Corrections made when the capture was loaded, for the run's summary and ``grasp.json`` (empty when none):
    today the projection of ``T_base_camera``'s rotation onto SO(3) when it changed an entry by more than
    :data:`NOTE_TOL` (read again from the folder's ``camera.json``)."""
    if capture.T_base_camera is None or not capture.path:
        return []
    f = Path(capture.path) / CAMERA_FILE
    try:
        raw = json.loads(f.read_text(encoding="utf-8")).get("T_base_camera")
        A = np.asarray(raw, dtype=np.float64)
    except (OSError, ValueError, TypeError, AttributeError):
        return []
    if A.shape != (4, 4):
        return []
    change = float(np.abs(np.asarray(capture.T_base_camera, float) - A).max())
    if change <= NOTE_TOL:
        return []
    return [f"{f}: T_base_camera's rotation was made orthonormal (projected onto SO(3); largest entry change "
            f"{change:.1e})"]


def _check_focal(f: float, width: int, what: str) -> None:
    lo, hi = FOCAL_RANGE
    if not (lo * width <= f <= hi * width):
        raise CaptureError(f"{what} = {f:g} px is implausible for a {width} px wide image (expected "
                           f"{lo * width:g} to {hi * width:g} px, i.e. {lo:g} to {hi:g} × the width)")


def read_camera_json(path: str | os.PathLike) -> dict[str, Any]:
    """Parse and check ``camera.json`` on its own (no images).

    Returns a dict with float ``fx, fy, cx, cy, depth_scale``, int ``width, height``, ``T_base_camera``
    (4×4 float64 array or None) and ``device`` (str or None). Image-dependent checks happen in :func:`load_capture`.
    """
    path = Path(path)
    cam = _read_json(path)
    if not isinstance(cam, dict):
        raise CaptureError(f"{path}: must hold a JSON object, got {type(cam).__name__}")
    if "depth_scale" not in cam:
        raise CaptureError(f"{path}: missing key 'depth_scale' (raw depth units per metre)")
    out: dict[str, Any] = {}
    for k in ("fx", "fy", "cx", "cy", "depth_scale"):
        out[k] = _num(cam, k, path)
    for k in ("width", "height"):
        v = _num(cam, k, path)
        if v != int(v) or v <= 0:
            raise CaptureError(f"{path}: {k!r} must be a positive integer, got {cam[k]!r}")
        out[k] = int(v)
    if out["depth_scale"] <= 0:
        raise CaptureError(f"{path}: 'depth_scale' must be positive, got {cam['depth_scale']!r}")
    for k in ("fx", "fy"):
        if out[k] <= 0:
            raise CaptureError(f"{path}: focal length {k!r} must be positive, got {cam[k]!r}")
        _check_focal(out[k], out["width"], f"{path}: focal length {k!r}")
    if not (0.0 <= out["cx"] <= out["width"]):
        raise CaptureError(f"{path}: principal point cx={out['cx']} lies outside the image width {out['width']}")
    if not (0.0 <= out["cy"] <= out["height"]):
        raise CaptureError(f"{path}: principal point cy={out['cy']} lies outside the image height {out['height']}")
    T = cam.get("T_base_camera")
    out["T_base_camera"] = None if T is None else check_rigid(T, str(path))
    dev = cam.get("device")
    out["device"] = None if dev is None else str(dev)
    serial = cam.get("serial")
    out["serial"] = None if serial is None else str(serial)
    out["distortion"] = _distortion(cam.get("distortion"), path)
    return out


def _distortion(d: Any, path: Path) -> tuple[str, np.ndarray] | None:
    """The optional ``distortion`` entry, ``{"model": NAME, "coeffs": [5 numbers]}``, checked: (model, coeffs), or
    None when absent or all coefficients are zero (nothing to undo)."""
    if d is None:
        return None
    from gflab.distortion import check_distortion

    if not isinstance(d, dict) or set(d) - {"model", "coeffs"} or "model" not in d or "coeffs" not in d:
        raise CaptureError(f"{path}: 'distortion' must be {{\"model\": NAME, \"coeffs\": [5 numbers]}}, got {d!r}")
    if not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in (d["coeffs"] or [])):
        raise CaptureError(f"{path}: distortion coefficients must be numbers, got {d['coeffs']!r}")
    model, coeffs = check_distortion(d["model"], d["coeffs"], where=str(path))
    return None if model == "none" or not np.any(coeffs) else (model, coeffs)


def load_capture(path: str | os.PathLike) -> Capture:
    """Load a capture folder into a :class:`gflab.types.Capture` (read-only: the folder is never written).

    Args:
        path: the capture folder.

    Returns:
        ``Capture`` with ``color`` H×W×3 uint8 RGB, ``depth`` H×W float32 metres (0 = invalid), the intrinsics,
        ``T_base_camera`` (4×4 or None), ``scene`` (parsed ``scene.json`` or None), ``path``, ``depth_scale``,
        ``device``.

    Raises:
        CaptureError: for a missing folder or file, unreadable PNG/JSON, colour/depth size mismatch, non-16-bit
            depth, missing or non-positive ``depth_scale``, intrinsics outside the image, ``camera.json`` size
            disagreeing with the images, no valid depth pixel, or a non-rigid ``T_base_camera``.
    """
    import cv2

    root = Path(path)
    if not root.exists():
        raise CaptureError(f"{root}: capture folder does not exist")
    if not root.is_dir():
        raise CaptureError(f"{root}: a capture must be a folder holding {COLOR_FILE}, {DEPTH_FILE}, {CAMERA_FILE}")
    for name in (COLOR_FILE, DEPTH_FILE, CAMERA_FILE):
        if not (root / name).is_file():
            raise CaptureError(f"{root / name}: file is missing (a capture needs {COLOR_FILE}, {DEPTH_FILE}, "
                               f"{CAMERA_FILE})")
    cam = read_camera_json(root / CAMERA_FILE)

    cpath, dpath = root / COLOR_FILE, root / DEPTH_FILE
    raw_c = read_image(cpath)
    if raw_c.dtype != np.uint8:
        raise CaptureError(f"{cpath}: colour must be 8-bit, got {raw_c.dtype}")
    if raw_c.ndim == 3 and raw_c.shape[2] == 4:
        color = cv2.cvtColor(raw_c, cv2.COLOR_BGRA2RGB)
    elif raw_c.ndim == 3 and raw_c.shape[2] == 3:
        color = cv2.cvtColor(raw_c, cv2.COLOR_BGR2RGB)
    else:
        raise CaptureError(f"{cpath}: colour must be an RGB image (3 channels), got shape {raw_c.shape}")

    raw_d = read_image(dpath)
    if raw_d.ndim != 2:
        raise CaptureError(f"{dpath}: depth must be single-channel, got shape {raw_d.shape}")
    if raw_d.dtype != np.uint16:
        raise CaptureError(f"{dpath}: depth must be 16-bit (uint16), got {raw_d.dtype}")
    if raw_d.shape != color.shape[:2]:
        raise CaptureError(f"{dpath}: depth is {raw_d.shape[1]}×{raw_d.shape[0]} but {COLOR_FILE} is "
                           f"{color.shape[1]}×{color.shape[0]} (W×H); they must be aligned and the same size")
    H, W = raw_d.shape
    if (cam["width"], cam["height"]) != (W, H):
        raise CaptureError(f"{root / CAMERA_FILE}: width×height {cam['width']}×{cam['height']} disagrees with the "
                           f"images ({W}×{H})")
    if not np.any(raw_d > 0):
        raise CaptureError(f"{dpath}: depth has no valid pixel (all zero)")
    intr = CameraIntrinsics(W, H, cam["fx"], cam["fy"], cam["cx"], cam["cy"])
    if cam["distortion"] is not None:  # undone here: colour bilinear, depth nearest, the same pinhole intrinsics
        from gflab.distortion import undistort_capture_arrays

        color, raw_d = undistort_capture_arrays(color, raw_d, intr, *cam["distortion"], where=str(root / CAMERA_FILE))
    depth = (raw_d.astype(np.float32) / np.float32(cam["depth_scale"])).astype(np.float32)

    scene = None
    if (root / SCENE_FILE).exists():
        scene = _read_json(root / SCENE_FILE)
        if not isinstance(scene, dict):
            raise CaptureError(f"{root / SCENE_FILE}: must hold a JSON object, got {type(scene).__name__}")

    return Capture(color=np.ascontiguousarray(color), depth=depth, intrinsics=intr,
                   T_base_camera=cam["T_base_camera"], scene=scene, path=str(root),
                   depth_scale=cam["depth_scale"], device=cam["device"])


# --------------------------------------------------------------------------------------------------------------
# in-memory validation
# --------------------------------------------------------------------------------------------------------------
def validate_capture(capture: Capture) -> None:
    """Check an in-memory capture (e.g. one built by a generator before :func:`save_capture`).

    Raises :class:`CaptureError` naming the field and the problem.
    """
    where = capture.path or "capture"
    c, d, K = capture.color, capture.depth, capture.intrinsics
    if not isinstance(c, np.ndarray) or c.dtype != np.uint8 or c.ndim != 3 or c.shape[2] != 3:
        raise CaptureError(f"{where}: color must be an H×W×3 uint8 RGB array, got "
                           f"{getattr(c, 'dtype', type(c))} {getattr(c, 'shape', '')}")
    if not isinstance(d, np.ndarray) or d.ndim != 2 or not np.issubdtype(d.dtype, np.floating):
        raise CaptureError(f"{where}: depth must be an H×W float array in metres, got "
                           f"{getattr(d, 'dtype', type(d))} {getattr(d, 'shape', '')}")
    if d.shape != c.shape[:2]:
        raise CaptureError(f"{where}: depth {d.shape} and color {c.shape[:2]} differ in size")
    H, W = d.shape
    if (K.width, K.height) != (W, H):
        raise CaptureError(f"{where}: intrinsics width×height {K.width}×{K.height} disagrees with the images {W}×{H}")
    if not (K.fx > 0 and K.fy > 0):
        raise CaptureError(f"{where}: focal lengths must be positive (fx={K.fx}, fy={K.fy})")
    _check_focal(K.fx, W, f"{where}: focal length fx")
    _check_focal(K.fy, W, f"{where}: focal length fy")
    if not (0 <= K.cx <= W and 0 <= K.cy <= H):
        raise CaptureError(f"{where}: principal point ({K.cx}, {K.cy}) lies outside the {W}×{H} image")
    if not (math.isfinite(capture.depth_scale) and capture.depth_scale > 0):
        raise CaptureError(f"{where}: depth_scale must be positive, got {capture.depth_scale}")
    valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        raise CaptureError(f"{where}: depth has no valid pixel")
    if float(d[valid].max()) * capture.depth_scale > 65535.5:
        raise CaptureError(f"{where}: depth up to {float(d[valid].max()):.3f} m does not fit 16 bits at depth_scale "
                           f"{capture.depth_scale}")
    if capture.T_base_camera is not None:
        check_rigid(capture.T_base_camera, where)
    if capture.scene is not None and not isinstance(capture.scene, dict):
        raise CaptureError(f"{where}: scene must be a dict (the content of scene.json)")


validate = validate_capture
"""Alias of :func:`validate_capture`."""


# --------------------------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------------------------
def _write_png(path: Path, img: np.ndarray) -> None:
    import cv2

    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise CaptureError(f"{path}: OpenCV could not encode the image")
    path.write_bytes(buf.tobytes())


def save_capture(capture: Capture, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write a capture folder atomically (temporary sibling folder, then rename).

    Depth is stored as ``round(depth_m · depth_scale)`` in uint16 (NaN / ≤ 0 → 0). ``camera.json`` gets the
    intrinsics, ``depth_scale``, and ``T_base_camera`` / ``device`` when set; ``scene.json`` is written when
    ``capture.scene`` is set.

    Args:
        capture: the capture (checked with :func:`validate_capture` first).
        path: destination folder.
        overwrite: replace an existing folder (its old content is removed only after the new one is in place).

    Returns:
        the destination path.
    """
    import cv2

    validate_capture(capture)
    dst = Path(path)
    if dst.exists() and not overwrite:
        raise CaptureError(f"{dst}: already exists (pass overwrite=True to replace it)")
    dst.parent.mkdir(parents=True, exist_ok=True)
    K = capture.intrinsics
    cam: dict[str, Any] = {"width": int(K.width), "height": int(K.height), "fx": float(K.fx), "fy": float(K.fy),
                           "cx": float(K.cx), "cy": float(K.cy), "depth_scale": float(capture.depth_scale)}
    if capture.T_base_camera is not None:
        cam["T_base_camera"] = np.asarray(capture.T_base_camera, float).tolist()
    if capture.device is not None:
        cam["device"] = str(capture.device)
    d = np.asarray(capture.depth, np.float64)
    raw = np.where(np.isfinite(d) & (d > 0), np.rint(d * capture.depth_scale), 0.0)
    raw_d = np.clip(raw, 0, 65535).astype(np.uint16)

    tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.tmp-", dir=dst.parent))
    try:
        os.chmod(tmp, 0o755)  # mkdtemp makes 0700 folders; a capture is an ordinary folder
        _write_png(tmp / COLOR_FILE, cv2.cvtColor(np.ascontiguousarray(capture.color), cv2.COLOR_RGB2BGR))
        _write_png(tmp / DEPTH_FILE, raw_d)
        (tmp / CAMERA_FILE).write_text(json.dumps(cam, indent=2) + "\n", encoding="utf-8")
        if capture.scene is not None:
            (tmp / SCENE_FILE).write_text(json.dumps(capture.scene, indent=2) + "\n", encoding="utf-8")
        if dst.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{dst.name}.old-", dir=dst.parent))
            os.rmdir(old)
            os.replace(dst, old)
            os.replace(tmp, dst)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, dst)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dst
