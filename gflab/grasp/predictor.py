"""Run-time grasp detection on a full capture, in the style of segment-anything's ``SamPredictor``.

Numpy in, numpy out::

    predictor = GraspPredictor.from_checkpoint("runs/a/best.pt")   # or GraspPredictor(model, config)
    predictor.set_capture(capture, cloud)       # crop/resize, normalise, run the network once
    result = predictor.predict(top_k=5)         # decode peaks; grasps in ORIGINAL pixels
    result.grasps[0], result.transform, result.maps_original()

Crop/resize policy (``policy``):

- ``"workspace"`` (default): a square around the objects on the table — the union of the object clusters' pixel
  boxes (:class:`gflab.pointcloud.SceneCloud`), grown by ``pad`` (fraction of its larger side, each side) and made
  square, at least ``min_side_frac`` × min(H, W) and at most max(H, W) pixels; shifted to lie inside the image
  where it fits, padded otherwise. The crop is resized to ``config["size"]`` (224): the model was trained on 224²
  top-down-ish crops where objects fill a good share of the image. Without objects it falls back to ``"center"``.
- ``"center"``: the centred min(H, W) square, resized to ``size``.
- ``"full"``: the whole frame at its own resolution, padded at the right/bottom to a multiple of 32 (HIGSA is
  linear in the number of pixels).
- ``"tiles"`` (metric scale): square tiles that each cover ``tile_m`` metres (default 0.35 m, the middle of the
  table widths the synthetic training views cover) at the workspace's median depth, laid over the workspace box
  with at least 25 % overlap; all tiles run in one batch, their grasps are mapped to original pixels and merged
  by quality with the same minimum distance. When one tile covers the workspace this equals ``"workspace"`` with
  a metric minimum side. Far or wide scenes (objects spread over the frame) keep their objects at the scale seen
  in training instead of shrinking them into one 224² crop. Needs a capture (intrinsics) and a cloud.

The crop is cut, resized and normalised by :func:`gflab.grasp.preprocess.prepare_input` — the very functions the
datasets use for training, validation and evaluation (:func:`gflab.grasp.preprocess.crop_resize_rgbd`: colour
``INTER_AREA`` when shrinking, bilinear when enlarging; depth hole-aware, valid where at least half the source
weight is valid; then :func:`gflab.grasp.preprocess.normalize_rgbd` inpaints and normalises). Outside-image
padding is black colour and invalid depth (inpainted).

One :class:`ImageTransform` (isotropic ``scale`` + ``offset``, OpenCV's pixel-centre convention) maps model
pixels back to original pixels exactly; decoded grasps whose centre falls outside the original image (in the
padding) are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from gflab.errors import CheckpointError
from gflab.grasp.exported import ExportedNetwork
from gflab.grasp.maps import DEFAULT_WIDTH_NORM, MAP_KEYS, decode_maps, decode_objects, maps_to_angle
from gflab.grasp.preprocess import check_input_norm, prepare_input
from gflab.types import Capture, Grasp2D

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from gflab.pointcloud.scene import SceneCloud

Policy = Literal["workspace", "center", "full", "tiles"]


@dataclass(frozen=True)
class ImageTransform:
    """Original image pixels ↔ model-input pixels: ``p_model = scale · p_orig + offset`` (x and y alike).

    Pixel coordinates are OpenCV's (integer = pixel centre). For a crop starting at (x0, y0) of side S resized to
    N (``cv2.resize``), ``scale = N / S`` and ``offset = scale · (0.5 − (x0, y0)) − 0.5``.

    Attributes:
        scale: model pixels per original pixel.
        offset: (tx, ty) model pixels.
        original_size: (H, W) of the original image.
        model_size: (H, W) of the model input.
        crop_box: (x0, y0, x1, y1) the original-pixel box (exclusive end) the model sees; may exceed the image.
    """

    scale: float
    offset: tuple[float, float]
    original_size: tuple[int, int]
    model_size: tuple[int, int]
    crop_box: tuple[int, int, int, int]

    @classmethod
    def for_crop(cls, x0: int, y0: int, side: int, size: int, original_size: tuple[int, int]) -> "ImageTransform":
        """Transform of a square crop ``[x0, x0+side) × [y0, y0+side)`` resized to ``size × size``."""
        s = float(size) / float(side)
        return cls(s, (s * (0.5 - x0) - 0.5, s * (0.5 - y0) - 0.5), tuple(original_size), (size, size),
                   (int(x0), int(y0), int(x0 + side), int(y0 + side)))

    @property
    def matrix(self) -> np.ndarray:
        """2×3 affine matrix original → model (for ``cv2.warpAffine``)."""
        return np.array([[self.scale, 0.0, self.offset[0]], [0.0, self.scale, self.offset[1]]])

    def to_model_points(self, uv: np.ndarray) -> np.ndarray:
        """Original pixels (..., 2) of (x, y) → model pixels."""
        uv = np.asarray(uv, float)
        return uv * self.scale + np.asarray(self.offset)

    def to_original_points(self, uv: np.ndarray) -> np.ndarray:
        """Model pixels (..., 2) of (x, y) → original pixels."""
        uv = np.asarray(uv, float)
        return (uv - np.asarray(self.offset)) / self.scale

    def to_original(self, grasp: Grasp2D) -> Grasp2D:
        """A grasp in model pixels → the same grasp in original pixels (angle unchanged: the scale is isotropic)."""
        return grasp.scaled(1.0 / self.scale, (-self.offset[0] / self.scale, -self.offset[1] / self.scale))

    def to_model(self, grasp: Grasp2D) -> Grasp2D:
        """A grasp in original pixels → model pixels."""
        return grasp.scaled(self.scale, self.offset)

    def map_to_original(self, m: np.ndarray, fill: float = 0.0, nearest: bool = False) -> np.ndarray:
        """Warp a model-resolution map (h×w) onto the original H×W grid (outside the crop: ``fill``)."""
        import cv2

        H, W = self.original_size
        flags = (cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR) | cv2.WARP_INVERSE_MAP
        return cv2.warpAffine(np.asarray(m, np.float32), self.matrix, (W, H), flags=flags,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=float(fill))

    def contains_original(self, uv: np.ndarray) -> np.ndarray:
        """Bool (...,): original pixels (x, y) inside the original image."""
        uv = np.asarray(uv, float)
        H, W = self.original_size
        return (uv[..., 0] >= -0.5) & (uv[..., 0] < W - 0.5) & (uv[..., 1] >= -0.5) & (uv[..., 1] < H - 0.5)


@dataclass(frozen=True, eq=False)
class PredictionResult:
    """Output of :meth:`GraspPredictor.predict`.

    Attributes:
        grasps: ranked grasps (best first) in ORIGINAL image pixels.
        maps: model-resolution maps (h×w float32): raw ``quality``, ``cos``, ``sin``, ``width`` (normalised) and
            derived ``angle`` (rad) and ``width_px`` (original pixels).
        transform: original ↔ model pixels.
        model_grasps: the same grasps in model-input pixels.
    """

    grasps: list[Grasp2D]
    maps: dict[str, np.ndarray]
    transform: ImageTransform
    model_grasps: list[Grasp2D] = field(default_factory=list)

    def maps_original(self, keys: tuple[str, ...] = ("quality", "angle", "width_px")) -> dict[str, np.ndarray]:
        """The chosen maps warped to the original H×W (NaN outside the crop; angle resampled nearest)."""
        return {k: self.transform.map_to_original(self.maps[k], fill=np.nan, nearest=(k == "angle")) for k in keys}


def workspace_roi(cloud: "SceneCloud", min_pixels: int = 50) -> tuple[int, int, int, int] | None:
    """Union (u0, v0, u1, v1, inclusive) of the pixel boxes of the clusters with ≥ ``min_pixels`` pixels, or None."""
    boxes = [c.bbox_px for c in cloud.clusters if c.n_pixels >= min_pixels and c.bbox_px[0] >= 0]
    if not boxes:
        return None
    b = np.array(boxes)
    return int(b[:, 0].min()), int(b[:, 1].min()), int(b[:, 2].max()), int(b[:, 3].max())


def capture_roi(capture: Capture, cloud: "SceneCloud | None", policy: str) -> tuple[int, int, int, int] | None:
    """The objects' pixel box a policy crops to: :func:`workspace_roi` of ``cloud`` (built from ``capture`` when
    None) for ``"tiles"`` and ``"workspace"``, None for the others."""
    if policy not in ("tiles", "workspace"):
        return None
    if cloud is None:
        from gflab.pointcloud import build_scene_cloud

        cloud = build_scene_cloud(capture)
    return workspace_roi(cloud)


def square_crop(roi: tuple[int, int, int, int] | None, shape: tuple[int, int], pad: float = 0.15,
                min_side_frac: float = 0.5) -> tuple[int, int, int]:
    """Square crop (x0, y0, side) covering an inclusive pixel box ``roi`` (see the module's policy).

    ``roi=None`` gives the centred min(H, W) square.
    """
    H, W = int(shape[0]), int(shape[1])
    if roi is None:
        side = min(H, W)
        return (W - side) // 2, (H - side) // 2, side
    u0, v0, u1, v1 = roi
    w, h = u1 - u0 + 1, v1 - v0 + 1
    side = max(w, h) * (1.0 + 2.0 * pad)
    side = int(round(min(max(side, min_side_frac * min(H, W)), max(H, W))))
    cx, cy = (u0 + u1 + 1) / 2.0, (v0 + v1 + 1) / 2.0
    x0, y0 = int(round(cx - side / 2.0)), int(round(cy - side / 2.0))
    if side <= W:
        x0 = min(max(x0, 0), W - side)
    if side <= H:
        y0 = min(max(y0, 0), H - side)
    return x0, y0, side


def model_input(rgb: np.ndarray, depth: np.ndarray, transform: ImageTransform) -> np.ndarray:
    """The 4×h×w float32 (D, R, G, B) network input of the crop that ``transform`` describes.

    Exactly the dataset path (:func:`gflab.grasp.preprocess.prepare_input`, which
    :func:`gflab.data.common.crop_resize_sample` and :func:`gflab.data.dataset.eval_view` use too): crop
    ``transform.crop_box`` (padding black / invalid), resize to ``transform.model_size``, inpaint and normalise.

    Args:
        rgb: H×W×3 uint8 RGB. depth: H×W metres (0/NaN = invalid). transform: from :meth:`GraspPredictor.crop_for`.
    """
    x0, y0, x1, y1 = transform.crop_box
    return prepare_input(rgb, depth, (x0, y0, x1 - x0, y1 - y0), transform.model_size)


def _as_float32(m: Any) -> np.ndarray:
    """A torch tensor or array-like as a float32 numpy array (on the CPU)."""
    a = m.detach().float().cpu().numpy() if hasattr(m, "detach") else m
    return np.asarray(a, np.float32)


def outputs_to_maps(out: Any) -> dict[str, np.ndarray]:
    """One image's model output (dict of 1×1×h×w, or a 1×4×h×w tensor / 4-sequence in MAP_KEYS order) → 4 h×w
    numpy maps."""
    if isinstance(out, dict):
        missing = [k for k in MAP_KEYS if k not in out]
        if missing:
            raise ValueError(f"model output lacks maps {missing}; got keys {sorted(out)}")
        maps = [out[k] for k in MAP_KEYS]
    elif isinstance(out, (list, tuple)):
        maps = list(out)
    else:
        maps = [out[:, i] for i in range(out.shape[1])]
    if len(maps) != 4:
        raise ValueError(f"model must output 4 maps {MAP_KEYS}, got {len(maps)}")
    res = {}
    for k, m in zip(MAP_KEYS, maps):
        a = _as_float32(m)
        res[k] = a.reshape(a.shape[-2:])
    return res


class GraspPredictor:
    """Full RGB-D image → ranked :class:`Grasp2D` in original pixels.

    Args:
        model: a gflab grasp network (B×C×h×w → dict of four B×1×h×w maps, see :mod:`gflab.grasp.registry`): a
            PyTorch module, or its export run by ONNX Runtime (:class:`gflab.grasp.exported.ExportedNetwork`).
        config: the checkpoint's config: ``"width_norm"`` (px of the model input, required by decoding),
            ``"size"`` (model input side for the crop policies, default 224), ``"input_norm"`` (must equal
            :data:`gflab.grasp.preprocess.INPUT_NORM` when present), ``"in_chans"`` (4 = D,R,G,B;
            1 = depth; 3 = RGB; default 4).
        device: torch device for inference.
        policy: default crop/resize policy (see the module docstring).
        pad: ROI padding, fraction of its larger side on each side.
        min_side_frac: smallest workspace crop, as a fraction of min(H, W).
        tile_m: metric side of the ``"tiles"`` policy's crops, metres.
    """

    def __init__(self, model: "torch.nn.Module", config: dict | None = None, device: str = "cpu",
                 policy: Policy = "workspace", pad: float = 0.15, min_side_frac: float = 0.5,
                 tile_m: float = 0.35) -> None:
        cfg = dict(config or {})
        try:
            check_input_norm(cfg)
        except ValueError as exc:
            raise CheckpointError(str(exc)) from None
        self.width_norm = float(cfg.get("width_norm", DEFAULT_WIDTH_NORM))
        self.size = int(cfg.get("size", 224))
        self.in_chans = int(cfg.get("in_chans", 4))
        if self.in_chans not in (1, 3, 4):
            raise ValueError(f"in_chans must be 1, 3 or 4, got {self.in_chans}")
        if self.size % 32:
            raise ValueError(f"model input size must be a multiple of 32, got {self.size}")
        self.config = cfg
        self.device = device
        self.model = model if isinstance(model, ExportedNetwork) else model.to(device).eval()
        self.policy: Policy = policy
        self.pad = float(pad)
        self.min_side_frac = float(min_side_frac)
        self.tile_m = float(tile_m)
        self.reset_image()

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", **kwargs) -> "GraspPredictor":
        """Build the predictor from a gflab checkpoint (model + its config)."""
        from gflab.grasp.checkpoint import load_checkpoint

        model, config = load_checkpoint(path, map_location=device)
        return cls(model, config, device=device, **kwargs)

    # ------------------------------------------------------------------------------------------------------
    def reset_image(self) -> None:
        """Forget the current image."""
        self._maps: dict[str, np.ndarray] | None = None
        self._transform: ImageTransform | None = None
        self._tiles: list[tuple[ImageTransform, dict[str, np.ndarray]]] = []
        self.input: np.ndarray | None = None

    @property
    def transform(self) -> ImageTransform:
        """The current original ↔ model pixel transform (after :meth:`set_image`)."""
        if self._transform is None:
            raise RuntimeError("call set_image or set_capture first")
        return self._transform

    def set_capture(self, capture: Capture, cloud: "SceneCloud | None" = None, policy: Policy | None = None) -> None:
        """Set a capture; for the ``"workspace"`` and ``"tiles"`` policies the objects' pixel box comes from
        ``cloud`` (computed with :func:`gflab.pointcloud.build_scene_cloud` when not given)."""
        policy = policy or self.policy
        self.set_capture_roi(capture, capture_roi(capture, cloud, policy), policy)

    def set_capture_roi(self, capture: Capture, roi: tuple[int, int, int, int] | None,
                        policy: Policy | None = None) -> None:
        """:meth:`set_capture` with the objects' pixel box ``roi`` given (:func:`workspace_roi` of the capture's
        cloud; inclusive (u0, v0, u1, v1), or None): what a detector in another process is sent."""
        policy = policy or self.policy
        if policy == "tiles":
            self._run_tiles(capture.color, capture.depth, self.tiles_for(capture, roi))
            return
        self.set_image(capture.color, capture.depth, roi=roi if policy == "workspace" else None, policy=policy)

    def crop_for(self, shape: tuple[int, int], roi: tuple[int, int, int, int] | None, policy: Policy
                 ) -> ImageTransform:
        """The transform a policy gives for an image of ``shape`` (H, W) and an object box ``roi`` (or None)."""
        H, W = int(shape[0]), int(shape[1])
        if policy == "full":
            Hp, Wp = -(-H // 32) * 32, -(-W // 32) * 32
            return ImageTransform(1.0, (0.0, 0.0), (H, W), (Hp, Wp), (0, 0, Wp, Hp))
        if policy not in ("workspace", "center"):
            raise ValueError(f"policy must be 'workspace', 'center' or 'full', got {policy!r}")
        x0, y0, side = square_crop(roi if policy == "workspace" else None, (H, W), self.pad, self.min_side_frac)
        return ImageTransform.for_crop(x0, y0, side, self.size, (H, W))

    def set_image(self, rgb: np.ndarray, depth: np.ndarray, roi: tuple[int, int, int, int] | None = None,
                  policy: Policy | None = None) -> None:
        """Prepare the model input from an H×W×3 uint8 RGB image and H×W depth (metres, 0/NaN invalid), run the
        network, and keep its maps.

        Args:
            roi: inclusive (u0, v0, u1, v1) pixel box the crop must cover (``"workspace"`` policy); None → centre.
            policy: overrides the predictor's default policy.
        """
        rgb = np.asarray(rgb)
        depth = np.asarray(depth, np.float32)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be H×W×3 uint8, got {rgb.dtype} {rgb.shape}")
        if depth.shape != rgb.shape[:2]:
            raise ValueError(f"depth {depth.shape} and rgb {rgb.shape[:2]} differ in size")
        policy = policy or self.policy
        if policy == "tiles":
            raise ValueError("the 'tiles' policy needs a capture (intrinsics): use set_capture")
        self._tiles = []
        tf = self.crop_for(depth.shape, roi, policy)
        x = self._channels(model_input(rgb, depth, tf))
        self.input = x
        self._maps = outputs_to_maps(self._forward(x[None]))
        self._transform = tf

    def tiles_for(self, capture: Capture, roi: tuple[int, int, int, int] | None, tile_m: float | None = None,
                  overlap: float = 0.25) -> list[ImageTransform]:
        """Crops of the ``"tiles"`` policy: squares of ``tile_m`` metres at the workspace's median depth over ``roi``."""
        H, W = capture.shape
        tile_m = float(self.tile_m if tile_m is None else tile_m)
        d = np.asarray(capture.depth, np.float32)
        if roi is None:
            u0, v0, u1, v1 = 0, 0, W - 1, H - 1
        else:
            u0, v0, u1, v1 = roi
        win = d[max(v0, 0):v1 + 1, max(u0, 0):u1 + 1]
        valid = win[np.isfinite(win) & (win > 0)]
        if valid.size == 0:
            valid = d[np.isfinite(d) & (d > 0)]
        z = float(np.median(valid)) if valid.size else 0.6
        f = 0.5 * (capture.intrinsics.fx + capture.intrinsics.fy)
        side = int(round(min(max(tile_m * f / max(z, 1e-3), 32), max(H, W))))
        if roi is None:
            return [ImageTransform.for_crop(*square_crop(None, (H, W), self.pad, self.min_side_frac)[:2],
                                            min(H, W), self.size, (H, W))]
        w, h = u1 - u0 + 1, v1 - v0 + 1
        padw, padh = w * (1 + 2 * self.pad), h * (1 + 2 * self.pad)
        if max(padw, padh) <= side:  # one tile: the workspace square with the metric side as its minimum
            x0, y0, s = square_crop(roi, (H, W), self.pad, side / min(H, W))
            return [ImageTransform.for_crop(x0, y0, s, self.size, (H, W))]
        step = side * (1.0 - overlap)

        def starts(lo: float, extent: float, limit: int) -> list[int]:
            if extent <= side:
                return [int(round(lo + extent / 2 - side / 2))]
            n = int(np.ceil((extent - side) / step)) + 1
            return [int(round(lo + i * (extent - side) / (n - 1))) for i in range(n)]

        xs = starts((u0 + u1 + 1) / 2 - padw / 2, padw, W)
        ys = starts((v0 + v1 + 1) / 2 - padh / 2, padh, H)
        return [ImageTransform.for_crop(x, y, side, self.size, (H, W)) for y in ys for x in xs]

    def _forward(self, x: np.ndarray) -> Any:
        """The network's output (dict of B×1×h×w maps) on a B×C×h×w float32 batch."""
        if isinstance(self.model, ExportedNetwork):
            return self.model(x)
        import torch

        with torch.inference_mode():
            return self.model(torch.from_numpy(np.ascontiguousarray(x)).to(self.device))

    def _channels(self, x: np.ndarray) -> np.ndarray:
        """The channels of a 4×h×w (D, R, G, B) input that this model takes (``in_chans`` 4, 1 = D or 3 = RGB)."""
        return {4: x, 1: x[:1], 3: x[1:]}[self.in_chans]

    def _run_tiles(self, rgb: np.ndarray, depth: np.ndarray, tfs: list[ImageTransform]) -> None:
        """Run the network on every tile in one batch; keeps per-tile maps for :meth:`predict`."""
        xs = [self._channels(model_input(rgb, depth, tf)) for tf in tfs]
        out = self._forward(np.stack(xs))
        self._tiles = []
        for b, tf in enumerate(tfs):
            ob = {k: v[b:b + 1] for k, v in out.items()} if isinstance(out, dict) else out[b:b + 1]
            self._tiles.append((tf, outputs_to_maps(ob)))
        self.input = xs[0]
        self._transform, self._maps = self._tiles[0]

    def _predict_tiles(self, top_k: int, threshold: float, min_distance: int, sigma: float) -> PredictionResult:
        """Decode every tile, map to original pixels, merge by quality with a minimum distance."""
        cands = []  # (grasp_original, grasp_model, tile index)
        for ti, (tf, m) in enumerate(self._tiles):
            self._maps, self._transform = m, tf
            r = self._predict_single(top_k, threshold, min_distance, sigma)
            cands += [(g, gm, ti) for g, gm in zip(r.grasps, r.model_grasps)]
        cands.sort(key=lambda c: -c[0].quality)
        keep = []
        for c in cands:
            tf = self._tiles[c[2]][0]
            r_min = min_distance / tf.scale
            if all(np.hypot(c[0].center[0] - k[0].center[0], c[0].center[1] - k[0].center[1]) > r_min for k in keep):
                keep.append(c)
            if len(keep) >= top_k:
                break
        best_tile = keep[0][2] if keep else 0
        self._transform, self._maps = self._tiles[best_tile]
        res = self._predict_single(1, 0.0, min_distance, sigma)
        return PredictionResult([k[0] for k in keep], res.maps, res.transform,
                                [k[1] for k in keep if k[2] == best_tile])

    def predict(self, top_k: int = 5, threshold: float = 0.1, min_distance: int = 5, sigma: float = 2.0
                ) -> PredictionResult:
        """Decode the current maps into ranked grasps (see :func:`gflab.grasp.maps.decode_maps`).

        Args:
            top_k: maximum number of grasps.
            threshold: minimum smoothed quality (0 = always return the best pixel).
            min_distance: minimum distance between grasps, model pixels.
            sigma: smoothing of the quality/angle maps, model pixels.

        Returns:
            :class:`PredictionResult` with grasps in original pixels (centres outside the image dropped); with the
            ``"tiles"`` policy, merged over the tiles (maps and transform of the best grasp's tile).
        """
        if getattr(self, "_tiles", None):
            return self._predict_tiles(int(top_k), float(threshold), int(min_distance), float(sigma))
        return self._predict_single(top_k, threshold, min_distance, sigma)

    def predict_objects(self, labels: np.ndarray, per_object: int = 2, threshold: float = 0.1, min_distance: int = 5,
                        sigma: float = 2.0) -> list[Grasp2D]:
        """The best grasps of each object's own pixels, so that every object has some whatever the others score.

        Args:
            labels: H×W int object id per ORIGINAL pixel, -1 for none (:attr:`SceneCloud.labels`).
            per_object: grasps kept per object.
            threshold, min_distance, sigma: as :meth:`predict` (``min_distance`` in model pixels).

        Returns:
            grasps in original pixels: for each object id in increasing order, its best ``per_object`` peaks over the
            current maps (every tile of the ``"tiles"`` policy), best first, none within ``min_distance`` (at its
            tile's scale) of a better one of the same object. Objects whose quality stays below ``threshold`` have
            none.
        """
        import cv2

        tiles = self._tiles or ([(self._transform, self._maps)] if self._maps is not None else [])
        if not tiles:
            raise RuntimeError("call set_image or set_capture before predict_objects")
        labels = np.asarray(labels)
        found: dict[int, list[tuple[Grasp2D, float]]] = {}
        for tf, m in tiles:
            h, w = m["quality"].shape
            lab = cv2.warpAffine(labels.astype(np.float32), tf.matrix, (w, h),
                                 flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                                 borderValue=-1.0).astype(np.int64)
            ids = [int(i) for i in np.unique(lab) if i >= 0]
            per_mask = decode_objects(m["quality"], m["cos"], m["sin"], m["width"], [lab == i for i in ids],
                                      width_norm=self.width_norm, top_k=int(per_object), threshold=float(threshold),
                                      min_distance=int(min_distance), sigma=float(sigma))
            for i, grasps in zip(ids, per_mask):
                found.setdefault(i, []).extend((tf.to_original(g), min_distance / tf.scale) for g in grasps)
        out: list[Grasp2D] = []
        for i in sorted(found):
            keep: list[Grasp2D] = []
            for g, r in sorted(found[i], key=lambda c: -c[0].quality):
                if all(np.hypot(g.center[0] - k.center[0], g.center[1] - k.center[1]) > r for k in keep):
                    keep.append(g)
                if len(keep) >= per_object:
                    break
            out.extend(keep)
        return out

    def _predict_single(self, top_k: int = 5, threshold: float = 0.1, min_distance: int = 5, sigma: float = 2.0
                        ) -> PredictionResult:
        """:meth:`predict` on the current single crop (its maps and transform)."""
        if self._maps is None or self._transform is None:
            raise RuntimeError("call set_image or set_capture before predict")
        m, tf = self._maps, self._transform
        # decode a few extra peaks so that dropping those in the padding still leaves top_k
        model_grasps = decode_maps(m["quality"], m["cos"], m["sin"], m["width"], width_norm=self.width_norm,
                                   top_k=int(top_k) * 2 + 2, threshold=float(threshold),
                                   min_distance=int(min_distance), sigma=float(sigma))
        keep = [g for g in model_grasps if bool(tf.contains_original(tf.to_original_points(g.center)))]
        keep = keep[:int(top_k)]
        maps = dict(m)
        maps["angle"] = maps_to_angle(m["cos"], m["sin"]).astype(np.float32)
        maps["width_px"] = (np.clip(m["width"], 0.0, None) * self.width_norm / tf.scale).astype(np.float32)
        return PredictionResult([tf.to_original(g) for g in keep], maps, tf, keep)
