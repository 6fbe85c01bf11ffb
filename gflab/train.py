"""Training of grasp detectors: `gflab train`.

Defaults follow the paper's recipe: smooth-L1 on the four maps (summed), AdamW with lr 1e-4 halved every 25 epochs,
100 epochs of 200 batches of 32 images at 224×224. Batches are drawn at random (with replacement) from the training
items each epoch, so an "epoch" is ``batches_per_epoch`` batches whatever the dataset size, as in the paper.

Which defaults are the paper's and which are ours: the loss, optimiser, learning rate and its schedule, epochs,
batches, batch size and input size are the paper's; augmentation is stated per dataset (:data:`AUGMENT_BY_DATASET`:
off for Jacquard as in the paper, on for Cornell and for gflab's synthetic data, our choice); ``--depth mixed``,
``--init`` (fine-tuning from a checkpoint), ``--max-minutes`` and the validation split that picks ``best.pt`` are
gflab's additions (the paper reports its last epoch).

Splits come from :func:`gflab.data.make_dataset` (the same call ``gflab eval`` makes): the test split is held out
first (image-wise or object-wise, seeded) and never touched here; a validation split is carved from the remaining
training items only, and picks ``best.pt``. For gflab's synthetic data, a root
holding ``train/`` and ``test/`` folders is split object-wise by the generator: training and validation use
``train/`` only.

Outputs in the run folder: ``last.pt`` (every epoch, with optimizer/scheduler state for ``--resume``),
``best.pt`` (best validation accuracy), ``metrics.csv`` (one row per epoch) and ``config.json``.

Runs unchanged under ``torchrun`` (DistributedDataParallel; gloo on CPU, nccl on GPUs): each rank draws its own
batches, gradients are averaged, rank 0 validates and writes.
"""

from __future__ import annotations

import csv
import json
import math
import os
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gflab.errors import DatasetError, GflabError
from gflab.grasp.maps import BINS_KEY, DEFAULT_WIDTH_NORM, MAP_KEYS

if TYPE_CHECKING:  # pragma: no cover
    from gflab.data.factory import DatasetConfig


@dataclass
class TrainConfig:
    """All knobs of a training run (JSON-able; stored in every checkpoint)."""

    model: str = "graspformer_s"
    dataset: str = "synth"
    root: str = ""
    out: str = "runs/train"
    epochs: int = 100
    batches_per_epoch: int = 200
    batch_size: int = 32
    lr: float = 1e-4
    lr_step: int = 25
    weight_decay: float = 1e-2
    split: str = "object"
    size: int = 224
    depth: str = "perfect"
    seed: int = 0
    workers: int = 0
    threads: int = 0
    max_minutes: float = 0.0
    width_norm: float = DEFAULT_WIDTH_NORM
    val_fraction: float = 0.1
    test_fraction: float = 0.1
    max_val_items: int = 300
    augment: bool = True
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    init: str = ""  # a checkpoint of the same model to start from (fine-tuning); "" = random initialisation
    extra_roots: list[str] = field(default_factory=list)  # further dataset roots read together with ``root``
    positive_weight: float = 0.0  # grasp pixels weigh 1 + this in the cos/sin/width losses (ours; paper: 0)
    negative_weight: float = 0.0  # object pixels without a grasp weigh 1 + this in the quality loss (ours; paper: 0)
    depth_reference: str = "mean"  # what the depth input is relative to: "mean" (the field's, the paper's) or
    #                                "table" (the supporting plane, ours); see gflab.grasp.preprocess


#: Augmentation by dataset when the user does not say: the paper trains Jacquard without augmentation (its 54k
#: images vary enough); Cornell (885 images) needs it in every paper of the field; gflab's synthetic data is ours.
AUGMENT_BY_DATASET = {"jacquard": False, "cornell": True, "synth": True}


def default_augment(dataset: str) -> bool:
    """Whether training on ``dataset`` augments by default (:data:`AUGMENT_BY_DATASET`)."""
    return AUGMENT_BY_DATASET.get(dataset, True)


def dataset_config(cfg: TrainConfig) -> "DatasetConfig":
    """The :class:`gflab.data.DatasetConfig` of a training run (its dataset, split and validation fields)."""
    from gflab.data.factory import DatasetConfig

    return DatasetConfig(kind=cfg.dataset, root=str(cfg.root), depth=cfg.depth, split=cfg.split,
                         test_fraction=cfg.test_fraction, seed=cfg.seed, val_fraction=cfg.val_fraction,
                         max_val_items=cfg.max_val_items, extra_roots=tuple(str(r) for r in cfg.extra_roots))


# ---------------------------------------------------------------------------------------------------------------
# distributed helpers

def _dist_info() -> tuple[int, int, int]:
    """(rank, world_size, local_rank) from torchrun's environment (1 process when absent)."""
    return int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)), int(os.environ.get("LOCAL_RANK", 0))


def map_loss(pred: dict, target: dict, positive_weight: float = 0.0, negative_weight: float = 0.0):
    """Sum over the maps of the mean smooth-L1 loss; returns (total, per-map dict of floats).

    The four maps always; the angle bins ("bins", B×K×H×W) when the model predicts them, their loss summed over
    the K bins and averaged over pixels (so a pixel weighs as much as in the quality map). ``positive_weight`` λ > 0
    weighs the grasp pixels (quality target > 0) 1 + λ times in the cos, sin and width losses (ours; the paper's
    loss is λ = 0): those maps are read only at grasp peaks, but averaged over the whole image they are mostly
    the background's zeros. ``negative_weight`` μ > 0 weighs the object pixels without a grasp (``target["object"]``
    > 0 and quality target 0) 1 + μ times in the quality loss (ours): the places a top-1 grasp must not land on.
    """
    import torch.nn.functional as F

    def weighted(k: str, extra: float, where):  # mean smooth-L1 of map k, the pixels ``where`` weighing 1 + extra
        w = 1.0 + float(extra) * where.to(pred[k].dtype)
        return (F.smooth_l1_loss(pred[k], target[k], reduction="none") * w).mean()

    parts = {k: F.smooth_l1_loss(pred[k], target[k]) for k in MAP_KEYS}
    if positive_weight > 0:
        for k in ("cos", "sin", "width"):
            parts[k] = weighted(k, positive_weight, target["quality"] > 0)
    if negative_weight > 0:
        if "object" not in target:
            raise ValueError("negative_weight needs the object-mask target (dataset object_mask=True)")
        parts["quality"] = weighted("quality", negative_weight, (target["object"] > 0) & (target["quality"] <= 0))
    if BINS_KEY in pred:
        if BINS_KEY not in target:
            raise ValueError("the model predicts angle bins but the targets have none (dataset angle_bins = 0)")
        parts[BINS_KEY] = F.smooth_l1_loss(pred[BINS_KEY], target[BINS_KEY]) * pred[BINS_KEY].shape[1]
    total = sum(parts.values())
    return total, {k: float(v.detach()) for k, v in parts.items()}


def angle_bins_of(model) -> int:
    """K of a model's angle-bin head ("bins" in its ``heads``), 0 when it has none."""
    heads = getattr(model, "heads", None)
    if heads is None or BINS_KEY not in heads:
        return 0
    return int(heads[BINS_KEY].out_channels)


def init_new_head(model, state: dict) -> list[str]:
    """Let a checkpoint without an angle-bin head start a model with one: the head's parameters missing from
    ``state`` are taken from the model's fresh initialisation (in place). Returns the names so filled; any other
    mismatch is left for the strict load to report."""
    own = model.state_dict()
    filled = [k for k in own if k.startswith(f"heads.{BINS_KEY}.") and k not in state]
    for k in filled:
        state[k] = own[k]
    return filled


def input_norm_for(cfg: TrainConfig) -> str:
    """The input-normalisation identifier of a run's ``depth_reference``; GflabError names the known ones."""
    from gflab.grasp.preprocess import DEPTH_REFERENCES

    if cfg.depth_reference not in DEPTH_REFERENCES:
        raise GflabError(f"unknown depth reference {cfg.depth_reference!r}; use one of {sorted(DEPTH_REFERENCES)}")
    return DEPTH_REFERENCES[cfg.depth_reference]


def model_config(cfg: TrainConfig, base_desc: str) -> dict[str, Any]:
    """The JSON-able config stored in checkpoints: what the predictor needs to reproduce training's input."""
    return {
        "model": cfg.model, "in_chans": 4, "model_kwargs": dict(cfg.model_kwargs), "width_norm": cfg.width_norm,
        "input_norm": input_norm_for(cfg), "size": cfg.size,
        "dataset": {"kind": cfg.dataset, "root": str(cfg.root), "extra_roots": [str(r) for r in cfg.extra_roots],
                    "split": cfg.split, "depth": cfg.depth,
                    "seed": cfg.seed, "test_fraction": cfg.test_fraction, "val_fraction": cfg.val_fraction,
                    "max_val_items": cfg.max_val_items, "description": base_desc},
        "train": asdict(cfg),
    }


def validation_base(cfg: TrainConfig, splits) -> Any:
    """The base dataset validation reads: the training base, except that ``depth="mixed"`` validates on the stereo
    depth (the deployed sensor), so the accuracy that picks ``best.pt`` is not redrawn at random every epoch. The
    validation indices are the same (the same index of the root). Cornell has one depth and ignores it."""
    base = splits.val.base
    return base.with_depth("stereo") if cfg.depth == "mixed" and hasattr(base, "with_depth") else base


def restore_training_state(path: str | Path, model, opt, sched) -> tuple[int, float]:
    """Load a ``last.pt`` written by :func:`train` into ``model``, the optimizer ``opt`` and the scheduler ``sched``.

    Returns (the epoch to start from, the best validation accuracy so far). A checkpoint without optimizer or
    scheduler state (e.g. a ``best.pt``) restores the weights only.

    Raises: CheckpointError for a missing/corrupt file or weights that do not fit ``model``.
    """
    from gflab.grasp.checkpoint import load_state_into, read_checkpoint

    ck = read_checkpoint(path, map_location="cpu")
    load_state_into(model, ck["state_dict"], path)
    ex = ck.get("extra") or {}
    if "optimizer" in ex:
        opt.load_state_dict(ex["optimizer"])
    if "scheduler" in ex:
        sched.load_state_dict(ex["scheduler"])
    return int(ex.get("epoch", -1)) + 1, float(ex.get("best_acc", -1.0))


def train(cfg: TrainConfig, resume: bool = False) -> dict[str, Any]:
    """Run (or resume) a training run.

    Returns the final summary: ``best_val_acc``, ``epochs`` (the metrics rows of the epochs run now), ``last`` and
    ``best`` (checkpoint paths), ``seconds``, ``stopped_early`` and ``weights_digest`` (:func:`weights_digest` of
    this process's final weights; equal on every DDP rank).
    """
    import torch
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    from torch.utils.data import DataLoader, RandomSampler

    from gflab.data.dataset import GraspMapDataset
    from gflab.data.factory import make_dataset
    from gflab.eval import evaluate_model
    from gflab.grasp.checkpoint import save_checkpoint
    from gflab.grasp.registry import create_model

    input_norm_for(cfg)  # an unknown depth reference fails before any work
    rank, world, local_rank = _dist_info()
    distributed = world > 1
    if distributed:
        import torch.distributed as dist

        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend)
    device = torch.device(f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu")
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    seed = cfg.seed + 1000 * rank
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    splits = make_dataset(dataset_config(cfg))
    base, tr_idx, va_idx = splits.train.base, splits.train.indices, splits.val.indices
    val_base = validation_base(cfg, splits)
    if len(tr_idx) < 2:
        raise DatasetError(f"{cfg.root}: only {len(tr_idx)} training images; need at least 2")
    desc = f"{cfg.dataset}:{'+'.join(splits.config.roots)} ({len(tr_idx)} train / {len(va_idx)} val images)"
    mcfg = model_config(cfg, desc)

    try:
        model = create_model(cfg.model, in_chans=4, **cfg.model_kwargs).to(device)
    except TypeError as exc:  # e.g. --angle-bins for a CNN baseline
        raise GflabError(f"model {cfg.model!r} does not take the options {sorted(cfg.model_kwargs)}: {exc}") from exc
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(cfg.lr_step, 1), gamma=0.5)
    start_epoch, best_acc, history = 0, -1.0, []
    last_path, best_path = out / "last.pt", out / "best.pt"
    if resume and last_path.exists():
        start_epoch, best_acc = restore_training_state(last_path, model, opt, sched)
        if rank == 0:
            print(f"[gflab] resuming {last_path} at epoch {start_epoch} (best val acc {best_acc:.3f})")
    elif resume and rank == 0:
        print(f"[gflab] --resume: {last_path} not found, starting fresh")
    if start_epoch == 0 and cfg.init:
        from gflab.grasp.checkpoint import load_state_into, read_checkpoint

        ck = read_checkpoint(cfg.init, map_location="cpu")
        if (ck.get("config") or {}).get("model") not in (None, cfg.model):
            raise DatasetError(f"{cfg.init}: a {ck['config']['model']} checkpoint cannot start a {cfg.model} run")
        state = {k: v.float() for k, v in ck["state_dict"].items()}
        new_head = init_new_head(model, state)
        load_state_into(model, state, cfg.init)
        init_norm = (ck.get("config") or {}).get("input_norm")
        if rank == 0:
            print(f"[gflab] starting from the weights of {cfg.init}"
                  + (f" (the angle-bin head is new: {', '.join(new_head)} initialised fresh)" if new_head else ""))
            if init_norm and init_norm != mcfg["input_norm"]:
                print(f"[gflab] note: {cfg.init} was trained with input normalisation {init_norm!r}; this run "
                      f"prepares inputs as {mcfg['input_norm']!r} (fine-tuning adapts to it)")
    if rank == 0:
        (out / "config.json").write_text(json.dumps(mcfg, indent=2))

    n_bins = angle_bins_of(model)
    train_ds = GraspMapDataset(base, tr_idx, size=cfg.size, train=True, width_norm=cfg.width_norm,
                               seed=seed, augment=cfg.augment, angle_bins=n_bins, input_norm=mcfg["input_norm"],
                               object_mask=cfg.negative_weight > 0)
    net = model
    if distributed:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[local_rank] if device.type == "cuda" else None)

    t_start = time.time()
    deadline = t_start + cfg.max_minutes * 60 if cfg.max_minutes > 0 else math.inf
    metrics_path = out / "metrics.csv"
    stopped_early = False
    for epoch in range(start_epoch, cfg.epochs):
        # every epoch's randomness is a function of (seed, rank, epoch) only, so a resumed run repeats the epochs
        # an uninterrupted run would have done (with workers=0 bit for bit; workers' seeds come from torch's RNG)
        _seed_epoch(seed, epoch)
        train_ds.set_epoch(epoch)
        gen = torch.Generator().manual_seed(seed * 100003 + epoch)
        sampler = RandomSampler(train_ds, replacement=True, num_samples=cfg.batches_per_epoch * cfg.batch_size,
                                generator=gen)
        loader = DataLoader(train_ds, batch_size=cfg.batch_size, sampler=sampler, num_workers=cfg.workers,
                            drop_last=True, persistent_workers=False)
        net.train()
        keys = ("loss", *MAP_KEYS, *((BINS_KEY,) if n_bins else ()))
        sums, n_b, t_ep = {k: 0.0 for k in keys}, 0, time.time()
        with Progress(TextColumn("[bold]epoch {task.fields[ep]}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                      TextColumn("loss {task.fields[loss]:.4f}"), TextColumn("{task.fields[speed]:.1f} img/s"),
                      TimeRemainingColumn(), disable=rank != 0 or not _tty_progress()) as prog:
            task = prog.add_task("train", total=cfg.batches_per_epoch, ep=epoch, loss=0.0, speed=0.0)
            for x, y, _ in loader:
                x = x.to(device)
                y = {k: v.to(device) for k, v in y.items()}
                pred = net(x)
                loss, parts = map_loss(pred, y, cfg.positive_weight, cfg.negative_weight)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                n_b += 1
                sums["loss"] += float(loss.detach())
                for k, v in parts.items():
                    sums[k] += v
                prog.update(task, advance=1, loss=sums["loss"] / n_b,
                            speed=n_b * cfg.batch_size / max(time.time() - t_ep, 1e-6))
                if time.time() > deadline:
                    stopped_early = True
                    break
        sched.step()
        row: dict[str, Any] = {"epoch": epoch, "lr": opt.param_groups[0]["lr"], "batches": n_b,
                               "seconds": round(time.time() - t_ep, 2)}
        row.update({f"train_{k}": round(v / max(n_b, 1), 6) for k, v in sums.items()})
        if rank == 0:
            val = evaluate_model(model, mcfg, val_base, va_idx, progress=False) if va_idx else {"accuracy": float("nan")}
            row["val_acc"] = round(float(val["accuracy"]), 4)
            is_best = row["val_acc"] > best_acc
            best_acc = max(best_acc, row["val_acc"])
            ck_cfg = dict(mcfg, epoch=epoch, metrics={"val_acc": row["val_acc"], "train_loss": row["train_loss"]})
            extra = {"optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": epoch,
                     "best_acc": best_acc, "partial_epoch": stopped_early}
            save_checkpoint(last_path, model, ck_cfg, extra=extra)
            if is_best:
                save_checkpoint(best_path, model, ck_cfg)
            new = not metrics_path.exists()
            with metrics_path.open("a", newline="") as f:
                wr = csv.DictWriter(f, fieldnames=list(row))
                if new:
                    wr.writeheader()
                wr.writerow(row)
            history.append(row)
            print(f"[gflab] epoch {epoch}: loss {row['train_loss']:.4f} val_acc {row['val_acc']:.3f} "
                  f"({row['seconds']:.0f}s){' *best' if is_best else ''}", flush=True)
        if distributed:  # keep ranks in step while rank 0 validates and writes
            import torch.distributed as dist

            stop = torch.tensor([1.0 if stopped_early else 0.0], device=device)
            dist.all_reduce(stop)
            stopped_early = bool(stop.item() > 0)
            dist.barrier()
        if stopped_early:
            if rank == 0:
                print(f"[gflab] --max-minutes {cfg.max_minutes} reached; resume with --resume", flush=True)
            break
    if distributed:
        import torch.distributed as dist

        dist.barrier()
        dist.destroy_process_group()
    return {"best_val_acc": best_acc, "epochs": history, "last": str(last_path), "best": str(best_path),
            "seconds": time.time() - t_start, "stopped_early": stopped_early, "weights_digest": weights_digest(model)}


def _seed_epoch(seed: int, epoch: int) -> None:
    """Seed Python's, numpy's and torch's global RNGs from (seed, epoch)."""
    import torch

    s = (int(seed) * 100003 + int(epoch) * 7919 + 1) % (2**31 - 1)
    random.seed(s)
    np.random.seed(s)
    torch.manual_seed(s)


def weights_digest(model) -> str:
    """SHA-256 (hex) of a model's parameters (names, shapes, float32 bytes, in name order).

    Equal digests mean bit-identical weights, e.g. on every DDP rank after training. Buffers (BatchNorm running
    statistics) are left out: DDP syncs them from rank 0 before each forward, so they legitimately differ after the
    last step.
    """
    import hashlib

    h = hashlib.sha256()
    for name, p in sorted(model.named_parameters(), key=lambda kv: kv[0]):
        a = p.detach().float().cpu().contiguous().numpy()
        h.update(name.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _tty_progress() -> bool:
    """Progress bars only on an interactive terminal (logs of background jobs stay readable)."""
    import sys

    return sys.stdout.isatty() and os.environ.get("GFLAB_NO_PROGRESS") is None
