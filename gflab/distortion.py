"""Undo a colour camera's lens distortion on a capture's aligned colour and depth images.

gflab's geometry is pinhole everywhere (:class:`gflab.types.CameraIntrinsics`). A capture whose ``camera.json``
carries ``"distortion": {"model": ..., "coeffs": [5 numbers]}`` is brought to that model at load: each pixel
``(u, v)`` of the output is the pinhole image of the ray ``((u - cx) / fx, (v - cy) / fy, 1)``, sampled from the
input where the lens put that ray. The intrinsics stay as they are (same ``fx, fy, cx, cy``, same size). Colour is
sampled bilinearly; depth (aligned to colour, so on the same pixel grid) nearest-neighbour, so no depth value is
invented between a foreground and a background surface. Depth is the z coordinate of each point, which does not
change when the pixel it lands on moves. Output pixels whose source lies outside the input are 0 (black, invalid
depth).

Models (the names and coefficient conventions of librealsense's ``rs2_distortion``; ``x, y`` normalised image
coordinates, ``r² = x² + y²``):

``none``
    nothing to undo.
``brown_conrady``
    OpenCV's model, coefficients ``[k1, k2, p1, p2, k3]`` mapping an undistorted point to where the lens images it.
``modified_brown_conrady``
    librealsense's variant: the tangential terms are applied to the radially distorted point (same coefficients).
``inverse_brown_conrady``
    the coefficients are the ones librealsense *deprojects* with (pixel -> ray, by iterating); its projection of a
    ray (``rs2_project_point_to_pixel``, librealsense 2.59) is the modified Brown–Conrady formula above, and so is
    the forward mapping used here: the result agrees with both of librealsense's functions.
``kannala_brandt4``
    the fisheye model, ``θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`` with ``coeffs = [k1, k2, k3, k4, 0]``.

Any other model (``ftheta`` for example) is refused with its name. All-zero coefficients need nothing: the inputs
are returned as they are (the usual case for RealSense colour streams).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gflab.errors import CaptureError
from gflab.types import CameraIntrinsics

#: The models :func:`undistort_capture_arrays` can undo.
SUPPORTED_MODELS: tuple[str, ...] = ("none", "brown_conrady", "modified_brown_conrady", "inverse_brown_conrady",
                                     "kannala_brandt4")

__all__ = ["SUPPORTED_MODELS", "check_distortion", "distortion_map", "undistort_capture_arrays"]


def check_distortion(model: str, coeffs: Sequence[float], where: str = "distortion") -> tuple[str, np.ndarray]:
    """Validate a distortion model and its coefficients; returns ``(model, coeffs (5,) float64)``.

    Raises:
        CaptureError: an unknown model (named), not exactly 5 finite coefficients.
    """
    name = str(model).strip().lower()
    if name.startswith("distortion."):  # str(rs.distortion.brown_conrady)
        name = name[len("distortion."):]
    if name not in SUPPORTED_MODELS:
        raise CaptureError(f"{where}: lens distortion model {model!r} cannot be undone by gflab "
                           f"(supported: {', '.join(SUPPORTED_MODELS)})")
    try:
        c = np.asarray(coeffs, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise CaptureError(f"{where}: distortion coefficients must be 5 numbers, got {coeffs!r}") from None
    if c.shape != (5,) or not np.all(np.isfinite(c)):
        raise CaptureError(f"{where}: distortion coefficients must be 5 finite numbers, got {list(np.ravel(coeffs))}")
    return name, c


def _brown_conrady(x: np.ndarray, y: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV / librealsense Brown–Conrady: undistorted normalised point -> distorted."""
    k1, k2, p1, p2, k3 = c
    r2 = x * x + y * y
    f = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
    xd = x * f + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * f + 2.0 * p2 * x * y + p1 * (r2 + 2.0 * y * y)
    return xd, yd


def _modified_brown_conrady(x: np.ndarray, y: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """librealsense's modified Brown–Conrady: tangential terms on the radially distorted point."""
    k1, k2, p1, p2, k3 = c
    r2 = x * x + y * y
    f = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
    xr, yr = x * f, y * f
    return xr + 2.0 * p1 * xr * yr + p2 * (r2 + 2.0 * xr * xr), yr + 2.0 * p2 * xr * yr + p1 * (r2 + 2.0 * yr * yr)


def _kannala_brandt4(x: np.ndarray, y: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fisheye (Kannala–Brandt, 4 coefficients): undistorted normalised point -> distorted."""
    k1, k2, k3, k4 = c[:4]
    r = np.sqrt(x * x + y * y)
    th = np.arctan(r)
    th2 = th * th
    rd = th * (1.0 + th2 * (k1 + th2 * (k2 + th2 * (k3 + th2 * k4))))
    s = np.where(r > 1e-12, rd / np.maximum(r, 1e-12), 1.0)
    return x * s, y * s


_FORWARD = {"brown_conrady": _brown_conrady, "modified_brown_conrady": _modified_brown_conrady,
            "inverse_brown_conrady": _modified_brown_conrady, "kannala_brandt4": _kannala_brandt4}


def distortion_map(K: CameraIntrinsics, model: str, coeffs: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Source pixel coordinates of every output pixel: ``(map_x, map_y)``, each H×W float32, for ``cv2.remap``.

    ``map_x[v, u], map_y[v, u]`` is where, in the distorted input image, the lens imaged the ray that the pinhole
    model ``K`` sends to pixel ``(u, v)`` (pixel centres at integer coordinates, as in OpenCV).
    """
    name, c = check_distortion(model, coeffs)
    u, v = np.meshgrid(np.arange(K.width, dtype=np.float64), np.arange(K.height, dtype=np.float64))
    x, y = (u - K.cx) / K.fx, (v - K.cy) / K.fy
    if name != "none":
        x, y = _FORWARD[name](x, y, c)
    return (x * K.fx + K.cx).astype(np.float32), (y * K.fy + K.cy).astype(np.float32)


def undistort_capture_arrays(color: np.ndarray, depth: np.ndarray, K: CameraIntrinsics, model: str,
                             coeffs: Sequence[float], where: str = "distortion") -> tuple[np.ndarray, np.ndarray]:
    """Undistort a capture's colour (bilinear) and aligned depth (nearest) to the pinhole model ``K``.

    Args:
        color: H×W×3 uint8 RGB (or any H×W×C image OpenCV remaps).
        depth: H×W depth on the colour pixel grid, any dtype (uint16 raw units or float32 metres); 0 = invalid.
        K: the colour intrinsics; unchanged by the operation (the output is pinhole with these intrinsics).
        model: a name of :data:`SUPPORTED_MODELS` (``"distortion.<name>"`` as pyrealsense2 prints it is accepted).
        coeffs: the 5 coefficients in librealsense's order.
        where: what the error messages name (e.g. the ``camera.json`` path).

    Returns:
        ``(color, depth)`` of the same shapes and dtypes; the very input arrays when ``model`` is ``none`` or every
        coefficient is 0.

    Raises:
        CaptureError: a model gflab cannot undo (named), bad coefficients, images that disagree with ``K``.
    """
    import cv2

    name, c = check_distortion(model, coeffs, where)
    if name == "none" or not np.any(c):
        return color, depth
    H, W = int(K.height), int(K.width)
    if color.shape[:2] != (H, W) or depth.shape[:2] != (H, W):
        raise CaptureError(f"{where}: colour {color.shape[:2]} and depth {depth.shape[:2]} must both be the "
                           f"intrinsics' {H}×{W} (H×W)")
    map_x, map_y = distortion_map(K, name, c)
    color_u = cv2.remap(np.ascontiguousarray(color), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=0)
    # nearest: cv2.remap's INTER_NEAREST rounds the source coordinate (floor(x + 0.5))
    depth_u = cv2.remap(np.ascontiguousarray(depth), map_x, map_y, cv2.INTER_NEAREST,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return color_u, depth_u
