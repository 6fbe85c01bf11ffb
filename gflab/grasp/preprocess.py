"""Model-input preparation shared by training, evaluation and the run-time predictor.

One function, :func:`normalize_rgbd`, turns an RGB image and a depth image (metres) into the 4×H×W float32
network input, so that camera depth is normalised exactly as training depth was (a known pitfall when they differ):

1. depth holes (0 / NaN / negative) are inpainted with OpenCV's Navier–Stokes inpainting (after scaling the valid
   range to 8-bit-friendly values, the usual approach of the field's code);
2. depth: minus its mean, clipped to [-1, 1] (metres);
3. RGB: divided by 255, minus its global mean;
4. channel order (depth, r, g, b).

The identifier :data:`INPUT_NORM` is stored in every checkpoint config; the predictor refuses checkpoints trained
with another normalisation.
"""

from __future__ import annotations

import numpy as np

INPUT_NORM = "gflab-v1:depth-inpaint-minus-mean-clip1,rgb-div255-minus-mean,order-DRGB"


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


def normalize_rgbd(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The network input for one image.

    Args:
        rgb: H×W×3 uint8 RGB.
        depth: H×W float32 metres (0 or NaN = invalid; inpainted here).

    Returns:
        4×H×W float32: (depth − mean, clipped to ±1), (rgb/255 − mean) for r, g, b.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be H×W×3, got shape {rgb.shape}")
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"depth shape {depth.shape} differs from rgb shape {rgb.shape[:2]}")
    d = inpaint_depth(depth)
    d = np.clip(d - d.mean(), -1.0, 1.0)
    c = rgb.astype(np.float32) / 255.0
    c -= c.mean()
    return np.concatenate([d[None], c.transpose(2, 0, 1)], axis=0).astype(np.float32)
