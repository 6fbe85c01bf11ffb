"""gflab checkpoints: round trips (float32 and float16), config contents, and every failure mode."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from gflab.errors import CheckpointError
from gflab.grasp.checkpoint import create_model_from_checkpoint, load_checkpoint, read_checkpoint, save_checkpoint
from gflab.grasp.preprocess import INPUT_NORM
from gflab.grasp.registry import create_model

CONFIG = {
    "model": "grconvnet_test", "in_chans": 4, "model_kwargs": {"dropout": 0.0},
    "width_norm": 150.0, "input_norm": INPUT_NORM,
    "size": [224, 224], "dataset": {"name": "jacquard", "split": "object", "seed": 0}, "epoch": 3,
    "metrics": {"val_iou_acc": 0.5},
}


def _trained_bn_model() -> torch.nn.Module:
    torch.manual_seed(0)
    model = create_model("grconvnet_test")
    model.train()
    with torch.no_grad():
        model(torch.randn(4, 4, 32, 32) * 3 + 1)  # moves BatchNorm running stats away from their defaults
    return model.eval()


def _outputs(model: torch.nn.Module, x: torch.Tensor) -> dict[str, torch.Tensor]:
    with torch.no_grad():
        return model.eval()(x)


def test_round_trip_same_outputs(tmp_path: Path) -> None:
    model = _trained_bn_model()
    x = torch.randn(1, 4, 64, 96)
    opt = torch.optim.AdamW(model.parameters())
    path = save_checkpoint(tmp_path / "run" / "best.pt", model, CONFIG, extra={"optimizer": opt.state_dict()})
    assert path.is_file()
    assert [p.name for p in path.parent.iterdir()] == ["best.pt"]  # no temp file left behind
    loaded, config = load_checkpoint(path)
    assert config == CONFIG
    assert not loaded.training
    ref, got = _outputs(model, x), _outputs(loaded, x)
    for k in ref:
        torch.testing.assert_close(got[k], ref[k], rtol=0, atol=0)
    payload = read_checkpoint(path)
    assert payload["format"] == "gflab-checkpoint" and payload["version"] == 1
    assert "optimizer" in payload["extra"]
    # create_model_from_checkpoint(name, path) gives the same network
    again = create_model_from_checkpoint("grconvnet_test", path)
    for k, v in _outputs(again, x).items():
        torch.testing.assert_close(v, ref[k], rtol=0, atol=0)


def test_fp16_round_trip(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = create_model("graspformer_test")
    cfg = {**CONFIG, "model": "graspformer_test", "model_kwargs": {"attn": "higsa"}}
    full = save_checkpoint(tmp_path / "f32.pt", model, cfg)
    half = save_checkpoint(tmp_path / "f16.pt", model, cfg, half=True)
    assert half.stat().st_size < 0.7 * full.stat().st_size
    loaded, _ = load_checkpoint(half)
    assert all(p.dtype == torch.float32 for p in loaded.parameters())
    for name, p in loaded.state_dict().items():
        torch.testing.assert_close(p, model.state_dict()[name].half().float(), rtol=0, atol=0)
    x = torch.randn(1, 4, 64, 64)
    ref, got = _outputs(model, x), _outputs(loaded, x)
    for k in ref:
        torch.testing.assert_close(got[k], ref[k], rtol=2e-2, atol=2e-2)


def test_missing_truncated_and_foreign_files(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="not found") as info:
        load_checkpoint(tmp_path / "nope.pt")
    assert "nope.pt" in str(info.value)

    good = save_checkpoint(tmp_path / "good.pt", _trained_bn_model(), CONFIG)
    data = good.read_bytes()
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="trunc.pt"):
        load_checkpoint(trunc)

    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a checkpoint" * 10)
    with pytest.raises(CheckpointError, match="garbage.pt"):
        load_checkpoint(garbage)

    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": create_model("grconvnet_test").state_dict()}, foreign)
    with pytest.raises(CheckpointError, match="not a gflab checkpoint"):
        load_checkpoint(foreign)


def test_wrong_model_and_mismatched_weights(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "g.pt", _trained_bn_model(), CONFIG)
    with pytest.raises(CheckpointError, match="grconvnet_test") as info:
        create_model_from_checkpoint("ggcnn_test", path)
    assert "g.pt" in str(info.value)
    with pytest.raises(CheckpointError, match="in_chans"):
        create_model_from_checkpoint("grconvnet_test", path, in_chans=1)
    # the config says one architecture, the weights belong to another
    bad = save_checkpoint(tmp_path / "bad.pt", _trained_bn_model(), {**CONFIG, "model_kwargs": {"channels": 8}})
    with pytest.raises(CheckpointError, match="do not match"):
        load_checkpoint(bad)
    unknown = save_checkpoint(tmp_path / "unk.pt", _trained_bn_model(), {**CONFIG, "model": "resnet9000"})
    with pytest.raises(CheckpointError, match="resnet9000"):
        load_checkpoint(unknown)


#: The input normalisation recorded by checkpoints of the removed ``--depth-reference table`` experiment.
TABLE_REFERENCE_NORM = "gflab-v2:depth-inpaint-minus-support-plane-clip1,rgb-div255-minus-mean,order-DRGB"


def test_checkpoints_of_the_removed_table_depth_reference_are_refused(tmp_path: Path) -> None:
    """A checkpoint that records the table depth reference (``gflab-v2``) is refused in one line naming the file and
    the removed experiment, by every way of opening it; so is an unknown normalisation. Nothing else changes."""
    from gflab.grasp.predictor import GraspPredictor

    path = save_checkpoint(tmp_path / "table.pt", _trained_bn_model(), {**CONFIG, "input_norm": TABLE_REFERENCE_NORM})
    opens = (read_checkpoint, load_checkpoint, GraspPredictor.from_checkpoint,
             lambda p: create_model_from_checkpoint("grconvnet_test", p))
    for open_ in opens:
        with pytest.raises(CheckpointError) as info:
            open_(path)
        msg = str(info.value)
        assert msg.startswith(f"{path}: made with the table depth reference, removed from gflab") and "\n" not in msg
    with pytest.raises(CheckpointError, match="table depth reference"):
        GraspPredictor(_trained_bn_model(), {**CONFIG, "input_norm": TABLE_REFERENCE_NORM})
    other = save_checkpoint(tmp_path / "other.pt", _trained_bn_model(), {**CONFIG, "input_norm": "depth-minus-median"})
    with pytest.raises(CheckpointError, match="other.pt: model was trained with input normalisation 'depth-minus"):
        load_checkpoint(other)
    absent = save_checkpoint(tmp_path / "absent.pt", _trained_bn_model(),
                             {k: v for k, v in CONFIG.items() if k != "input_norm"})
    assert load_checkpoint(absent)[1]["width_norm"] == 150.0  # older checkpoints without the key: the default


def test_config_must_be_json(tmp_path: Path) -> None:
    model = create_model("ggcnn_test")
    with pytest.raises(CheckpointError, match="JSON"):
        save_checkpoint(tmp_path / "x.pt", model, {**CONFIG, "model": "ggcnn_test", "width_norm": object()})
    with pytest.raises(CheckpointError, match="in_chans"):
        save_checkpoint(tmp_path / "y.pt", model, {"model": "ggcnn_test"})
    assert list(tmp_path.iterdir()) == []


def test_registry_does_not_depend_on_checkpoint() -> None:
    """The import arrow goes checkpoint → registry only (imports inside functions included)."""
    import ast
    import inspect

    import gflab.grasp.checkpoint as ckpt_mod
    import gflab.grasp.registry as reg_mod

    def imported(mod) -> set[str]:
        out = set()
        for node in ast.walk(ast.parse(inspect.getsource(mod))):
            if isinstance(node, ast.ImportFrom) and node.module:
                out.add(node.module)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
        return out

    assert "gflab.grasp.registry" in imported(ckpt_mod)
    assert not any(m.startswith("gflab.grasp.checkpoint") for m in imported(reg_mod))
