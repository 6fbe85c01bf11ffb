"""Training smoke tests: the loss falls, checkpoints and metrics are written, --resume continues, DDP runs."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gflab.train import TrainConfig, train


def _cfg(root: Path, out: Path, **kw) -> TrainConfig:
    base = dict(model="graspformer_test", dataset="jacquard", root=str(root), out=str(out), epochs=2,
                batches_per_epoch=6, batch_size=4, lr=2e-3, lr_step=25, split="image", size=64, seed=0,
                threads=1, max_val_items=4)
    base.update(kw)
    return TrainConfig(**base)


def test_loss_falls_and_outputs_written(tiny_jacquard, tmp_path):
    out = tmp_path / "run"
    res = train(_cfg(tiny_jacquard, out, epochs=3))
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(rows) == 3
    assert float(rows[-1]["train_loss"]) < float(rows[0]["train_loss"])
    assert (out / "last.pt").exists() and (out / "best.pt").exists() and (out / "config.json").exists()
    assert 0.0 <= res["best_val_acc"] <= 1.0

    from gflab.grasp.checkpoint import load_checkpoint

    model, cfg = load_checkpoint(out / "best.pt")
    assert cfg["model"] == "graspformer_test" and cfg["width_norm"] > 0 and cfg["size"] == 64


def test_resume_continues(tiny_jacquard, tmp_path):
    out = tmp_path / "run"
    train(_cfg(tiny_jacquard, out, epochs=1))
    train(_cfg(tiny_jacquard, out, epochs=2), resume=True)
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1]


def test_torchrun_two_processes(tiny_jacquard, tmp_path):
    out = tmp_path / "ddp"
    code = (
        "from gflab.train import TrainConfig, train\n"
        f"train(TrainConfig(model='ggcnn_test', dataset='jacquard', root={str(tiny_jacquard)!r}, out={str(out)!r}, "
        "epochs=1, batches_per_epoch=2, batch_size=2, split='image', size=64, threads=1, max_val_items=2))\n"
    )
    script = tmp_path / "ddp_train.py"
    script.write_text(code)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_port=29531",
                        str(script)], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "last.pt").exists()
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(rows) == 1
