"""The rectangle metric of grasp detection.

A predicted grasp is correct when some ground-truth rectangle has an angle difference of at most 30° (modulo 180°)
AND an IoU above 0.25 with it. The IoU is exact polygon intersection over union (shapely) by default;
``mode="raster"`` rasterises both rectangles on the pixel grid (as the field's reference code does with
skimage polygons) for parity with published numbers.
"""

from __future__ import annotations

import math
from typing import Iterable, Literal

import numpy as np

from gflab.types import Grasp2D

ANGLE_THRESHOLD_RAD = math.pi / 6.0
IOU_THRESHOLD = 0.25
IoUMode = Literal["polygon", "raster"]


def angle_difference(a: float, b: float) -> float:
    """Smallest difference (rad, in [0, pi/2]) between two grasp angles, modulo pi."""
    d = (a - b + math.pi / 2.0) % math.pi - math.pi / 2.0
    return abs(d)


def _polygon_iou(a: Grasp2D, b: Grasp2D) -> float:
    from shapely.geometry import Polygon

    pa, pb = Polygon(a.corners()), Polygon(b.corners())
    if not (pa.is_valid and pb.is_valid) or pa.area <= 0 or pb.area <= 0:
        return 0.0
    inter = pa.intersection(pb).area
    union = pa.area + pb.area - inter
    return float(inter / union) if union > 0 else 0.0


def _raster_mask(g: Grasp2D, origin: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    import cv2

    mask = np.zeros(shape, np.uint8)
    poly = np.round(g.corners() - origin).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(mask, [poly], 1)
    return mask.astype(bool)


def _raster_iou(a: Grasp2D, b: Grasp2D) -> float:
    pts = np.concatenate([a.corners(), b.corners()])
    origin = np.floor(pts.min(axis=0)) - 1
    extent = np.ceil(pts.max(axis=0) - origin) + 2
    shape = (int(extent[1]), int(extent[0]))
    ma, mb = _raster_mask(a, origin, shape), _raster_mask(b, origin, shape)
    union = np.logical_or(ma, mb).sum()
    return float(np.logical_and(ma, mb).sum() / union) if union else 0.0


def grasp_iou(a: Grasp2D, b: Grasp2D, mode: IoUMode = "polygon") -> float:
    """Intersection over union of two grasp rectangles (exact polygons, or pixel rasters)."""
    if mode == "polygon":
        return _polygon_iou(a, b)
    if mode == "raster":
        return _raster_iou(a, b)
    raise ValueError(f"unknown IoU mode {mode!r}; use 'polygon' or 'raster'")


def grasp_matches(pred: Grasp2D, ground_truth: Iterable[Grasp2D], angle_threshold: float = ANGLE_THRESHOLD_RAD,
                  iou_threshold: float = IOU_THRESHOLD, mode: IoUMode = "polygon") -> bool:
    """True when ``pred`` matches at least one ground-truth rectangle under the rectangle metric."""
    for gt in ground_truth:
        if angle_difference(pred.angle, gt.angle) <= angle_threshold + 1e-12 and \
                grasp_iou(pred, gt, mode) > iou_threshold:
            return True
    return False
