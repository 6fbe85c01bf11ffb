"""The detector's ONNX export answers as PyTorch does, is cached by the checkpoint's bytes, and is never trusted
blindly (a broken, foreign or stale entry is ignored)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from gflab.capture import load_capture
from gflab.grasp import exported
from gflab.pipeline import DECODE_FACTOR, DEFAULT_TOP_K, QUALITY_THRESHOLD, load_predictor
from gflab.pointcloud import build_scene_cloud
from gflab.weights import default_weights
from tests.conftest import SHARED

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "samples" / "scene01"


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory) -> Path:
    """A cache holding the export of the shipped weights (made once for the module)."""
    import os

    from gflab.caching import CACHE_ENV

    root = tmp_path_factory.mktemp("onnx_cache")
    old = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(root)
    try:
        torch_predictor = load_predictor(None)
        path = exported.export_checkpoint(torch_predictor.model, torch_predictor.config, default_weights())
    finally:
        if old is None:
            os.environ.pop(CACHE_ENV, None)
        else:
            os.environ[CACHE_ENV] = old
    assert path is not None and path.parent == root / "onnx"
    assert path.name == f"{exported.checkpoint_digest(default_weights())}.onnx"
    return root


def _grasps(predictor, cap, cloud) -> list:
    predictor.set_capture(cap, cloud)
    res = predictor.predict(top_k=DECODE_FACTOR * DEFAULT_TOP_K, threshold=QUALITY_THRESHOLD)
    own = predictor.predict_objects(cloud.labels, 2, QUALITY_THRESHOLD) if cloud.clusters else []
    return list(res.grasps) + list(own)


def test_the_export_decodes_the_grasps_pytorch_decodes(export_dir, monkeypatch):
    """Same grasps, in the same order, on the sample scene and every shared capture (centres and widths within
    1e-3 px, angles within 1e-5 rad, quality within 1e-5): the maps differ in their last bits only."""
    monkeypatch.setenv("GFLAB_CACHE_DIR", str(export_dir))
    torch_predictor = load_predictor(None)
    onnx_predictor = load_predictor(None, exported=True)
    assert isinstance(onnx_predictor.model, exported.ExportedNetwork)
    assert onnx_predictor.config == torch_predictor.config
    scenes = [SCENE] + (sorted(p for p in (SHARED / "data" / "captures").iterdir() if p.is_dir())
                        if (SHARED / "data" / "captures").is_dir() else [])
    for scene in scenes:
        cap = load_capture(scene)
        cloud = build_scene_cloud(cap)
        a, b = _grasps(torch_predictor, cap, cloud), _grasps(onnx_predictor, cap, cloud)
        assert len(a) == len(b) and len(a) > 0, scene.name
        for ga, gb in zip(a, b):
            assert np.hypot(ga.center[0] - gb.center[0], ga.center[1] - gb.center[1]) < 1e-3, scene.name
            assert abs(ga.angle - gb.angle) < 1e-5 and abs(ga.width - gb.width) < 1e-3, scene.name
            assert abs(ga.quality - gb.quality) < 1e-5, scene.name


def test_batches_of_any_size_run(export_dir):
    """The batch axis is dynamic: 1, 2 and 5 tiles give each tile's own maps."""
    net = exported.ExportedNetwork(next((export_dir / "onnx").glob("*.onnx")))
    x = np.random.default_rng(0).normal(size=(5, 4, 224, 224)).astype(np.float32)
    five = net(x)
    assert set(five) == {"quality", "cos", "sin", "width"} and five["quality"].shape == (5, 1, 224, 224)
    for b in (1, 2):
        part = net(x[:b])
        for k in five:
            np.testing.assert_allclose(part[k], five[k][:b], atol=1e-5)


def test_the_cache_is_keyed_by_the_checkpoints_bytes(export_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("GFLAB_CACHE_DIR", str(export_dir))
    assert exported.load_exported(default_weights()) is not None
    copy = tmp_path / "copy.pt"
    shutil.copyfile(default_weights(), copy)
    assert exported.load_exported(copy) is not None  # the same bytes elsewhere: the same export
    with open(copy, "ab") as f:
        f.write(b"\0")
    assert exported.export_path(copy) != exported.export_path(default_weights())
    assert exported.load_exported(copy) is None  # other bytes: no export (PyTorch loads and checks it)


def test_broken_foreign_or_stale_entries_are_ignored(export_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("GFLAB_CACHE_DIR", str(tmp_path))
    entry = exported.export_path(default_weights())
    entry.parent.mkdir(parents=True)
    entry.write_bytes(b"not an onnx file")
    assert exported.load_exported(default_weights()) is None
    assert type(load_predictor(None, exported=True).model).__name__ != "ExportedNetwork"  # PyTorch serves it
    good = next((export_dir / "onnx").glob("*.onnx"))
    shutil.copyfile(good, entry)
    assert exported.load_exported(default_weights()) is not None
    monkeypatch.setattr(exported, "_gflab_version", lambda: "0.0.0")  # made by another gflab
    assert exported.load_exported(default_weights()) is None
    monkeypatch.undo()
    monkeypatch.setenv("GFLAB_CACHE_DIR", str(tmp_path))
    other = tmp_path / "other.pt"  # another checkpoint, whose entry holds the shipped weights' export
    other.write_bytes(default_weights().read_bytes() + b"\0")
    shutil.copyfile(good, exported.export_path(other))
    assert exported.load_exported(other) is None


def test_no_cache_no_export(monkeypatch):
    monkeypatch.setenv("GFLAB_CACHE_DIR", "off")
    assert exported.export_path(default_weights()) is None
    assert exported.load_exported(default_weights()) is None
    torch_predictor = load_predictor(None)
    assert exported.export_checkpoint(torch_predictor.model, torch_predictor.config, default_weights()) is None
