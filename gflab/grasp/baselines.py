"""Parameter-free floors every accuracy table shows next to the learned models.

- ``geometric``: segment what stands above the background in the depth image (a quadratic surface fitted
  robustly to the depth: the table or the Jacquard background), and grasp every segment at its centroid across its
  minor axis (image moments), the opening its extent along that axis. A learned detector that does not beat this
  rule is not worth its weights.
- ``center_guess``: a blind guess at the image centre, closing horizontally, 1/4 of the image wide. It scores well
  only where the camera is aimed at the object: it measures how easy a test set is.

Both are registered models (:mod:`gflab.grasp.registry`): B×C×H×W model input (:mod:`gflab.grasp.preprocess`,
channel 0 = depth minus its mean, metres) to the four raw maps, so evaluation and the predictor treat them as any
network. They have no parameters and no checkpoint; :func:`baseline_config` is their config.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from gflab.grasp.baseline_names import BASELINES, is_baseline_name  # noqa: F401  (re-exported)
from gflab.grasp.maps import DEFAULT_WIDTH_NORM
from gflab.grasp.registry import register_model



def baseline_config(name: str, size: int = 224) -> dict[str, Any]:
    """The checkpoint-like config of a baseline (what evaluation and the predictor read)."""
    from gflab.grasp.preprocess import INPUT_NORM

    return {"model": name, "in_chans": 4, "model_kwargs": {}, "width_norm": DEFAULT_WIDTH_NORM,
            "input_norm": INPUT_NORM, "size": int(size), "parameter_free": True}


def load_baseline(name: str) -> tuple[nn.Module, dict[str, Any]]:
    """A baseline and its config, as :func:`gflab.grasp.checkpoint.load_checkpoint` returns a network and its config.

    Raises: GflabError when ``name`` is not a parameter-free baseline.
    """
    from gflab.errors import GflabError
    from gflab.grasp.registry import create_model

    model = create_model(name)
    if not is_parameter_free(model):
        raise GflabError(f"model {name!r} has weights to learn: evaluate a checkpoint of it with --weights")
    return model, baseline_config(name)


def is_parameter_free(model: nn.Module) -> bool:
    """True for the models of this module (nothing to load or train)."""
    return not any(True for _ in model.parameters())


def _blob(shape: tuple[int, int], cx: float, cy: float, sigma: float) -> np.ndarray:
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    return np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * sigma**2)).astype(np.float32)


def foreground_mask(depth: np.ndarray, height: float = 0.01, iterations: int = 4) -> np.ndarray:
    """Pixels at least ``height`` m nearer the camera than the background surface.

    The background is a quadratic surface in pixel coordinates (a plane seen in perspective, or a flat backdrop),
    fitted by least squares to the pixels not already found in front of it, ``iterations`` times.

    Args:
        depth: H×W depth, metres (any offset; NaN or 0 offsets do not matter for a mean-subtracted input).
    Returns:
        H×W bool.
    """
    h, w = depth.shape
    yy, xx = np.mgrid[0:h, 0:w]
    u, v = (xx / max(w - 1, 1) - 0.5).ravel(), (yy / max(h - 1, 1) - 0.5).ravel()
    A = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], 1)
    d = depth.astype(np.float64).ravel()
    ok = np.isfinite(d)
    bg = ok.copy()
    res = np.zeros_like(d)
    step = max(1, (h * w) // 6000)
    for _ in range(iterations):
        sel = np.flatnonzero(bg)[::step]
        if len(sel) < 6:
            break
        coef, *_ = np.linalg.lstsq(A[sel], d[sel], rcond=None)
        res = d - A @ coef
        bg = ok & (res > -height / 2)
    fg = ok & (res < -height)
    return fg.reshape(h, w)


def geometric_grasps(depth: np.ndarray, height: float = 0.01, min_area_frac: float = 0.002,
                     max_width_frac: float = 0.22) -> list[tuple[float, float, float, float, float]]:
    """Grasps of the geometric rule on one depth image: ``(cx, cy, angle_rad, width_px, score)`` per segment.

    Segments: connected parts of :func:`foreground_mask` (after a 3×3 opening) covering at least ``min_area_frac``
    of the image. ``angle`` is the closing direction in image coordinates (x right, y down), the minor axis of the
    segment; ``width`` its extent along that axis plus 10 %; ``score`` grows with the segment's area (bigger
    segments are more likely the object and less likely noise) and is in (0, 1], ten times lower for a segment
    wider than ``max_width_frac`` of the image (the gripper's 66 mm stroke over the 0.28-0.45 m the views cover).
    """
    import cv2

    fg = foreground_mask(depth, height).astype(np.uint8)
    fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, lab, stats, cent = cv2.connectedComponentsWithStats(fg, connectivity=8)
    min_area = min_area_frac * depth.size
    out = []
    areas = stats[1:, cv2.CC_STAT_AREA] if n > 1 else np.zeros(0)
    amax = float(areas.max()) if len(areas) else 1.0
    for k in range(1, n):
        area = float(stats[k, cv2.CC_STAT_AREA])
        if area < min_area:
            continue
        ys, xs = np.nonzero(lab == k)
        pts = np.stack([xs, ys], 1).astype(np.float64)
        c = pts.mean(axis=0)
        cov = np.cov((pts - c).T)
        evals, evecs = np.linalg.eigh(cov)
        minor = evecs[:, 0]
        proj = (pts - c) @ minor
        width = float(proj.max() - proj.min()) * 1.1 + 2.0
        fits = width <= max_width_frac * max(depth.shape)
        out.append((float(c[0]), float(c[1]), math.atan2(minor[1], minor[0]), width,
                    (area / amax) * (1.0 if fits else 0.1)))
    out.sort(key=lambda g: -g[4])
    return out


class _MapRule(nn.Module):
    """A parameter-free rule drawing the four maps: ``width_norm`` (pixels) as the checkpoints', ``sigma`` the
    quality blob's radius (model pixels)."""

    def __init__(self, in_chans: int = 4, width_norm: float = DEFAULT_WIDTH_NORM, sigma: float = 3.0) -> None:
        super().__init__()
        self.in_chans, self.width_norm, self.sigma = in_chans, float(width_norm), float(sigma)


class GeometricBaseline(_MapRule):
    """The ``geometric`` rule as a model (see the module docstring); no parameters."""

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        B, _, H, W = x.shape
        maps = {k: np.zeros((B, 1, H, W), np.float32) for k in ("quality", "cos", "sin", "width")}
        for b in range(B):
            d = x[b, 0].detach().float().cpu().numpy()
            grasps = geometric_grasps(d)
            own = np.full((H, W), -1.0, np.float32)  # which grasp's angle/width a pixel carries: the strongest
            for cx, cy, ang, w, score in grasps:
                blob = score * _blob((H, W), cx, cy, self.sigma)
                take = blob > own
                own = np.where(take, blob, own)
                maps["quality"][b, 0] = np.maximum(maps["quality"][b, 0], blob)
                maps["cos"][b, 0][take] = math.cos(2 * ang)
                maps["sin"][b, 0][take] = math.sin(2 * ang)
                maps["width"][b, 0][take] = w / self.width_norm
        return {k: torch.from_numpy(v) for k, v in maps.items()}


class CenterGuess(_MapRule):
    """The ``center_guess`` floor: one grasp at the image centre, closing along x, a quarter of the image wide."""

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        B, _, H, W = x.shape
        q = torch.from_numpy(_blob((H, W), (W - 1) / 2, (H - 1) / 2, self.sigma))
        ones = torch.ones(B, 1, H, W)
        return {"quality": q.expand(B, 1, H, W).clone(), "cos": ones.clone(), "sin": torch.zeros(B, 1, H, W),
                "width": ones * (W / 4.0 / self.width_norm)}


@register_model
def geometric(in_chans: int = 4, **kwargs) -> nn.Module:
    """Depth segmentation above the background, centroid and minor axis per segment (no parameters)."""
    return GeometricBaseline(in_chans=in_chans, **kwargs)


@register_model
def center_guess(in_chans: int = 4, **kwargs) -> nn.Module:
    """A blind grasp at the image centre (no parameters): how easy a test set is."""
    return CenterGuess(in_chans=in_chans, **kwargs)
