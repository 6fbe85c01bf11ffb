"""Several dataset roots read as one base dataset (``gflab train --root A --root B``).

Two gflab synthetic datasets made with different seeds name their scenes alike (``synth-train-000001`` in both), and
object-wise splits group images by object id, so each part's object and image ids get the part's label in front
(``A/synth-train-000001``): scenes of different roots never merge into one object, and a split of the combined
dataset holds out whole scenes of either root. The labels are the roots' folder names (the parent's name for a
synthetic ``train/`` or ``test/`` folder), made unique by their position when two coincide.
"""

from __future__ import annotations

import bisect
import dataclasses
from pathlib import Path
from typing import Sequence

from gflab.data.common import GraspSample


def root_labels(roots: Sequence[str | Path]) -> list[str]:
    """One short, unique label per root: its folder name (``data/ws`` → ``ws``; ``data/ws/train`` → ``ws``)."""
    names = []
    for r in roots:
        p = Path(r).expanduser().resolve()
        names.append(p.parent.name if p.name in ("train", "test") else p.name)
    return [n if names.count(n) == 1 else f"{n}#{k}" for k, n in enumerate(names)]


class ConcatGraspDataset:
    """Base datasets (JacquardDataset, CornellDataset, ...) one after another, their ids prefixed by ``labels``.

    Args:
        parts: the base datasets (with ``object_ids`` and ``items``), in order (item ``i`` of part ``k`` is item
            ``offset_k + i``).
        labels: one label per part (see :func:`root_labels`).

    Attributes:
        object_ids, items: per item, ``"<label>/<id>"`` of its part's object id (and image id).
    """

    def __init__(self, parts: Sequence, labels: Sequence[str]) -> None:
        if len(parts) != len(labels) or not parts:
            raise ValueError("ConcatGraspDataset needs one label per part and at least one part")
        if len(set(labels)) != len(labels):
            raise ValueError(f"part labels must be unique, got {list(labels)}")
        self.parts = list(parts)
        self.labels = list(labels)
        self.offsets = [0]
        for p in self.parts:
            self.offsets.append(self.offsets[-1] + len(p))
        self.object_ids: list[str] = [f"{lab}/{o}" for lab, p in zip(self.labels, self.parts) for o in p.object_ids]
        self.items = [(f"{lab}/{o}", f"{lab}/{i}") for lab, p in zip(self.labels, self.parts) for o, i in p.items]

    def __len__(self) -> int:
        return self.offsets[-1]

    def locate(self, i: int) -> tuple[int, int]:
        """(part, index within the part) of item ``i``."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} images")
        i = int(i) % len(self)
        k = bisect.bisect_right(self.offsets, i) - 1
        return k, i - self.offsets[k]

    def __getitem__(self, i: int) -> GraspSample:
        k, j = self.locate(i)
        s = self.parts[k][j]
        return dataclasses.replace(s, object_id=f"{self.labels[k]}/{s.object_id}",
                                   image_id=f"{self.labels[k]}/{s.image_id}")

    @property
    def depth_kind(self) -> str | None:
        """The parts' depth kind (None when they have none, e.g. Cornell)."""
        return getattr(self.parts[0], "depth_kind", None)

    def with_depth(self, depth: str) -> "ConcatGraspDataset":
        """The same images read with another depth file (every part must support it)."""
        return ConcatGraspDataset([p.with_depth(depth) for p in self.parts], self.labels)

    def __repr__(self) -> str:
        return f"ConcatGraspDataset({', '.join(f'{lab}: {len(p)}' for lab, p in zip(self.labels, self.parts))})"
