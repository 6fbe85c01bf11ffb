"""The PyTorch view of a grasp dataset: model inputs and grasp-map targets at the model size.

Resizing policy (one for each use, and the test one never looks at the labels):

- **evaluation / validation** (:func:`eval_view`, ``GraspMapDataset(train=False)``): a deterministic view of the
  whole image — the centred square of side min(H, W) (``view="crop"``, the default; a no-op crop for Jacquard's
  square images) or the whole image letter-boxed into a square of side max(H, W) (``view="pad"``; padding is
  black RGB / invalid depth) — area-resized to size×size. Ground-truth grasps are moved by the same map; the
  returned :class:`ViewTransform` maps model pixels back to the original image.
- **training** (``GraspMapDataset(train=True, augment=True)``): the same centred view, resized early to a working
  resolution of ``size·max(zoom)`` px, then one random warp (:mod:`gflab.data.augment`: rotation, zoom, random
  crop, flips) straight to size×size. With ``augment=False`` training uses the evaluation view.

Inputs are made by :func:`gflab.grasp.preprocess.normalize_rgbd` (the same function the run-time predictor
uses; it inpaints depth holes) and targets by :func:`gflab.grasp.maps.encode_grasps` with the given
``width_norm`` (the normaliser must be the one used for decoding).

This module imports torch; ``import gflab`` does not import it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import torch

from gflab.data.augment import augment as augment_sample
from gflab.data.common import GraspSample, crop_resize_sample, invert_affine, transform_grasp, transform_points
from gflab.grasp.maps import encode_grasps
from gflab.grasp.preprocess import normalize_rgbd
from gflab.types import Grasp2D

ViewMode = Literal["crop", "pad"]


class GraspDatasetLike(Protocol):
    """What :class:`GraspMapDataset` needs of a base dataset (JacquardDataset, CornellDataset, ...)."""

    object_ids: list[str]

    def __len__(self) -> int: ...

    def __getitem__(self, i: int) -> GraspSample: ...


@dataclass(frozen=True)
class ViewTransform:
    """The map between an original image and its model-size view.

    Attributes:
        M: 2×3 affine map, original pixels → view pixels.
        original_shape: (H, W) of the original image.
        view_shape: (H, W) of the view (the model input).
    """

    M: np.ndarray
    original_shape: tuple[int, int]
    view_shape: tuple[int, int]

    @property
    def scale(self) -> float:
        """View pixels per original pixel."""
        return float(math.sqrt(abs(np.linalg.det(self.M[:, :2]))))

    def to_view(self, grasp: Grasp2D) -> Grasp2D:
        """An original-image grasp in view pixels."""
        return transform_grasp(grasp, self.M)

    def to_original(self, grasp: Grasp2D) -> Grasp2D:
        """A view (model-output) grasp in original-image pixels (centre, angle, width and jaw)."""
        return transform_grasp(grasp, invert_affine(self.M))

    def points_to_original(self, pts: np.ndarray) -> np.ndarray:
        """(..., 2) view pixels (x, y) → original pixels."""
        return transform_points(invert_affine(self.M), pts)


def view_box(shape: tuple[int, int], view: ViewMode = "crop") -> tuple[int, int, int, int]:
    """The square (x0, y0, side, side) of an image of ``shape`` (H, W) that a view shows (never label-dependent)."""
    H, W = shape
    if view == "crop":
        L = min(H, W)
    elif view == "pad":
        L = max(H, W)
    else:
        raise ValueError(f"view must be 'crop' or 'pad', got {view!r}")
    return ((W - L) // 2, (H - L) // 2, L, L)


def view_sample(sample: GraspSample, size: int, view: ViewMode = "crop") -> tuple[GraspSample, ViewTransform]:
    """The deterministic size×size view of a sample (images resized, grasps moved) and its transform."""
    box = view_box(sample.shape, view)
    out, M = crop_resize_sample(sample, box, (size, size), keep_outside=True)
    return out, ViewTransform(M, sample.shape, (size, size))


def eval_view(sample: GraspSample, size: int = 224, view: ViewMode = "crop"
              ) -> tuple[np.ndarray, list[Grasp2D], ViewTransform]:
    """Model input for evaluation: (x 4×size×size float32, ground-truth grasps in view pixels, transform).

    Deterministic and independent of the labels; ``transform.to_original(g)`` maps a predicted grasp back to
    the original image (evaluate there, or in view pixels against the returned grasps).
    """
    v, T = view_sample(sample, size, view)
    return normalize_rgbd(v.rgb, v.depth), v.grasps, T


def _worker_seed() -> int:
    """The DataLoader worker's seed (fresh for every epoch's workers, derived from torch's seed), 0 in the main process."""
    info = torch.utils.data.get_worker_info()
    return 0 if info is None else int(info.seed) % (2**63)


class GraspMapDataset(torch.utils.data.Dataset):
    """(x, y, idx) items for training/evaluating map-predicting grasp detectors.

    Args:
        base: a dataset of :class:`GraspSample` (JacquardDataset, CornellDataset, ...).
        indices: which base items to serve (default: all), e.g. from :mod:`gflab.data.splits`.
        size: model input side, pixels.
        train: training mode (random augmentation when ``augment``); False = the evaluation view.
        width_norm: the grasp-width normaliser, pixels of the size×size input (shared with decoding).
        seed: augmentation seed. Each draw uses ``default_rng([seed, epoch, base_idx, n_draws, worker_seed])``:
            ``n_draws`` counts this process's draws, ``worker_seed`` is the DataLoader worker's seed (new for each
            epoch's workers, derived from torch's seed; 0 without workers), so runs are reproducible for a torch
            seed and augmentations differ between epochs even without :meth:`set_epoch` (which restarts
            ``n_draws``).
        augment: augment in training mode (default True); ignored when ``train`` is False.
        view: "crop" or "pad" (see :func:`view_box`).
        rotate, zoom, crop, flip: augmentation settings (see :func:`gflab.data.augment.sample_params`).

    Items:
        x: float32 tensor 4×size×size (depth, r, g, b) from ``normalize_rgbd``;
        y: dict "quality", "cos", "sin", "width" of float32 tensors 1×size×size from ``encode_grasps``;
        idx: the BASE dataset index of the item (int).
    """

    def __init__(self, base: GraspDatasetLike, indices: Sequence[int] | np.ndarray | None = None, *,
                 size: int = 224, train: bool = False, width_norm: float, seed: int = 0,
                 augment: bool = True, view: ViewMode = "crop", rotate: bool = True,
                 zoom: tuple[float, float] | None = (0.8, 1.2), crop: float = 0.1, flip: bool = True) -> None:
        if width_norm <= 0:
            raise ValueError(f"width_norm must be positive, got {width_norm}")
        self.base = base
        self.indices = np.arange(len(base), dtype=np.int64) if indices is None else np.asarray(indices, np.int64)
        if len(self.indices) and (self.indices.min() < 0 or self.indices.max() >= len(base)):
            raise IndexError(f"indices out of range for a base dataset of {len(base)} items")
        self.size = int(size)
        self.train = bool(train)
        self.width_norm = float(width_norm)
        self.seed = int(seed)
        self.augment = bool(augment) and self.train
        self.view: ViewMode = view
        self.aug_kwargs = dict(rotate=rotate, zoom=zoom, crop=crop, flip=flip)
        self.work_size = int(math.ceil(self.size * max(1.0, zoom[1] if zoom else 1.0)))
        self.epoch = 0
        self._draws = 0

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation stream of an epoch (call before each epoch, as with DistributedSampler).

        Also restarts this process's draw counter, so an epoch's augmentations depend only on (seed, epoch, the
        order of the draws, the worker seed): a resumed training run repeats them.
        """
        self.epoch = int(epoch)
        self._draws = 0

    def __len__(self) -> int:
        return len(self.indices)

    def sample(self, k: int) -> GraspSample:
        """The size×size GraspSample behind item ``k`` (augmented in training mode) — for inspection/plots."""
        base_idx = int(self.indices[k])
        s = self.base[base_idx]
        if not self.augment:
            return view_sample(s, self.size, self.view)[0]
        rng = np.random.default_rng([self.seed, self.epoch, base_idx, self._draws, _worker_seed()])
        self._draws += 1
        work, _ = view_sample(s, self.work_size, self.view)
        return augment_sample(work, rng, out_shape=(self.size, self.size),
                              base_scale=self.size / self.work_size, **self.aug_kwargs)

    def __getitem__(self, k: int) -> tuple[torch.Tensor, dict[str, torch.Tensor], int]:
        v = self.sample(k)
        x = normalize_rgbd(v.rgb, v.depth)
        maps = encode_grasps(v.grasps, (self.size, self.size), self.width_norm)
        y = {key: torch.from_numpy(np.ascontiguousarray(m[None], dtype=np.float32)) for key, m in maps.items()}
        return torch.from_numpy(x), y, int(self.indices[k])
