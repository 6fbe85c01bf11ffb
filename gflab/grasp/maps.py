"""Grasp maps: encode ground-truth rectangles into the four pixel-wise targets, decode predictions into grasps.

The four maps (all H×W float32, in the pixels of the model input):

- ``quality``: 1 inside the grasp region of some ground-truth rectangle, 0 elsewhere;
- ``cos`` / ``sin``: cos 2θ and sin 2θ of the rectangle's opening angle θ (0 outside rectangles);
  the doubled angle makes θ and θ+π the same point;
- ``width``: opening width in pixels divided by the width normaliser, clipped to [0, 1].

Encoding policy (as GG-CNN / GR-ConvNet): each rectangle marks its *centre third along the opening axis* by its full
jaw size, i.e. the rectangle ``Grasp2D(center, angle, width / 3, jaw)``; where rectangles overlap the one drawn last
wins (rectangles are drawn in file order). Encoding and decoding share ONE width normaliser, carried in every
checkpoint's config as ``width_norm``; a mismatch between training and decoding is a known pitfall of the field.

Decoding policy: the quality map is smoothed with a Gaussian (σ = ``sigma`` px), the angle comes from
``0.5·atan2(sin, cos)`` of the Gaussian-smoothed sin/cos maps, the width from the smoothed width map (σ = 1 px);
peaks are local maxima of the smoothed quality above ``threshold``, greedily suppressed within ``min_distance`` px
of a better peak, ranked by quality and cut at ``top_k``. The decoded jaw size is half the opening width (the
field's convention; maps do not predict it).

Pure numpy/scipy/OpenCV; no torch.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from gflab.types import Grasp2D

DEFAULT_WIDTH_NORM = 100.0
"""Default width normaliser in pixels of a 224×224 model input (opening widths above it are clipped)."""

MAP_KEYS = ("quality", "cos", "sin", "width")


def grasp_region(grasp: Grasp2D) -> Grasp2D:
    """The part of a rectangle marked positive in the quality map: its centre third along the opening axis."""
    return Grasp2D(grasp.center, grasp.angle, grasp.width / 3.0, grasp.jaw, grasp.quality)


def encode_grasps(grasps: list[Grasp2D], shape: tuple[int, int], width_norm: float = DEFAULT_WIDTH_NORM
                  ) -> dict[str, np.ndarray]:
    """Rasterise ground-truth grasps into the four target maps.

    Args:
        grasps: ground-truth rectangles in the pixels of the target image.
        shape: (H, W) of the maps.
        width_norm: width normaliser, pixels (the same value must be used by :func:`decode_maps`).

    Returns:
        dict with "quality", "cos", "sin", "width", each (H, W) float32.
    """
    import cv2

    if width_norm <= 0:
        raise ValueError(f"width_norm must be positive, got {width_norm}")
    H, W = int(shape[0]), int(shape[1])
    q = np.zeros((H, W), np.float32)
    c = np.zeros((H, W), np.float32)
    s = np.zeros((H, W), np.float32)
    w = np.zeros((H, W), np.float32)
    for g in grasps:
        region = grasp_region(g)
        poly = np.round(region.corners()).astype(np.int32).reshape(-1, 1, 2)
        mask = np.zeros((H, W), np.uint8)
        cv2.fillPoly(mask, [poly], 1)
        if not mask.any():  # sub-pixel region: mark the centre pixel if it is inside the image
            x, y = int(round(g.center[0])), int(round(g.center[1]))
            if 0 <= x < W and 0 <= y < H:
                mask[y, x] = 1
        m = mask.astype(bool)
        q[m] = 1.0
        c[m] = math.cos(2.0 * g.angle)
        s[m] = math.sin(2.0 * g.angle)
        w[m] = min(max(g.width / width_norm, 0.0), 1.0)
    return {"quality": q, "cos": c, "sin": s, "width": w}


def maps_to_angle(cos2: np.ndarray, sin2: np.ndarray) -> np.ndarray:
    """Angle map (rad, in [-pi/2, pi/2]) from cos 2θ / sin 2θ maps."""
    return 0.5 * np.arctan2(sin2, cos2)


def smooth_maps(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray, sigma: float = 2.0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed (quality, angle rad, width normalised) maps used for peak picking (all H×W float32)."""
    from scipy.ndimage import gaussian_filter

    quality = np.asarray(quality, np.float32)
    if sigma > 0:
        q = gaussian_filter(quality, sigma)
        c = gaussian_filter(np.asarray(cos2, np.float32), sigma)
        s = gaussian_filter(np.asarray(sin2, np.float32), sigma)
        w = gaussian_filter(np.asarray(width, np.float32), 1.0)
    else:
        q, c, s, w = quality, np.asarray(cos2), np.asarray(sin2), np.asarray(width)
    return q, maps_to_angle(c, s).astype(np.float32), w


def find_peaks(q: np.ndarray, min_distance: int = 5, threshold: float = 0.1, top_k: int = 5) -> list[tuple[int, int]]:
    """Local maxima of a map as (row, col), best first.

    A pixel is a candidate when it equals the maximum of its (2·min_distance+1)² neighbourhood and exceeds
    ``threshold``; candidates are then taken greedily by value, skipping any within ``min_distance`` px
    (Euclidean) of one already taken, until ``top_k``.
    """
    from scipy.ndimage import maximum_filter

    q = np.asarray(q, np.float32)
    size = 2 * max(int(min_distance), 0) + 1
    local_max = maximum_filter(q, size=size, mode="nearest")
    cand = np.argwhere((q >= local_max) & (q > threshold))
    if len(cand) == 0:
        return []
    order = np.argsort(-q[cand[:, 0], cand[:, 1]], kind="stable")
    taken: list[tuple[int, int]] = []
    for r, col in cand[order]:
        if all((r - tr) ** 2 + (col - tc) ** 2 > min_distance ** 2 for tr, tc in taken):
            taken.append((int(r), int(col)))
            if len(taken) >= top_k:
                break
    return taken


def decode_maps(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray,
                width_norm: float = DEFAULT_WIDTH_NORM, top_k: int = 5, threshold: float = 0.1,
                min_distance: int = 5, sigma: float = 2.0) -> list[Grasp2D]:
    """Decode predicted maps (H×W each, model-input pixels) into ranked grasps.

    Args:
        quality, cos2, sin2, width: raw predicted maps (width normalised by ``width_norm``).
        width_norm: the normaliser the model was trained with, pixels.
        top_k: maximum number of grasps.
        threshold: minimum smoothed quality of a peak (use 0 for "always return the best pixel").
        min_distance: minimum distance between two returned peaks, pixels.
        sigma: Gaussian smoothing of quality and angle maps, pixels (0 = none).

    Returns:
        grasps sorted by quality (best first), centres at pixel centres of the model input; jaw = width / 2.
    """
    q, ang, w = smooth_maps(quality, cos2, sin2, width, sigma)
    peaks = find_peaks(q, min_distance=min_distance, threshold=threshold, top_k=top_k)
    if not peaks and threshold <= 0:
        r, col = np.unravel_index(int(np.argmax(q)), q.shape)
        peaks = [(int(r), int(col))]
    return _grasps_at(q, ang, w, peaks, width_norm, min_distance)


def decode_objects(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray,
                   masks: Sequence[np.ndarray], width_norm: float = DEFAULT_WIDTH_NORM, top_k: int = 2,
                   threshold: float = 0.1, min_distance: int = 5, sigma: float = 2.0) -> list[list[Grasp2D]]:
    """:func:`decode_maps` inside each of ``masks`` (H×W bool each, model-input pixels; e.g. one object's pixels):
    per mask, the best ``top_k`` peaks of the smoothed quality within it (a peak may sit on the mask's edge when the
    quality rises beyond it). The maps are smoothed once for all masks."""
    q, ang, w = smooth_maps(quality, cos2, sin2, width, sigma)
    return [_grasps_at(q, ang, w, find_peaks(np.where(m, q, 0.0), min_distance=min_distance, threshold=threshold,
                                             top_k=top_k), width_norm, min_distance) for m in masks]


def _grasps_at(q: np.ndarray, ang: np.ndarray, w: np.ndarray, peaks: Sequence[tuple[int, int]], width_norm: float,
               min_distance: int) -> list[Grasp2D]:
    """The grasps at ``peaks`` (row, col) of the smoothed maps, each centre refined to sub-pixel."""
    out = []
    for r, col in peaks:
        y, x = refine_peak(q, (r, col), radius=max(int(min_distance), 2))
        ri, ci = int(round(y)), int(round(x))
        wpx = float(max(w[ri, ci], 0.0) * width_norm)
        out.append(Grasp2D((x, y), float(ang[ri, ci]), wpx, wpx / 2.0, float(q[r, col])))
    return out


def refine_peak(q: np.ndarray, peak: tuple[int, int], radius: int = 5, rel: float = 0.95) -> tuple[float, float]:
    """Sub-pixel centre (row, col) of a peak: the quality-weighted centroid of its plateau.

    The plateau is the connected set of pixels within ``radius`` of the peak whose value is at least ``rel`` times
    the peak value; on a flat-topped peak (e.g. an encoded ground-truth region) this is the region's centre instead
    of an arbitrary pixel of the flat top.
    """
    from scipy.ndimage import label

    r, c = peak
    r0, r1 = max(r - radius, 0), min(r + radius + 1, q.shape[0])
    c0, c1 = max(c - radius, 0), min(c + radius + 1, q.shape[1])
    win = q[r0:r1, c0:c1]
    peak_val = float(q[r, c])
    if peak_val <= 0:
        return float(r), float(c)
    lab, _ = label(win >= rel * peak_val)
    sel = lab == lab[r - r0, c - c0]
    ys, xs = np.nonzero(sel)
    wts = win[sel].astype(np.float64)
    return float(r0 + (ys * wts).sum() / wts.sum()), float(c0 + (xs * wts).sum() / wts.sum())
