"""make_dataset(DatasetConfig): disjoint, seeded splits for plain roots and gflab synthetic roots."""

from __future__ import annotations

import shutil
from dataclasses import FrozenInstanceError
from pathlib import Path

import pytest

from gflab.data import DatasetConfig, make_dataset
from gflab.errors import DatasetError, GflabError


def _objects(subset) -> set[str]:
    return {subset.base.object_ids[i] for i in subset.indices}


@pytest.mark.parametrize("split", ["object", "image"])
def test_plain_root_splits_are_disjoint_and_cover(tiny_jacquard: Path, split: str) -> None:
    cfg = DatasetConfig(kind="jacquard", root=str(tiny_jacquard), split=split, test_fraction=0.25, seed=1,
                        val_fraction=0.34)
    s = make_dataset(cfg)
    assert s.train.base is s.val.base is s.test.base and len(s.all) == 1 and s.all[0].base is s.train.base
    tr, va, te = set(s.train.indices), set(s.val.indices), set(s.test.indices)
    assert tr and va and te and not (tr & va) and not (tr & te) and not (va & te)
    assert tr | va | te == set(s.all[0].indices) == set(range(12))
    if split == "object":  # whole objects: no object in two parts
        assert not (_objects(s.train) & _objects(s.test)) and not (_objects(s.train) & _objects(s.val))
        assert len(_objects(s.test)) == 1
    else:
        assert len(te) == 3
    again = make_dataset(cfg)  # seeded: the same call gives the same split
    assert (again.train.indices, again.val.indices, again.test.indices) == (s.train.indices, s.val.indices,
                                                                            s.test.indices)
    other = make_dataset(DatasetConfig(kind="jacquard", root=str(tiny_jacquard), split=split, test_fraction=0.25,
                                       seed=2, val_fraction=0.34))
    assert [sub.indices for sub in (other.train, other.val, other.test)] != [s.train.indices, s.val.indices,
                                                                              s.test.indices]


def test_validation_cap_and_config_is_frozen(tiny_jacquard: Path) -> None:
    cfg = DatasetConfig(kind="jacquard", root=str(tiny_jacquard), split="image", val_fraction=0.5, max_val_items=2)
    s = make_dataset(cfg)
    assert len(s.val) == 2 and not set(s.val.indices) & set(s.train.indices)
    assert len(s.train) + len(s.test) + 2 < 12  # capped-away validation images stay out of training
    with pytest.raises(FrozenInstanceError):
        cfg.seed = 3  # type: ignore[misc]
    assert s.subsets("test") == (s.test,) and s.subsets("all") == s.all
    with pytest.raises(GflabError, match="unknown split"):
        s.subsets("everything")  # type: ignore[arg-type]


def test_synth_root_uses_train_and_test_folders(tiny_jacquard: Path, tmp_path: Path) -> None:
    root = tmp_path / "synth"
    (root / "train").mkdir(parents=True)
    (root / "test").mkdir()
    for obj in ("obj00", "obj01", "obj02"):
        shutil.copytree(tiny_jacquard / obj, root / "train" / obj)
    shutil.copytree(tiny_jacquard / "obj03", root / "test" / "obj03")
    obj = make_dataset(DatasetConfig(kind="synth", root=str(root), split="object", test_fraction=0.34,
                                     val_fraction=0.5))
    img = make_dataset(DatasetConfig(kind="synth", root=str(root), split="image", test_fraction=0.34,
                                     val_fraction=0.5))
    # object-wise test = the whole test/ folder; image-wise test = held-out scenes (folders) of train/
    assert _objects(obj.test) == {"obj03"} and len(obj.test) == 3
    assert img.test.base is img.train.base and len(_objects(img.test)) == 1 and "obj03" not in _objects(img.test)
    # training never sees either test split, whichever split kind was chosen
    for s in (obj, img):
        assert not (_objects(s.train) & _objects(img.test)) and "obj03" not in _objects(s.train)
        assert not (set(s.train.indices) & set(s.val.indices)) and len(s.val) == 3
        assert [len(a) for a in s.all] == [9, 3]
    assert obj.train.indices == img.train.indices


def test_errors(tiny_jacquard: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="does not exist"):
        make_dataset(DatasetConfig(kind="jacquard", root=str(tmp_path / "nope")))
    with pytest.raises(GflabError, match="unknown dataset"):
        make_dataset(DatasetConfig(kind="imagenet", root=str(tiny_jacquard)))  # type: ignore[arg-type]
    with pytest.raises(GflabError, match="unknown split"):
        make_dataset(DatasetConfig(kind="jacquard", root=str(tiny_jacquard), split="all"))  # type: ignore[arg-type]
