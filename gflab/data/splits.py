"""Seeded, deterministic train/test/validation splits (image-wise and object-wise).

- :func:`image_split`: a seeded random permutation of the images, the last ``test_fraction`` held out
  (the field's 9:1 "image-wise" split).
- :func:`object_split`: whole objects held out ("object-wise"): no object has images in both parts.
- :func:`validation_split`: carves a validation set out of the *training* indices only, so model selection
  never looks at the test split.

These are the building blocks; datasets and their train / val / test subsets are opened in one place,
:func:`gflab.data.make_dataset` (used by ``gflab train`` and ``gflab eval``).

All functions return sorted int64 index arrays and depend only on their arguments (numpy's PCG64 seeded by
``seed``), so the same call gives the same split on any machine. For gflab's synthetic data the generator
writes train and test roots separately (its object-wise split is made at generation; see :mod:`gflab.data.factory`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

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

