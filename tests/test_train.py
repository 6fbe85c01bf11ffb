"""Training tests that fail when training is broken: the model learns (loss and top-1 accuracy on the training
images far better than an untrained model's), --resume restores weights and optimizer state exactly and an interrupted run
ends bit-identical to an uninterrupted one, and two DDP ranks end with identical weights."""

from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from gflab.data.factory import DatasetConfig
from gflab.train import TrainConfig, restore_training_state, train, weights_digest

#: The fields of :class:`DatasetConfig` (``_cfg`` takes them beside TrainConfig's own).
DATA_FIELDS = ("kind", "root", "depth", "split", "test_fraction", "seed", "val_fraction", "max_val_items", "extra_roots")


def _cfg(root: Path, out: Path, **kw) -> TrainConfig:
    data = dict(kind="jacquard", root=str(root), split="image", seed=0, max_val_items=4)
    data.update({k: kw.pop(k) for k in DATA_FIELDS if k in kw})
    data["extra_roots"] = tuple(data.get("extra_roots", ()))
    base = dict(model="graspformer_test", out=str(out), epochs=2, batches_per_epoch=6, batch_size=4, lr=2e-3,
                lr_step=25, size=64, threads=1)
    base.update(kw)
    return TrainConfig(data=DatasetConfig(**data), **base)


def _fixed_view_loss(model: torch.nn.Module, cfg: TrainConfig) -> float:
    """Mean map loss of ``model`` on the un-augmented views of the run's training images."""
    from gflab.data.dataset import GraspMapDataset
    from gflab.data.factory import make_dataset
    from gflab.train import map_loss

    splits = make_dataset(cfg.data)
    ds = GraspMapDataset(splits.train.base, splits.train.indices, size=cfg.size, train=False,
                         width_norm=cfg.width_norm)
    x = torch.stack([ds[k][0] for k in range(len(ds))])
    y = {key: torch.stack([ds[k][1][key] for k in range(len(ds))]) for key in ("quality", "cos", "sin", "width")}
    model.eval()
    with torch.no_grad():
        return float(map_loss(model(x), y)[0])


def _untrained(cfg: TrainConfig) -> torch.nn.Module:
    """The model ``train(cfg)`` starts from (same seed, same builder)."""
    from gflab.grasp.registry import create_model

    torch.manual_seed(cfg.data.seed)
    return create_model(cfg.model, in_chans=4, **cfg.model_kwargs)


def test_training_learns_the_tiny_dataset(tiny_jacquard, tmp_path):
    """200 steps without augmentation on 10 training images. The per-epoch training loss falls; on the fixed views of
    the training images the trained model's loss is less than half the untrained model's, and its top-1 rectangle
    accuracy there is at least 60 % (8/10 on the reference machine) where the untrained model's is at most 20 %
    (0/10). A loop that does not step, steps on the wrong gradients or learns from mismatched (e.g. mirrored)
    targets fails this (mirrored targets reach 2/10)."""
    from gflab.data.factory import make_dataset
    from gflab.eval import evaluate_model
    from gflab.grasp.checkpoint import load_checkpoint

    out = tmp_path / "run"
    cfg = _cfg(tiny_jacquard, out, epochs=8, batches_per_epoch=25, lr=3e-3, augment=False)
    res = train(cfg)
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [int(r["epoch"]) for r in rows] == list(range(8)) and all(int(r["batches"]) == 25 for r in rows)
    losses = [float(r["train_loss"]) for r in rows]
    assert losses[-1] < 0.6 * losses[0], losses
    assert (out / "last.pt").exists() and (out / "best.pt").exists() and (out / "config.json").exists()

    trained, ck_cfg = load_checkpoint(out / "last.pt")
    assert ck_cfg["model"] == "graspformer_test" and ck_cfg["width_norm"] == cfg.width_norm and ck_cfg["size"] == 64
    assert weights_digest(trained) == res["weights_digest"]
    untrained = _untrained(cfg)
    before, after = _fixed_view_loss(untrained, cfg), _fixed_view_loss(trained, cfg)
    assert after < 0.5 * before, (before, after)

    tr = make_dataset(cfg.data).train
    acc = evaluate_model(trained, ck_cfg, tr.base, tr.indices, progress=False)
    acc0 = evaluate_model(untrained, ck_cfg, tr.base, tr.indices, progress=False)
    assert acc["n"] == acc0["n"] == 10
    assert acc0["accuracy"] <= 0.2 and acc["accuracy"] >= 0.6, (acc0["correct"], acc["correct"])


def test_resume_restores_weights_and_optimizer_state(tiny_jacquard, tmp_path):
    from gflab.grasp.checkpoint import read_checkpoint
    from gflab.grasp.registry import create_model

    out = tmp_path / "run"
    cfg = _cfg(tiny_jacquard, out, epochs=1, batches_per_epoch=3)
    train(cfg)
    saved = read_checkpoint(out / "last.pt")
    model = create_model(cfg.model, in_chans=4)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.lr_step, gamma=0.5)
    start, best = restore_training_state(out / "last.pt", model, opt, sched)
    assert start == 1 and best == saved["extra"]["best_acc"]
    for k, v in model.state_dict().items():
        torch.testing.assert_close(v, saved["state_dict"][k], rtol=0, atol=0)
    got, ref = opt.state_dict(), saved["extra"]["optimizer"]
    assert len(got["state"]) == len(list(model.parameters())) == len(ref["state"]) > 0
    for pid, st in ref["state"].items():
        assert set(got["state"][pid]) == set(st) >= {"step", "exp_avg", "exp_avg_sq"}
        for name, val in st.items():
            torch.testing.assert_close(got["state"][pid][name], val, rtol=0, atol=0)
    assert got["param_groups"] == ref["param_groups"]
    assert sched.state_dict() == saved["extra"]["scheduler"]


def test_interrupted_run_resumes_to_the_same_weights(tiny_jacquard, tmp_path, monkeypatch):
    """A run killed right after its first epoch's checkpoint and resumed ends bit-identical (weights and optimizer
    state) to an uninterrupted run of the same length (same seed, CPU, workers=0, with augmentation)."""
    import gflab.grasp.checkpoint as ckpt
    from gflab.grasp.checkpoint import read_checkpoint

    cfg_a = _cfg(tiny_jacquard, tmp_path / "straight", epochs=3, batches_per_epoch=3)
    res_a = train(cfg_a)

    cfg_b = _cfg(tiny_jacquard, tmp_path / "interrupted", epochs=3, batches_per_epoch=3)
    real_save = ckpt.save_checkpoint

    def save_then_die(path, model, config, extra=None, half=False):
        written = real_save(path, model, config, extra=extra, half=half)
        if Path(path).name == "last.pt" and config.get("epoch") == 0:
            raise KeyboardInterrupt("simulated kill after epoch 0")
        return written

    monkeypatch.setattr(ckpt, "save_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        train(cfg_b)
    monkeypatch.setattr(ckpt, "save_checkpoint", real_save)
    res_b = train(cfg_b, resume=True)
    assert [r["epoch"] for r in res_b["epochs"]] == [1, 2]

    a, b = read_checkpoint(res_a["last"]), read_checkpoint(res_b["last"])
    assert a["extra"]["epoch"] == b["extra"]["epoch"] == 2
    for k, v in a["state_dict"].items():
        torch.testing.assert_close(b["state_dict"][k], v, rtol=0, atol=0)
    assert res_a["weights_digest"] == res_b["weights_digest"]
    for pid, st in a["extra"]["optimizer"]["state"].items():
        for name, val in st.items():
            torch.testing.assert_close(b["extra"]["optimizer"]["state"][pid][name], val, rtol=0, atol=0)
    # the kill came before epoch 0's metrics row; the resumed epochs' losses repeat the straight run's
    rows = list(csv.DictReader((tmp_path / "interrupted" / "metrics.csv").open()))
    straight = list(csv.DictReader((tmp_path / "straight" / "metrics.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert [r["train_loss"] for r in rows] == [r["train_loss"] for r in straight[1:]]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_torchrun_two_processes_end_with_the_same_weights(tiny_jacquard, tmp_path):
    out = tmp_path / "ddp"
    code = (
        "import os, sys\n"
        "from gflab.data.factory import DatasetConfig\n"
        "from gflab.train import TrainConfig, train\n"
        f"data = DatasetConfig(kind='jacquard', root={str(tiny_jacquard)!r}, split='image', max_val_items=2)\n"
        f"res = train(TrainConfig(model='ggcnn_test', data=data, out={str(out)!r}, epochs=2, batches_per_epoch=3, "
        "batch_size=2, size=64, threads=1, lr=1e-2))\n"
        f"open(os.path.join({str(tmp_path)!r}, 'digest_' + os.environ['RANK']), 'w').write(res['weights_digest'])\n"
    )
    script = tmp_path / "ddp_train.py"
    script.write_text(code)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2",
                        f"--master_port={_free_port()}", str(script)], capture_output=True, text=True, env=env,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    d0, d1 = (tmp_path / "digest_0").read_text(), (tmp_path / "digest_1").read_text()
    assert d0 == d1, "DDP ranks ended with different weights"
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(rows) == 2

    from gflab.grasp.checkpoint import load_checkpoint
    from gflab.grasp.registry import create_model

    saved, _ = load_checkpoint(out / "last.pt")
    assert weights_digest(saved) == d0  # rank 0's checkpoint holds the common weights
    torch.manual_seed(0)
    assert weights_digest(create_model("ggcnn_test")) != d0  # and they were trained


def test_init_starts_from_a_checkpoint_and_refuses_another_model(tiny_jacquard, tmp_path):
    """``--init``: with a zero learning rate the run ends exactly at the initial checkpoint's weights (not at the
    seeded random initialisation); a checkpoint of another architecture is refused."""
    from gflab.errors import GflabError
    from gflab.grasp.checkpoint import load_checkpoint

    first = train(_cfg(tiny_jacquard, tmp_path / "a", epochs=1, batches_per_epoch=3))
    init_model, _ = load_checkpoint(first["last"])
    res = train(_cfg(tiny_jacquard, tmp_path / "b", epochs=1, batches_per_epoch=2, lr=0.0, init=str(first["last"])))
    assert res["weights_digest"] == weights_digest(init_model)
    assert res["weights_digest"] != weights_digest(_untrained(_cfg(tiny_jacquard, tmp_path / "b")))
    with pytest.raises(GflabError, match="cannot start"):
        train(_cfg(tiny_jacquard, tmp_path / "c", model="ggcnn_test", init=str(first["last"])))


def test_mixed_depth_reads_both_depth_images(tiny_jacquard):
    import numpy as np
    import tifffile

    from gflab.data.jacquard import JacquardDataset

    perfect, stereo = JacquardDataset(tiny_jacquard, depth="perfect"), JacquardDataset(tiny_jacquard, depth="stereo")
    f = stereo.files(0)["stereo_depth"]
    tifffile.imwrite(f, tifffile.imread(f) + np.float32(0.01))  # make the two depth images of image 0 differ
    assert not np.array_equal(perfect[0].depth, stereo[0].depth)
    mixed = JacquardDataset(tiny_jacquard, depth="mixed")
    np.random.seed(0)
    seen = set()
    for _ in range(20):
        d = mixed[0].depth
        seen |= {name for name, ds in (("perfect", perfect), ("stereo", stereo)) if np.array_equal(d, ds[0].depth)}
    assert seen == {"perfect", "stereo"}


def test_mixed_depth_validates_on_stereo(tiny_jacquard, tmp_path):
    from gflab.data.factory import make_dataset
    from gflab.train import validation_base

    cfg = _cfg(tiny_jacquard, tmp_path / "m", depth="mixed")
    splits = make_dataset(cfg.data)
    vb = validation_base(cfg, splits)
    assert vb.depth_kind == "stereo" and splits.train.base.depth_kind == "mixed"
    assert vb.items == splits.val.base.items  # the validation indices mean the same images
    plain = _cfg(tiny_jacquard, tmp_path / "p")
    assert validation_base(plain, make_dataset(plain.data)).depth_kind == "perfect"


def test_training_on_two_roots_records_both(tiny_jacquard, tmp_path):
    """``--root A --root B``: the run trains on both (its description counts their images) and the checkpoint
    records both roots, from which the same split is rebuilt."""
    import shutil

    from gflab.data.factory import make_dataset
    from gflab.eval import split_config
    from gflab.grasp.checkpoint import load_checkpoint

    extra = tmp_path / "extra"
    shutil.copytree(tiny_jacquard, extra)
    res = train(_cfg(tiny_jacquard, tmp_path / "r", epochs=1, batches_per_epoch=1, extra_roots=[str(extra)]))
    _, config = load_checkpoint(res["last"])
    assert config["dataset"]["extra_roots"] == [str(extra)]
    cfg = split_config(config, "jacquard", [tiny_jacquard, extra])
    splits = make_dataset(cfg)
    assert len(splits.all[0].base) == 24 and cfg.split == "image"
    n_train = len(splits.train)
    assert f"({n_train} train /" in config["dataset"]["description"] and str(extra) in config["dataset"]["description"]


def test_map_loss_known_answer():
    """The sum over the four maps of the mean smooth-L1 (β = 1): an error of 0.5 on every quality pixel costs
    0.5 · 0.5² = 0.125, an error of 2 on a quarter of the width map (2 − 0.5) / 4 = 0.375."""
    from gflab.train import map_loss

    target = {k: torch.zeros(2, 1, 8, 8) for k in ("quality", "cos", "sin", "width")}
    pred = {k: v.clone() for k, v in target.items()}
    pred["quality"] += 0.5
    pred["width"][:, :, :4, :4] = 2.0
    total, parts = map_loss(pred, target)
    assert parts == pytest.approx({"quality": 0.125, "cos": 0.0, "sin": 0.0, "width": 0.375})
    assert float(total) == pytest.approx(0.5)


def test_shipped_checkpoint_records_read_as_the_config_training_writes():
    """The shipped weights were recorded before ``TrainConfig`` held a ``DatasetConfig`` (flat ``train`` fields): they
    still load, their ``dataset`` record and their flat fields describe one ``DatasetConfig``, a training config
    holding it writes that same record again, and ``gflab eval`` rebuilds the split from it."""
    from dataclasses import asdict, replace

    from gflab.eval import split_config
    from gflab.grasp.checkpoint import load_checkpoint
    from gflab.train import model_config
    from gflab.weights import default_weights

    _, config = load_checkpoint(default_weights())
    flat = config["train"]
    assert "data" not in flat and flat["dataset"] == "synth"  # the earlier, flat record
    data = DatasetConfig.from_record(config["dataset"])
    assert data == DatasetConfig(kind=flat["dataset"], **{k: flat[k] for k in DATA_FIELDS[1:] if k in flat})
    assert data == DatasetConfig(kind="synth", root="data/synth_ws", depth="mixed", split="object", seed=0)
    cfg = TrainConfig(model=flat["model"], data=data, size=flat["size"], width_norm=flat["width_norm"])
    again = model_config(cfg, config["dataset"]["description"])
    assert again["dataset"] == dict(config["dataset"], extra_roots=[])  # the earlier record lacked the empty list
    assert again["train"]["data"] == asdict(data) and again["input_norm"] == config["input_norm"]
    assert split_config(config, "synth", Path("data/synth_ws"), depth="stereo") == replace(data, depth="stereo")
