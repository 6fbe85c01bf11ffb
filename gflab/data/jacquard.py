"""The Jacquard grasping dataset (and gflab's synthetic data, written in the same layout).

Layout: a root holding one folder per object (possibly nested one level deeper, as the real dataset's
``Jacquard_Dataset_<k>/<obj>/`` parts), each with, for every image ``N``::

    N_<obj>_RGB.png            8-bit RGB (1024×1024 in Jacquard)
    N_<obj>_perfect_depth.tiff float32 depth, metres (rendered; LZW-compressed TIFF)
    N_<obj>_stereo_depth.tiff  float32 depth, metres (simulated stereo; holes stored as ≤ 0 / NaN)
    N_<obj>_mask.png           object mask (non-zero on the object)
    N_<obj>_grasps.txt         one grasp per line: ``x;y;theta_deg;w;h`` (pixels, degrees)

gflab's synthetic folders add a ``scene.json``; it is not needed here. An image is indexed when its
``_grasps.txt`` exists; its other files are read lazily in :meth:`JacquardDataset.__getitem__`.

Identifiers: ``object_id`` is the folder name; ``image_id`` is the file prefix ``N_<obj>`` (unique in the root).
Grasp rows are parsed by :meth:`gflab.types.Grasp2D.from_jacquard_row` (angle sign checked geometrically on
real samples, see tests/data/test_jacquard.py).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

import numpy as np

from gflab.data.common import GraspSample, read_depth_tiff, read_mask, read_rgb
from gflab.errors import DatasetError
from gflab.types import Grasp2D

_GRASPS_RE = re.compile(r"^(\d+)_(.+)_grasps\.txt$")
DepthKind = Literal["perfect", "stereo", "mixed"]


def read_jacquard_grasps(path: Path) -> list[Grasp2D]:
    """Parse a Jacquard ``_grasps.txt`` file (``x;y;theta_deg;w;h`` per line; blank lines ignored)."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise DatasetError(f"{path}: cannot read grasp file ({e})") from None
    grasps = []
    for k, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            g = Grasp2D.from_jacquard_row(line)
        except ValueError as e:
            raise DatasetError(f"{path}:{k}: malformed grasp row {line.strip()!r} ({e})") from None
        if not (np.isfinite(g.center).all() and np.isfinite([g.angle, g.width, g.jaw]).all()):
            raise DatasetError(f"{path}:{k}: non-finite value in grasp row {line.strip()!r}")
        grasps.append(g)
    return grasps


class JacquardDataset:
    """Index of a Jacquard-format root; ``ds[i]`` loads one :class:`~gflab.data.common.GraspSample`.

    Args:
        root: dataset folder (one sub-folder per object).
        depth: which depth file to read: ``"perfect"`` (rendered), ``"stereo"`` (simulated stereo) or, for
            training, ``"mixed"``: either at random on every read (numpy's global RNG, seeded per epoch by training).
        load_mask: read the ``_mask.png`` (``sample.mask`` is None when False or when the file is absent).

    Attributes:
        root: the resolved root path.
        items: list of (object_id, image_id), sorted by object then image number.
        object_ids: per item, its object id (same order as ``items``).

    Raises:
        DatasetError: the root is missing, is not a folder, or holds no ``*_grasps.txt``.
    """

    def __init__(self, root: str | Path, depth: DepthKind = "perfect", load_mask: bool = True) -> None:
        if depth not in ("perfect", "stereo", "mixed"):
            raise ValueError(f"depth must be 'perfect', 'stereo' or 'mixed', got {depth!r}")
        self.root = Path(root).expanduser()
        self.depth_kind: DepthKind = depth
        self.load_mask = load_mask
        if not self.root.exists():
            raise DatasetError(f"{self.root}: Jacquard dataset root does not exist")
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: Jacquard dataset root is not a folder")
        found: list[tuple[str, int, Path]] = []
        for p in self.root.rglob("*_grasps.txt"):
            m = _GRASPS_RE.match(p.name)
            if m is None or any(part.startswith(".") for part in p.relative_to(self.root).parts):
                continue  # hidden folders: a generator's unfinished scenes (``.tmp-*``), never data
            found.append((p.parent.name, int(m.group(1)), p))
        if not found:
            raise DatasetError(f"{self.root}: no Jacquard images found (expected <obj>/<N>_<obj>_grasps.txt files)")
        found.sort(key=lambda t: (t[0], t[1], str(t[2])))
        self._grasp_files: list[Path] = [p for _, _, p in found]
        self.items: list[tuple[str, str]] = [(obj, p.name[: -len("_grasps.txt")]) for obj, _, p in found]
        self.object_ids: list[str] = [obj for obj, _ in self.items]
        seen: dict[str, Path] = {}
        for (_, stem), path in zip(self.items, self._grasp_files):
            if stem in seen:
                raise DatasetError(
                    f"{self.root}: image {stem} is there twice ({seen[stem].parent} and {path.parent}); two datasets "
                    "under one root must not share scene names (`gflab synth` names scenes by split and index, so "
                    "two datasets made with different --seed do: train on one root each, or rename one's scenes)")
            seen[stem] = path

    def __len__(self) -> int:
        return len(self.items)

    def with_depth(self, depth: DepthKind) -> "JacquardDataset":
        """The same images (same index, no rescan of the root) read with another depth file."""
        if depth not in ("perfect", "stereo", "mixed"):
            raise ValueError(f"depth must be 'perfect', 'stereo' or 'mixed', got {depth!r}")
        import copy

        other = copy.copy(self)
        other.depth_kind = depth
        return other

    def __repr__(self) -> str:
        return (f"JacquardDataset({str(self.root)!r}, depth={self.depth_kind!r}: {len(self)} images, "
                f"{len(set(self.object_ids))} objects)")

    def files(self, i: int) -> dict[str, Path]:
        """Paths of image ``i``'s files: keys "rgb", "perfect_depth", "stereo_depth", "mask", "grasps"."""
        g = self._grasp_files[i]
        prefix = g.name[: -len("_grasps.txt")]
        d = g.parent
        return {"rgb": d / f"{prefix}_RGB.png", "perfect_depth": d / f"{prefix}_perfect_depth.tiff",
                "stereo_depth": d / f"{prefix}_stereo_depth.tiff", "mask": d / f"{prefix}_mask.png", "grasps": g}

    def grasps(self, i: int) -> list[Grasp2D]:
        """Ground-truth grasps of image ``i`` (reads only the text file)."""
        return read_jacquard_grasps(self._grasp_files[i])

    def __getitem__(self, i: int) -> GraspSample:
        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} images")
        i = int(i) % len(self)
        f = self.files(i)
        rgb = read_rgb(f["rgb"])
        kind = self.depth_kind if self.depth_kind != "mixed" else ("stereo" if np.random.random() < 0.5 else "perfect")
        depth = read_depth_tiff(f[f"{kind}_depth"])
        if depth.shape != rgb.shape[:2]:
            raise DatasetError(f"{f[f'{kind}_depth']}: depth shape {depth.shape} differs from "
                               f"RGB shape {rgb.shape[:2]}")
        mask = None
        if self.load_mask and f["mask"].exists():
            mask = read_mask(f["mask"])
            if mask.shape != depth.shape:
                raise DatasetError(f"{f['mask']}: mask shape {mask.shape} differs from image shape {depth.shape}")
        obj, image_id = self.items[i]
        return GraspSample(rgb=rgb, depth=depth, mask=mask, grasps=self.grasps(i), object_id=obj,
                           image_id=image_id, path=str(f["grasps"].parent))

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]
