"""Seeded, deterministic train/test/validation splits (image-wise and object-wise).

- :func:`image_split`: a seeded random permutation of the images, the last ``test_fraction`` held out
  (the field's 9:1 "image-wise" split).
- :func:`object_split`: whole objects held out ("object-wise"): no object has images in both parts.
- :func:`validation_split`: carves a validation set out of the *training* indices only, so model selection
  never looks at the test split.
- :func:`split_indices`: the one-call front used by ``gflab train`` / ``gflab eval``
  (``split`` = "train" | "val" | "test" | "all").

All functions return sorted int64 index arrays and depend only on their arguments (numpy's PCG64 seeded by
``seed``), so the same call gives the same split on any machine. For gflab's synthetic data the generator
writes train and test roots separately (its object-wise split is made at generation): use ``split="all"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

SplitName = Literal["train", "val", "test", "all"]
SplitMode = Literal["image", "object"]


def _n_held_out(n: int, fraction: float) -> int:
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"split fraction must be in [0, 1), got {fraction}")
    if n < 2 or fraction == 0.0:
        return 0
    return int(min(n - 1, max(1, round(n * fraction))))


def image_split(n_or_items: int | Sequence, test_fraction: float = 0.1, seed: int = 0
                ) -> tuple[np.ndarray, np.ndarray]:
    """Image-wise split: (train_idx, test_idx), disjoint and covering ``range(n)``.

    Args:
        n_or_items: the number of items, or any sequence of them (only its length is used).
        test_fraction: share held out for test (rounded; at least 1 image when there are ≥ 2).
        seed: permutation seed.
    """
    n = int(n_or_items) if isinstance(n_or_items, (int, np.integer)) else len(n_or_items)
    perm = np.random.default_rng(seed).permutation(n)
    k = _n_held_out(n, test_fraction)
    return np.sort(perm[: n - k]).astype(np.int64), np.sort(perm[n - k:]).astype(np.int64)


def object_split(object_ids_per_item: Sequence[str], test_fraction: float = 0.1, seed: int = 0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Object-wise split: (train_idx, test_idx) of items, no object in both.

    ``test_fraction`` is the share of *objects* held out (rounded, at least one when there are ≥ 2 objects);
    the objects are drawn by a seeded permutation of their sorted ids, so the result does not depend on the
    order of the items.
    """
    ids = np.asarray([str(o) for o in object_ids_per_item])
    objects = np.array(sorted(set(ids.tolist())))
    perm = np.random.default_rng(seed).permutation(len(objects))
    k = _n_held_out(len(objects), test_fraction)
    test_objects = set(objects[perm[len(objects) - k:]].tolist())
    is_test = np.array([o in test_objects for o in ids], dtype=bool)
    return np.flatnonzero(~is_test).astype(np.int64), np.flatnonzero(is_test).astype(np.int64)


def validation_split(train_idx: Sequence[int] | np.ndarray, fraction: float = 0.1, seed: int = 0,
                     object_ids_per_item: Sequence[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Carve a validation set out of ``train_idx``: (train_idx_remaining, val_idx), both subsets of ``train_idx``.

    With ``object_ids_per_item`` (indexed like the full dataset) whole objects are held out, matching an
    object-wise protocol; otherwise images. The seed is offset so validation differs from a test split drawn
    with the same seed.
    """
    train_idx = np.asarray(train_idx, dtype=np.int64)
    vseed = np.random.SeedSequence([int(seed), 0x5A11D])
    if object_ids_per_item is None:
        a, b = image_split(len(train_idx), fraction, seed=vseed)
    else:
        ids = [object_ids_per_item[i] for i in train_idx]
        a, b = object_split(ids, fraction, seed=vseed)
    return np.sort(train_idx[a]), np.sort(train_idx[b])


def split_indices(object_ids_per_item: Sequence[str], split: SplitName = "all", mode: SplitMode = "image",
                  test_fraction: float = 0.1, val_fraction: float = 0.1, seed: int = 0) -> np.ndarray:
    """Indices of one named split of a dataset.

    Args:
        object_ids_per_item: per item, its object id (``dataset.object_ids``); its length is the dataset size.
        split: "all" (every item), "test", "train" (training minus validation) or "val".
        mode: "image" (image-wise) or "object" (object-wise, for test and validation alike).
        test_fraction: share held out for test (of images or of objects).
        val_fraction: share of the training part held out for validation (0 = no validation set).
        seed: the split seed (the same seed gives the same test split for train and eval).
    """
    n = len(object_ids_per_item)
    if split == "all":
        return np.arange(n, dtype=np.int64)
    if mode == "image":
        train, test = image_split(n, test_fraction, seed)
    elif mode == "object":
        train, test = object_split(object_ids_per_item, test_fraction, seed)
    else:
        raise ValueError(f"split mode must be 'image' or 'object', got {mode!r}")
    if split == "test":
        return test
    tr, val = validation_split(train, val_fraction, seed,
                               object_ids_per_item if mode == "object" else None)
    if split == "train":
        return tr
    if split == "val":
        return val
    raise ValueError(f"split must be 'train', 'val', 'test' or 'all', got {split!r}")
