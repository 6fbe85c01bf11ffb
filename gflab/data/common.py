"""Shared pieces of gflab's grasp datasets: the sample record, file readers and image/grasp warping.

Pixel convention: pixel (x, y) = (column, row) has its centre at integer coordinates, as OpenCV's
``warpAffine``/``resize`` assume; an image of width W spans x in [-0.5, W - 0.5]. Every geometric operation
here is a 2×3 affine matrix ``M`` mapping *source* pixels to *destination* pixels
(``[x', y'] = M @ [x, y, 1]``); images and grasps are always moved by the same ``M``, so labels stay
on the pixels they describe.

Crop/resize of RGB-D images lives in :mod:`gflab.grasp.preprocess` (shared with the run-time predictor;
``resize_depth`` is re-exported here). Only numpy at import time (OpenCV and tifffile are imported inside
functions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gflab.errors import DatasetError
from gflab.grasp.preprocess import crop_padded, crop_resize_rgbd, resize_depth
from gflab.types import Grasp2D

__all__ = [
    "GraspSample", "clean_depth", "compose", "crop_resize_sample", "grasps_inside", "invert_affine", "read_depth_tiff",
    "read_mask", "read_rgb", "resize_depth", "scale_matrix", "transform_grasp", "transform_points", "warp_depth",
    "warp_sample",
]


@dataclass
class GraspSample:
    """One labelled RGB-D image.

    Attributes:
        rgb: H×W×3 uint8 RGB.
        depth: H×W float32 metres, 0 where invalid.
        mask: H×W bool object mask (True on the object(s)), or None when the dataset has none.
        grasps: ground-truth grasp rectangles in the pixels of THIS image.
        object_id: object (folder) identifier; object-wise splits group by it.
        image_id: identifier of the image, unique within its dataset.
        path: the file or folder the sample was read from.
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray | None
    grasps: list[Grasp2D]
    object_id: str
    image_id: str
    path: str

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the images."""
        return (int(self.depth.shape[0]), int(self.depth.shape[1]))


# --------------------------------------------------------------------------------------------------
# readers
# --------------------------------------------------------------------------------------------------
def read_rgb(path: Path) -> np.ndarray:
    """An 8-bit colour image as H×W×3 uint8 RGB (grey images are expanded; alpha dropped)."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetError(f"{path}: cannot read image (missing or not an image)")
    if img.dtype != np.uint8:
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        else:
            raise DatasetError(f"{path}: colour image has unsupported dtype {img.dtype}")
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_mask(path: Path) -> np.ndarray:
    """An object mask image (any integer/bool PNG) as H×W bool: True where the pixel value is non-zero."""
    import cv2

    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None:
        raise DatasetError(f"{path}: cannot read mask image")
    if m.ndim == 3:
        m = m.max(axis=2)
    return m > 0


def read_depth_tiff(path: Path) -> np.ndarray:
    """A float depth TIFF (any compression tifffile + imagecodecs decode, e.g. Jacquard's LZW) as H×W float32.

    Values are returned as stored; NaN, inf and non-positive values are set to 0 (invalid).
    """
    import tifffile

    try:
        d = tifffile.imread(str(path))
    except FileNotFoundError:
        raise DatasetError(f"{path}: depth file is missing") from None
    except Exception as e:  # tifffile raises many types on corrupt files
        raise DatasetError(f"{path}: cannot read depth TIFF ({type(e).__name__}: {e})") from None
    d = np.asarray(d)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2:
        raise DatasetError(f"{path}: depth TIFF must be a single-channel image, got shape {d.shape}")
    d = d.astype(np.float32, copy=False)
    return clean_depth(d)


def clean_depth(depth: np.ndarray) -> np.ndarray:
    """Float32 copy of ``depth`` with NaN/inf/non-positive values set to 0 (the invalid marker)."""
    d = np.array(depth, dtype=np.float32, copy=True)
    d[~np.isfinite(d) | (d <= 0)] = 0.0
    return d


# --------------------------------------------------------------------------------------------------
# affine maps
# --------------------------------------------------------------------------------------------------
def compose(*Ms: np.ndarray) -> np.ndarray:
    """Compose 2×3 affine maps; ``compose(A, B)`` applies B first, then A (like ``A @ B``)."""
    out = np.eye(3)
    for M in Ms:
        M3 = np.eye(3)
        M3[:2] = np.asarray(M, float)
        out = out @ M3
    return out[:2].copy()


def invert_affine(M: np.ndarray) -> np.ndarray:
    """Inverse of a 2×3 affine map."""
    M3 = np.eye(3)
    M3[:2] = np.asarray(M, float)
    return np.linalg.inv(M3)[:2].copy()


def scale_matrix(sx: float, sy: float | None = None, src_offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The pixel-centre-aligned map of cropping at ``src_offset`` (x0, y0) then resizing by (sx, sy).

    ``x' = (x - x0 + 0.5)·sx - 0.5`` — the same convention as ``cv2.resize``.
    """
    sy = sx if sy is None else sy
    x0, y0 = src_offset
    return np.array([[sx, 0.0, (0.5 - x0) * sx - 0.5], [0.0, sy, (0.5 - y0) * sy - 0.5]])


def transform_points(M: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a 2×3 affine map to (..., 2) points of (x, y)."""
    pts = np.asarray(pts, float)
    M = np.asarray(M, float)
    return pts @ M[:, :2].T + M[:, 2]


def transform_grasp(g: Grasp2D, M: np.ndarray) -> Grasp2D:
    """Move a grasp rectangle by a 2×3 affine map (rotation, scale, flip, translation; exact for similarities).

    The centre is mapped as a point; the opening axis and the jaw axis as vectors: the new angle is the
    direction of the mapped opening axis, width/jaw are scaled by the mapped axes' lengths. Under a
    reflection (flip) the angle becomes the mirrored direction, e.g. θ → −θ for a horizontal flip.
    """
    A = np.asarray(M, float)[:, :2]
    c = transform_points(M, np.asarray(g.center))
    a = A @ np.array([math.cos(g.angle), math.sin(g.angle)])
    n = A @ np.array([-math.sin(g.angle), math.cos(g.angle)])
    return Grasp2D((c[0], c[1]), math.atan2(a[1], a[0]), g.width * float(np.hypot(*a)),
                   g.jaw * float(np.hypot(*n)), g.quality)


def grasps_inside(grasps: list[Grasp2D], shape: tuple[int, int]) -> list[Grasp2D]:
    """The grasps whose centre lies inside an image of ``shape`` (H, W)."""
    H, W = shape
    return [g for g in grasps if -0.5 <= g.center[0] < W - 0.5 and -0.5 <= g.center[1] < H - 0.5]


# --------------------------------------------------------------------------------------------------
# image warping (rgb, depth with invalid pixels, mask) and resizing
# --------------------------------------------------------------------------------------------------
_BORDERS = {"replicate": 1, "constant": 0, "reflect": 4}  # cv2.BORDER_* values


def warp_depth(depth: np.ndarray, M: np.ndarray, out_shape: tuple[int, int], border: str = "replicate"
               ) -> np.ndarray:
    """Warp a depth map (0 = invalid) by a 2×3 map without mixing invalid zeros into valid depths.

    Depth × validity and validity are warped bilinearly; their ratio is the depth wherever at least half the
    interpolation weight came from valid pixels, 0 elsewhere. Returns H'×W' float32 metres.
    """
    import cv2

    H, W = out_shape
    valid = (depth > 0).astype(np.float32)
    bm = _BORDERS[border]
    num = cv2.warpAffine(depth.astype(np.float32) * valid, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=bm)
    den = cv2.warpAffine(valid, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=bm)
    out = np.zeros((H, W), np.float32)
    ok = den >= 0.5
    out[ok] = num[ok] / den[ok]
    return out


def warp_sample(sample: GraspSample, M: np.ndarray, out_shape: tuple[int, int], border: str = "replicate",
                keep_outside: bool = False) -> GraspSample:
    """Warp a sample's images and grasps by the same 2×3 map into an image of ``out_shape`` (H, W).

    RGB is interpolated bilinearly (area-averaged first when the map shrinks by more than 1.5×, to avoid
    aliasing), depth with :func:`warp_depth`, the mask by nearest neighbour (outside = False). ``border`` fills
    RGB and depth outside the source ("replicate" continues the table; "constant" gives black / invalid).
    Grasps whose centre leaves the image are dropped unless ``keep_outside``.
    """
    import cv2

    M = M0 = np.asarray(M, float)
    rgb, depth, mask = sample.rgb, sample.depth, sample.mask
    # pre-shrink with INTER_AREA when the map is a strong reduction (bilinear sampling would alias)
    s = math.sqrt(abs(np.linalg.det(M[:, :2])))
    if s < 1.0 / 1.5:
        f = min(1.0, 1.25 * s)
        h0, w0 = sample.shape
        w1, h1 = max(1, int(round(w0 * f))), max(1, int(round(h0 * f)))
        S = scale_matrix(w1 / w0, h1 / h0)
        rgb = cv2.resize(rgb, (w1, h1), interpolation=cv2.INTER_AREA)
        depth = resize_depth(depth, (h1, w1))
        if mask is not None:
            mask = cv2.resize(mask.astype(np.uint8), (w1, h1), interpolation=cv2.INTER_NEAREST).astype(bool)
        M = compose(M, invert_affine(S))
    H, W = out_shape
    bm = _BORDERS[border]
    rgb_w = cv2.warpAffine(rgb, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=bm)
    depth_w = warp_depth(depth, M, out_shape, border)
    mask_w = None
    if mask is not None:
        mask_w = cv2.warpAffine(mask.astype(np.uint8), M, (W, H), flags=cv2.INTER_NEAREST,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    grasps = [transform_grasp(g, M0) for g in sample.grasps]
    if not keep_outside:
        grasps = grasps_inside(grasps, out_shape)
    return replace(sample, rgb=rgb_w, depth=depth_w, mask=mask_w, grasps=grasps)


def crop_resize_sample(sample: GraspSample, box: tuple[int, int, int, int], out_shape: tuple[int, int],
                       keep_outside: bool = True) -> tuple[GraspSample, np.ndarray]:
    """Crop the integer box (x0, y0, w, h) (it may extend past the image: padded black / invalid / False)
    and resize it to ``out_shape`` (H, W) with area averaging (downscale) or bilinear (upscale).

    RGB and depth go through :func:`gflab.grasp.preprocess.crop_resize_rgbd`, the function the run-time predictor
    calls; the mask is cropped alike and resized by area/bilinear weight ≥ 0.5. Returns the new sample and the 2×3
    map from the original pixels to the new ones. Grasps are kept even when their centre falls outside the crop
    unless ``keep_outside`` is False (the grasp maps clip them anyway).
    """
    import cv2

    x0, y0, w, h = (int(v) for v in box)
    Ho, Wo = out_shape
    rgb, depth = crop_resize_rgbd(sample.rgb, sample.depth, (x0, y0, w, h), (Ho, Wo))
    mask = sample.mask
    if mask is not None:
        mask = crop_padded(mask.astype(bool), (x0, y0, w, h))
        if (Ho, Wo) != (h, w):
            interp = cv2.INTER_AREA if (Ho <= h and Wo <= w) else cv2.INTER_LINEAR
            mask = cv2.resize(mask.astype(np.float32), (Wo, Ho), interpolation=interp) >= 0.5
    M = scale_matrix(Wo / w, Ho / h, (x0, y0))
    grasps = [transform_grasp(g, M) for g in sample.grasps]
    if not keep_outside:
        grasps = grasps_inside(grasps, out_shape)
    return replace(sample, rgb=np.ascontiguousarray(rgb), depth=depth,
                   mask=None if mask is None else np.ascontiguousarray(mask), grasps=grasps), M
