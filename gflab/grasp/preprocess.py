"""Model-input preparation shared by training, evaluation and the run-time predictor.

Crop and resize: :func:`crop_resize_rgbd` cuts an integer box out of an RGB-D image (the box may extend past the
image: padded with black colour and invalid depth) and resizes it to the model size, colour with OpenCV's
``INTER_AREA`` (shrinking) or ``INTER_LINEAR`` (enlarging), depth with the hole-aware :func:`resize_depth`. The
dataset views (:func:`gflab.data.common.crop_resize_sample`, hence evaluation, validation and the training
working view) and :class:`gflab.grasp.predictor.GraspPredictor` all call it, so the network sees at run time
what it saw in training. :func:`prepare_input` chains it with :func:`normalize_rgbd`.

Normalise: :func:`normalize_rgbd` turns an RGB image and a depth image (metres) into the 4×H×W float32
network input, so that camera depth is normalised exactly as training depth was (a known pitfall when they differ):

1. depth holes (0 / NaN / negative) are inpainted with OpenCV's Navier–Stokes inpainting (after scaling the valid
   range to 8-bit-friendly values, the usual approach of the field's code);
2. depth: minus a reference, clipped to [-1, 1] (metres). The reference is the image's mean depth
   (:data:`INPUT_NORM`, the field's usual choice and the shipped weights'), or the depth of the supporting plane at
   each pixel (:data:`INPUT_NORM_TABLE`, :func:`fit_support_plane`): the table reads 0 whatever the camera's tilt
   and objects read minus their height along the ray, where an oblique view's mean-subtracted depth keeps the
   table's slope (tens of centimetres across the image, against objects a few centimetres tall);
3. RGB: divided by 255, minus its global mean;
4. channel order (depth, r, g, b).

Every checkpoint config stores its identifier as ``"input_norm"`` (:data:`INPUT_NORMS` lists the known ones); the
predictor and evaluation prepare inputs by it and refuse an unknown one.
"""

from __future__ import annotations

import numpy as np

Box = tuple[int, int, int, int]
"""(x0, y0, w, h) integer pixel box: columns x0 .. x0+w-1, rows y0 .. y0+h-1."""

INPUT_NORM = "gflab-v1:depth-inpaint-minus-mean-clip1,rgb-div255-minus-mean,order-DRGB"
"""Depth minus its mean (the default; the shipped weights')."""
INPUT_NORM_TABLE = "gflab-v2:depth-inpaint-minus-support-plane-clip1,rgb-div255-minus-mean,order-DRGB"
"""Depth minus the supporting plane's depth at each pixel (mean where no plane is found)."""
DEPTH_REFERENCES = {"mean": INPUT_NORM, "table": INPUT_NORM_TABLE}
"""``gflab train --depth-reference`` names → input-normalisation identifiers."""
INPUT_NORMS = frozenset(DEPTH_REFERENCES.values())


def known_input_norm(norm: str | None) -> str:
    """``norm`` (None = :data:`INPUT_NORM`) when this gflab knows it; ValueError naming the known ones otherwise."""
    norm = norm or INPUT_NORM
    if norm not in INPUT_NORMS:
        raise ValueError(f"input normalisation {norm!r} is not one this gflab knows ({sorted(INPUT_NORMS)}); "
                         "retrain or use a matching gflab version")
    return norm


def input_norm_of(config: dict | None) -> str:
    """The input normalisation of a checkpoint config (``"input_norm"``; absent = :data:`INPUT_NORM`).

    Raises ValueError for an identifier this gflab does not know (a checkpoint from another version).
    """
    return known_input_norm((config or {}).get("input_norm"))


def inpaint_depth(depth: np.ndarray) -> np.ndarray:
    """Fill invalid pixels (0, NaN, negative, inf) of an H×W depth map (metres); returns a new float32 array.

    Raises ValueError when no pixel is valid.
    """
    import cv2

    d = np.asarray(depth, np.float32).copy()
    invalid = ~np.isfinite(d) | (d <= 0)
    if not invalid.any():
        return d
    if invalid.all():
        raise ValueError("depth image has no valid pixel")
    d[invalid] = 0.0
    scale = float(np.abs(d).max())
    # cv2.inpaint works on 8/16-bit or 32-bit single channel; pad by 1 px so borders inpaint well
    padded = cv2.copyMakeBorder(d / scale, 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    mask = cv2.copyMakeBorder(invalid.astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    filled = cv2.inpaint(padded.astype(np.float32), mask, 1, cv2.INPAINT_NS)[1:-1, 1:-1]
    out = d.copy()
    out[invalid] = filled[invalid] * scale
    return out


def fit_support_plane(depth: np.ndarray, tolerance: float = 0.006, iterations: int = 64,
                      max_points: int = 4000, min_support: float = 0.15, seed: int = 0) -> np.ndarray | None:
    """The plane the scene rests on, from an H×W depth image alone (no intrinsics needed).

    A 3-D plane not through the camera centre has an inverse depth affine in the pixel coordinates,
    ``1/z = a·u + b·v + c`` (u = column, v = row), whatever the focal length, so the plane is fitted there: RANSAC
    over ``iterations`` triples of valid pixels (at most ``max_points`` of them, drawn with ``seed``: the same image
    gives the same plane), scored by the pixels within ``tolerance`` metres of the plane's depth minus the pixels
    more than ``tolerance`` behind it (a support has nothing below it, so an object's top face loses to the table
    around it), then refitted by least squares on the winner's inliers.

    Args:
        depth: H×W metres (0, NaN, inf, negative = invalid).

    Returns:
        (a, b, c) float64, or None when fewer than ``min_support`` of the valid pixels lie on the best plane.
    """
    d = np.asarray(depth, np.float64)
    v, u = np.nonzero(np.isfinite(d) & (d > 0))
    if u.size < 3:
        return None
    z = d[v, u]
    A = np.stack([u, v, np.ones_like(u)], axis=1).astype(np.float64)
    rng = np.random.default_rng(seed)
    pick = rng.choice(u.size, size=min(u.size, int(max_points)), replace=False)
    As, zs = A[pick], z[pick]

    def score(p: np.ndarray, A_: np.ndarray, z_: np.ndarray) -> tuple[int, np.ndarray]:
        inv = A_ @ p
        zp = np.where(inv > 1e-6, 1.0 / np.maximum(inv, 1e-6), np.inf)
        on = np.abs(z_ - zp) < tolerance
        return int(on.sum()) - int((z_ - zp > tolerance).sum()), on

    best, best_score = None, -np.inf
    for _ in range(int(iterations)):
        tri = rng.choice(As.shape[0], size=3, replace=False)
        try:
            p = np.linalg.solve(As[tri], 1.0 / zs[tri])
        except np.linalg.LinAlgError:  # collinear pixels
            continue
        s, _ = score(p, As, zs)
        if s > best_score:
            best, best_score = p, s
    if best is None:
        return None
    _, on = score(best, A, z)
    if on.sum() < max(3, min_support * u.size):
        return None
    p, *_ = np.linalg.lstsq(A[on], 1.0 / z[on], rcond=None)
    return p


def support_plane_depth(depth: np.ndarray, **fit_kwargs) -> np.ndarray | None:
    """H×W float32 depth (metres) of :func:`fit_support_plane`'s plane at every pixel, or None without a plane.

    Where the plane would lie behind the camera or at the horizon (inverse depth ≤ 0.01 /m) it reads 100 m.
    """
    p = fit_support_plane(depth, **fit_kwargs)
    if p is None:
        return None
    H, W = np.asarray(depth).shape[:2]
    vv, uu = np.mgrid[0:H, 0:W]
    inv = p[0] * uu + p[1] * vv + p[2]
    return (1.0 / np.maximum(inv, 0.01)).astype(np.float32)


def normalize_rgbd(rgb: np.ndarray, depth: np.ndarray, norm: str | None = INPUT_NORM) -> np.ndarray:
    """The network input for one image.

    Args:
        rgb: H×W×3 uint8 RGB.
        depth: H×W float32 metres (0 or NaN = invalid; inpainted here).
        norm: :data:`INPUT_NORM` (depth minus its mean) or :data:`INPUT_NORM_TABLE` (depth minus the supporting
            plane's depth, fitted on the valid pixels before inpainting; the mean when no plane is found);
            None = :data:`INPUT_NORM`.

    Returns:
        4×H×W float32: (depth − reference, clipped to ±1), (rgb/255 − mean) for r, g, b.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be H×W×3, got shape {rgb.shape}")
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"depth shape {depth.shape} differs from rgb shape {rgb.shape[:2]}")
    norm = known_input_norm(norm)
    d = inpaint_depth(depth)
    ref = support_plane_depth(depth) if norm == INPUT_NORM_TABLE else None
    d = np.clip(d - (d.mean() if ref is None else ref), -1.0, 1.0)
    c = rgb.astype(np.float32) / 255.0
    c -= c.mean()
    return np.concatenate([d[None], c.transpose(2, 0, 1)], axis=0).astype(np.float32)


def resize_depth(depth: np.ndarray, out_shape: tuple[int, int]) -> np.ndarray:
    """Resize an H×W depth map (metres; 0, NaN, inf, negative = invalid) to ``out_shape`` (H', W') ignoring holes.

    Depth × validity and validity are resized alike (area average when shrinking in both axes, bilinear
    otherwise); a destination pixel is their ratio where at least half of its source weight was valid, else 0.
    Returns H'×W' float32 metres, 0 = invalid.
    """
    import cv2

    H, W = int(out_shape[0]), int(out_shape[1])
    d = np.asarray(depth, np.float32)
    interp = cv2.INTER_AREA if H <= d.shape[0] and W <= d.shape[1] else cv2.INTER_LINEAR
    ok_src = np.isfinite(d) & (d > 0)
    valid = ok_src.astype(np.float32)
    num = cv2.resize(np.where(ok_src, d, np.float32(0.0)).astype(np.float32), (W, H), interpolation=interp)
    den = cv2.resize(valid, (W, H), interpolation=interp)
    out = np.zeros((H, W), np.float32)
    ok = den >= 0.5
    out[ok] = num[ok] / den[ok]
    return out


def crop_padded(img: np.ndarray, box: Box) -> np.ndarray:
    """The ``box`` (x0, y0, w, h) of an H×W(×C) image as a new h×w(×C) array; pixels outside the image are 0."""
    x0, y0, w, h = (int(v) for v in box)
    H, W = img.shape[:2]
    out = np.zeros((h, w) + img.shape[2:], img.dtype)
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + w, W), min(y0 + h, H)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = img[sy0:sy1, sx0:sx1]
    return out


def crop_resize_rgbd(rgb: np.ndarray, depth: np.ndarray, box: Box, out_shape: tuple[int, int]
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Crop ``box`` (x0, y0, w, h; may extend past the image) and resize it to ``out_shape`` (H', W').

    Args:
        rgb: H×W×3 uint8 RGB.
        depth: H×W depth, metres (0/NaN = invalid).
        box: the integer crop box; outside the image: black colour, invalid depth.
        out_shape: (H', W') of the result; equal to (h, w) means crop (and pad) only.

    Returns:
        (H'×W'×3 uint8 RGB, H'×W' float32 depth with 0 = invalid). The map from original to new pixels is
        ``x' = (x − x0 + 0.5)·W'/w − 0.5`` (and likewise for y): OpenCV's pixel-centre convention.
    """
    import cv2

    _, _, w, h = (int(v) for v in box)
    Ho, Wo = int(out_shape[0]), int(out_shape[1])
    c = crop_padded(np.asarray(rgb), box)
    d = crop_padded(np.asarray(depth, np.float32), box)
    if (Ho, Wo) == (h, w):
        d = d.copy()
        d[~(np.isfinite(d) & (d > 0))] = 0.0
        return c, d
    interp = cv2.INTER_AREA if (Ho <= h and Wo <= w) else cv2.INTER_LINEAR
    return cv2.resize(c, (Wo, Ho), interpolation=interp), resize_depth(d, (Ho, Wo))


def prepare_input(rgb: np.ndarray, depth: np.ndarray, box: Box, out_shape: tuple[int, int],
                  norm: str | None = INPUT_NORM) -> np.ndarray:
    """The 4×H'×W' float32 network input of a crop: :func:`crop_resize_rgbd`, then :func:`normalize_rgbd` by
    ``norm``."""
    return normalize_rgbd(*crop_resize_rgbd(rgb, depth, box, out_shape), norm=norm)
