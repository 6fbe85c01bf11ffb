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


def _synth_root(tiny_jacquard: Path, root: Path) -> Path:
    """A synthetic root: train/ = obj00..obj02, test/ = obj03 (the same object names in every such root)."""
    (root / "train").mkdir(parents=True)
    (root / "test").mkdir()
    for obj in ("obj00", "obj01", "obj02"):
        shutil.copytree(tiny_jacquard / obj, root / "train" / obj)
    shutil.copytree(tiny_jacquard / "obj03", root / "test" / "obj03")
    return root


def test_several_roots_read_as_one(tiny_jacquard: Path, tmp_path: Path) -> None:
    """``--root A --root B --root C``: scenes named alike in different roots stay different objects (prefixed by
    the root's name), synthetic roots pool train/ and test/, a plain folder adds training scenes only, every image
    reads as it does from its own root, and one root reads exactly as before."""
    import numpy as np

    a, b = _synth_root(tiny_jacquard, tmp_path / "a"), _synth_root(tiny_jacquard, tmp_path / "b")
    extra = tmp_path / "extra" / "train"
    shutil.copytree(tiny_jacquard, extra)
    s = make_dataset(DatasetConfig(kind="synth", root=str(a), extra_roots=(str(b), str(extra)), split="object",
                                   val_fraction=0.34))
    assert len(s.train.base) == 9 + 9 + 12 and len(s.test.base) == 3 + 3
    assert _objects(s.test) == {"a/obj03", "b/obj03"}
    assert {o.split("/")[0] for o in s.train.base.object_ids} == {"a", "b", "extra"}
    seen = _objects(s.train) | _objects(s.val)
    # one of the 10 training scenes is held out image-wise (as from one root), whichever split kind
    assert not _objects(s.train) & _objects(s.val) and len(seen) == 3 + 3 + 4 - 1
    assert not seen & _objects(s.test)
    assert not set(s.train.indices) & set(s.val.indices)
    k = 9 + 4  # the second root's 5th training image
    sample, own = s.train.base[k], make_dataset(DatasetConfig(kind="synth", root=str(b))).train.base[4]
    assert (sample.object_id, sample.image_id) == (f"b/{own.object_id}", f"b/{own.image_id}")
    np.testing.assert_array_equal(sample.rgb, own.rgb)
    np.testing.assert_array_equal(sample.depth, own.depth)
    assert s.train.base.with_depth("stereo").depth_kind == "stereo"
    alone = make_dataset(DatasetConfig(kind="synth", root=str(a), val_fraction=0.34))
    assert _objects(alone.test) == {"obj03"} and alone.train.base.object_ids[0] == "obj00"
    assert "+" in s.describe() and str(b) in s.describe()
    with pytest.raises(DatasetError, match="give the synthetic root"):
        make_dataset(DatasetConfig(kind="synth", root=str(extra), extra_roots=(str(a),)))
