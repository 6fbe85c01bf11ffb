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
2. depth: minus its mean, clipped to [-1, 1] (metres);
3. RGB: divided by 255, minus its global mean;
4. channel order (depth, r, g, b).

The identifier :data:`INPUT_NORM` is stored in every checkpoint config as ``"input_norm"``; loading, evaluation and
the predictor refuse checkpoints trained with another normalisation (:func:`check_input_norm`).
"""

from __future__ import annotations

import numpy as np

Box = tuple[int, int, int, int]
"""(x0, y0, w, h) integer pixel box: columns x0 .. x0+w-1, rows y0 .. y0+h-1."""

INPUT_NORM = "gflab-v1:depth-inpaint-minus-mean-clip1,rgb-div255-minus-mean,order-DRGB"
#: Input normalisations of experiments removed from gflab (the prefix of their identifier), and what to tell the
#: owner of such a checkpoint.
REMOVED_INPUT_NORMS = {"gflab-v2": "made with the table depth reference, removed from gflab (see docs/RESULTS.md)"}


def check_input_norm(config: dict | None) -> None:
    """Check that a checkpoint config's ``"input_norm"`` (absent = :data:`INPUT_NORM`) is the one gflab prepares.

    Raises:
        ValueError: one line naming the problem (a removed experiment's identifier, or an unknown one); callers that
            know the file prefix its name.
    """
    norm = (config or {}).get("input_norm") or INPUT_NORM
    if norm == INPUT_NORM:
        return
    removed = REMOVED_INPUT_NORMS.get(str(norm).split(":")[0])
    if removed:
        raise ValueError(f"{removed}; retrain it with this gflab, or use a gflab from before the removal")
    raise ValueError(f"model was trained with input normalisation {norm!r}, but this gflab prepares inputs as "
                     f"{INPUT_NORM!r}; retrain or use a matching gflab version")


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


def prepare_input(rgb: np.ndarray, depth: np.ndarray, box: Box, out_shape: tuple[int, int]) -> np.ndarray:
    """The 4×H'×W' float32 network input of a crop: :func:`crop_resize_rgbd` then :func:`normalize_rgbd`."""
    return normalize_rgbd(*crop_resize_rgbd(rgb, depth, box, out_shape))
