"""One entry point for opening grasp datasets and their splits: :func:`make_dataset` (lerobot's ``make_dataset(cfg)``
style). ``gflab train``, ``gflab eval`` and the benchmarks all call it, so they agree on which images are train,
validation and test.

Split protocol (seeded and deterministic, :mod:`gflab.data.splits`):

- **Jacquard / Cornell / a plain Jacquard-format root**: the test split is held out first, image-wise or
  object-wise (``split``, ``test_fraction``, ``seed``); validation (``val_fraction``, at most ``max_val_items``
  images, whole objects when ``split="object"``) is carved from the remaining training images only.
- **gflab synthetic roots** (``kind="synth"`` and the root holds ``train/`` and ``test/`` folders, as
  ``gflab synth`` writes them): the generator already split the objects. Object-wise test = every image of
  ``test/`` (objects never in ``train/``); image-wise test = whole scene folders of ``train/`` held out
  (:func:`synth_imagewise_test`). Training and validation use ``train/`` minus those held-out scenes, whichever
  ``split`` is chosen; validation holds out whole scenes (object ids are scene folders).
- **Several roots** (``extra_roots``; ``--root A --root B``): the roots are read as one dataset
  (:class:`gflab.data.concat.ConcatGraspDataset`, ids prefixed by each root's name) and split as above. When the
  first is a synthetic root, every further synthetic root adds its ``train/`` to the training pool and its
  ``test/`` to the test set, and a further plain folder of scenes (e.g. ``data/extra/train``, made with
  ``gflab synth data/extra/train --split train``) adds training scenes only; otherwise all roots are pooled whole.
  One root reads exactly as before (no prefix).

Only numpy at import time (the dataset readers are numpy and OpenCV; torch loads with :mod:`gflab.data.dataset`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from gflab.data.concat import ConcatGraspDataset, root_labels
from gflab.data.cornell import CornellDataset
from gflab.data.jacquard import JacquardDataset
from gflab.data.splits import image_split, object_split, validation_split
from gflab.errors import DatasetError, GflabError

if TYPE_CHECKING:  # pragma: no cover
    from gflab.data.dataset import GraspDatasetLike

DatasetKind = Literal["jacquard", "cornell", "synth"]
#: One depth image of a Jacquard-layout view.
ImageDepthKind = Literal["perfect", "stereo"]
#: What training reads ("mixed": either at random per read).
DepthKind = Literal[ImageDepthKind, "mixed"]
SplitKind = Literal["object", "image"]
SubsetName = Literal["train", "val", "test", "all"]


@dataclass(frozen=True)
class DatasetConfig:
    """Which dataset to open and how to split it (JSON-able; the same fields for training and evaluation).

    Attributes:
        kind: "jacquard", "cornell" or "synth" (gflab's synthetic data, Jacquard layout).
        root: dataset folder (for "synth", ideally the folder holding ``train/`` and ``test/``).
        depth: Jacquard/synthetic depth file: "perfect" (rendered), "stereo" (simulated stereo) or "mixed" (either at
            random per read; for training). Ignored by Cornell.
        split: how the test split is held out: "object" (whole objects) or "image".
        test_fraction: share of objects (object-wise) or images (image-wise) held out for test, in [0, 1).
        seed: split seed; training and evaluation must use the same one.
        val_fraction: share of the training part held out for validation, in [0, 1) (0 = no validation set).
        max_val_items: cap on validation images (the first ones in index order; 0 = no validation set).
        extra_roots: further roots of the same kind read together with ``root`` (see the module docstring).
    """

    kind: DatasetKind = "synth"
    root: str = ""
    depth: DepthKind = "perfect"
    split: SplitKind = "object"
    test_fraction: float = 0.1
    seed: int = 0
    val_fraction: float = 0.1
    max_val_items: int = 300
    extra_roots: tuple[str, ...] = ()

    @property
    def roots(self) -> tuple[str, ...]:
        """``root`` and the ``extra_roots``, in order."""
        return (str(self.root), *(str(r) for r in self.extra_roots))

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> "DatasetConfig":
        """The config a checkpoint's ``"dataset"`` record describes (:func:`gflab.train.model_config` writes it;
        checkpoints of every gflab version hold these keys). Keys that are not fields (``description``) are
        ignored, absent ones take their defaults."""
        names = {f.name for f in fields(cls)}
        kw = {k: v for k, v in record.items() if k in names}
        if "extra_roots" in kw:
            kw["extra_roots"] = tuple(str(r) for r in kw["extra_roots"])
        return cls(**kw)


@dataclass(frozen=True)
class Subset:
    """Some images of one base dataset.

    Attributes:
        base: the base dataset (``base[i]`` is a :class:`gflab.data.common.GraspSample`).
        indices: sorted base indices of the subset.
    """

    base: "GraspDatasetLike"
    indices: list[int]

    def __len__(self) -> int:
        return len(self.indices)


@dataclass(frozen=True)
class DatasetSplits:
    """What :func:`make_dataset` returns: the disjoint train / val / test subsets and every image of the root(s).

    ``train`` and ``val`` always share one base; ``test`` has the same base except for the object-wise split of a
    synthetic root (its ``test/`` folder). ``all`` lists every image once: one subset, or for a synthetic root
    ``train/`` and ``test/``.

    Attributes:
        config: the config the splits were made from.
        train: training images (test and validation excluded).
        val: validation images (carved from the training part; never test images).
        test: held-out test images (never used for training or model selection).
        all: every image of the root(s), as one subset per base.
    """

    config: DatasetConfig
    train: Subset
    val: Subset
    test: Subset
    all: tuple[Subset, ...]

    def subsets(self, name: SubsetName) -> tuple[Subset, ...]:
        """The subset(s) called ``name`` ("train", "val", "test" or "all")."""
        if name == "all":
            return self.all
        if name in ("train", "val", "test"):
            return (getattr(self, name),)
        raise GflabError(f"unknown split {name!r}; use train, val, test or all")

    def describe(self) -> str:
        """One line: kind, root and the subset sizes."""
        c = self.config
        return (f"{c.kind}:{'+'.join(c.roots)} ({len(self.train)} train / {len(self.val)} val / "
                f"{len(self.test)} test images, {c.split}-wise)")


def open_dataset(kind: str, root: str | Path, depth: str = "perfect") -> "GraspDatasetLike":
    """The base dataset (items with rgb, depth, grasps) for ``kind`` in {"jacquard", "synth", "cornell"}.

    Raises:
        DatasetError: ``root`` does not exist (or holds no images). GflabError: unknown ``kind``.
    """
    root = Path(root)
    if not root.exists():
        raise DatasetError(f"{root}: dataset root does not exist")
    if kind in ("jacquard", "synth"):
        return JacquardDataset(root, depth=depth)
    if kind == "cornell":
        zmap = root / "z.txt"  # Cornell's own image -> object map, shipped at the top of the archive
        return CornellDataset(root, object_map=zmap if zmap.is_file() else None)
    raise GflabError(f"unknown dataset {kind!r}; use jacquard, cornell or synth")


def synth_roots(root: str | Path) -> tuple[Path, Path] | None:
    """(train_root, test_root) when ``root`` holds gflab synthetic ``train/`` and ``test/`` folders, else None."""
    root = Path(root)
    if (root / "train").is_dir() and (root / "test").is_dir():
        return root / "train", root / "test"
    return None


def open_roots(kind: str, roots: tuple[str | Path, ...], depth: str = "perfect") -> "GraspDatasetLike":
    """One base dataset of one root (:func:`open_dataset`), or of several (ids prefixed by the roots' names)."""
    if len(roots) == 1:
        return open_dataset(kind, roots[0], depth)
    return ConcatGraspDataset([open_dataset(kind, r, depth) for r in roots], root_labels(roots))


def synth_layouts(kind: str, roots: tuple[str, ...]) -> tuple[tuple[Path, ...], tuple[Path, ...]] | None:
    """(training folders, test folders) when the first root is a gflab synthetic root (``train/`` and ``test/``),
    else None. Further synthetic roots add both folders, further plain folders training scenes only.

    Raises:
        DatasetError: the first root is a plain folder but a further one is a synthetic root (which test set?).
    """
    if kind != "synth":
        return None
    layouts = [synth_roots(r) for r in roots]
    if layouts[0] is None:
        if any(lay is not None for lay in layouts):
            raise DatasetError(f"{roots[0]}: no train/ and test/ folders, but a further --root has them; give the "
                               "synthetic root (train/ and test/) first, training-only folders after it")
        return None
    train = tuple(lay[0] if lay is not None else Path(r) for r, lay in zip(roots, layouts))
    test = tuple(lay[1] for lay in layouts if lay is not None)
    return train, test


def synth_imagewise_test(base: "GraspDatasetLike", test_fraction: float = 0.1, seed: int = 0) -> list[int]:
    """The synthetic *image-wise* test split: whole scene folders of the ``train/`` root held out (seeded).

    Its images show training objects in scenes never trained on; training never uses them. (The object-wise test
    split is the separate ``test/`` root, whose objects never appear in ``train/``.)
    """
    _, te = object_split(base.object_ids, test_fraction=test_fraction, seed=seed)
    return [int(i) for i in te]


def holdout_split(base: "GraspDatasetLike", split: str, test_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """(train, test) indices of a base dataset, held out image-wise or object-wise (seeded)."""
    if split == "image":
        tr, te = image_split(len(base), test_fraction=test_fraction, seed=seed)
    elif split == "object":
        tr, te = object_split(base.object_ids, test_fraction=test_fraction, seed=seed)
    else:
        raise GflabError(f"unknown split {split!r}; use object or image")
    return [int(i) for i in tr], [int(i) for i in te]


def make_dataset(cfg: DatasetConfig) -> DatasetSplits:
    """Open the dataset of ``cfg`` and make its train / val / test subsets (see the module docstring).

    Raises:
        DatasetError: a missing or empty root. GflabError: an unknown kind or split.
    """
    if cfg.split not in ("object", "image"):
        raise GflabError(f"unknown split {cfg.split!r}; use object or image")
    layouts = synth_layouts(cfg.kind, cfg.roots)
    if layouts is not None:
        base = open_roots(cfg.kind, layouts[0], cfg.depth)
        test_base = open_roots(cfg.kind, layouts[1], cfg.depth)
        held = synth_imagewise_test(base, cfg.test_fraction, cfg.seed)
        held_set = set(held)
        train_idx = [i for i in range(len(base)) if i not in held_set]
        test = Subset(test_base, list(range(len(test_base)))) if cfg.split == "object" else Subset(base, held)
        everything = (Subset(base, list(range(len(base)))), Subset(test_base, list(range(len(test_base)))))
        by_object = True
    else:
        base = open_roots(cfg.kind, cfg.roots, cfg.depth)
        train_idx, test_idx = holdout_split(base, cfg.split, cfg.test_fraction, cfg.seed)
        test = Subset(base, test_idx)
        everything = (Subset(base, list(range(len(base)))),)
        by_object = cfg.split == "object"
    tr, va = validation_split(train_idx, fraction=cfg.val_fraction, seed=cfg.seed,
                              object_ids_per_item=base.object_ids if by_object else None)
    va = [int(i) for i in va][: max(cfg.max_val_items, 0)]
    return DatasetSplits(config=cfg, train=Subset(base, [int(i) for i in tr]), val=Subset(base, va), test=test,
                         all=everything)
