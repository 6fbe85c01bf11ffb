"""Training-time augmentation: arbitrary rotation, zoom, random crop (translation) and flips.

FOR TRAINING ONLY — validation and test views are made by :func:`gflab.data.dataset.eval_view`, which never
augments and never looks at the ground-truth grasps.

All four operations are composed into ONE 2×3 affine map (see :mod:`gflab.data.common` for the pixel
convention) that moves the RGB, the depth (validity-aware, no zeros blended into valid depths), the mask
(nearest) and the grasp rectangles (centre as a point; opening axis and jaw as vectors) together, with a single
``cv2.warpAffine`` per image. About the output centre the map is::

    x_out = c_out + zoom · R(angle) · F · (x_in − c_in) + shift

with F the flips (diag(±1, ±1)), R a rotation turning +x towards +y (clockwise on screen, the sign of gflab's
grasp angle, so a grasp's angle grows by ``angle``), and ``shift`` the random-crop offset in output pixels.
Outside the source, RGB and depth continue the border ("replicate": the table goes on), the mask is False.
Grasps whose centre leaves the output are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gflab.data.common import GraspSample, warp_sample


@dataclass(frozen=True)
class AugmentParams:
    """One draw of the augmentation.

    Attributes:
        angle: rotation, rad (positive turns +x towards +y, i.e. clockwise on screen).
        zoom: scale factor (> 1 zooms in).
        shift: (dx, dy) translation of the crop window, output pixels.
        flip_h: mirror left-right (before the rotation).
        flip_v: mirror top-bottom (before the rotation).
    """

    angle: float = 0.0
    zoom: float = 1.0
    shift: tuple[float, float] = (0.0, 0.0)
    flip_h: bool = False
    flip_v: bool = False


def sample_params(rng: np.random.Generator, out_shape: tuple[int, int], rotate: bool = True,
                  zoom: tuple[float, float] | None = (0.8, 1.2), crop: float = 0.1, flip: bool = True
                  ) -> AugmentParams:
    """Draw augmentation parameters.

    Args:
        rng: numpy Generator (the only source of randomness).
        out_shape: (H, W) of the output, for the crop offset.
        rotate: uniform rotation in [-pi, pi) when True, none otherwise.
        zoom: (min, max) uniform zoom factor, or None for no zoom.
        crop: random-crop offset, uniform in ±crop·(W, H) output pixels (0 = centred).
        flip: independent horizontal and vertical flips, each with probability 0.5.
    """
    H, W = out_shape
    angle = float(rng.uniform(-math.pi, math.pi)) if rotate else 0.0
    z = float(rng.uniform(zoom[0], zoom[1])) if zoom is not None else 1.0
    shift = (float(rng.uniform(-crop, crop) * W), float(rng.uniform(-crop, crop) * H)) if crop > 0 else (0.0, 0.0)
    fh, fv = (bool(rng.random() < 0.5), bool(rng.random() < 0.5)) if flip else (False, False)
    return AugmentParams(angle, z, shift, fh, fv)


def affine_from_params(p: AugmentParams, in_shape: tuple[int, int], out_shape: tuple[int, int] | None = None,
                       base_scale: float = 1.0) -> np.ndarray:
    """The 2×3 map (input pixels → output pixels) of ``p``; ``base_scale`` multiplies the zoom (e.g. the
    resize from a working resolution to the model size)."""
    out_shape = in_shape if out_shape is None else out_shape
    c_in = np.array([(in_shape[1] - 1) / 2.0, (in_shape[0] - 1) / 2.0])
    c_out = np.array([(out_shape[1] - 1) / 2.0, (out_shape[0] - 1) / 2.0])
    F = np.diag([-1.0 if p.flip_h else 1.0, -1.0 if p.flip_v else 1.0])
    c, s = math.cos(p.angle), math.sin(p.angle)
    R = np.array([[c, -s], [s, c]])
    A = (p.zoom * base_scale) * (R @ F)
    t = c_out + np.asarray(p.shift, float) - A @ c_in
    return np.concatenate([A, t[:, None]], axis=1)


def apply_params(sample: GraspSample, p: AugmentParams, out_shape: tuple[int, int] | None = None,
                 base_scale: float = 1.0, border: str = "replicate") -> GraspSample:
    """Apply fixed augmentation parameters to a sample (images and grasps together)."""
    out_shape = sample.shape if out_shape is None else tuple(out_shape)
    M = affine_from_params(p, sample.shape, out_shape, base_scale)
    return warp_sample(sample, M, out_shape, border=border)


def augment(sample: GraspSample, rng: np.random.Generator, rotate: bool = True,
            zoom: tuple[float, float] | None = (0.8, 1.2), crop: float = 0.1, flip: bool = True,
            out_shape: tuple[int, int] | None = None, base_scale: float = 1.0) -> GraspSample:
    """A randomly rotated, zoomed, cropped and flipped copy of a training sample.

    Args:
        sample: the source sample (not modified).
        rng: numpy Generator; the result depends only on it and the arguments.
        rotate, zoom, crop, flip: see :func:`sample_params`.
        out_shape: (H, W) of the output (default: the input's); ``base_scale`` scales input to output
            pixels on top of the zoom, so a resize to the model size can share the single warp.

    Returns:
        a new GraspSample with warped rgb/depth/mask and the transformed grasps whose centre stays inside.
    """
    out_shape = sample.shape if out_shape is None else tuple(out_shape)
    p = sample_params(rng, out_shape, rotate=rotate, zoom=zoom, crop=crop, flip=flip)
    return apply_params(sample, p, out_shape, base_scale)
