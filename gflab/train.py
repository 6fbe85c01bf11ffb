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
from typing import Any

import numpy as np

from gflab.data.factory import DatasetConfig, DatasetSplits, make_dataset
from gflab.errors import DatasetError
from gflab.eval import evaluate_model
from gflab.grasp.maps import DEFAULT_WIDTH_NORM, MAP_KEYS
from gflab.grasp.preprocess import INPUT_NORM


@dataclass
class TrainConfig:
    """All knobs of a training run (JSON-able with :func:`dataclasses.asdict`; stored in every checkpoint).

    Attributes:
        model: registered model name; ``model_kwargs``: its options.
        data: the dataset and its splits (:class:`gflab.data.DatasetConfig`, the same fields ``gflab eval``
            rebuilds the splits from); its ``seed`` also seeds the initialisation and the batches.
        out: run folder.
        epochs, batches_per_epoch, batch_size, lr, lr_step, weight_decay: the recipe (see the module docstring).
        size: model input side, pixels. width_norm: the grasp-width normaliser, pixels (shared with decoding).
        workers: DataLoader worker processes. threads: torch CPU threads (0 = torch's default).
        max_minutes: stop cleanly after this wall time (0 = no limit).
        augment: augment the training views (see :data:`AUGMENT_BY_DATASET` for the CLI's defaults).
        init: a checkpoint of the same model to start from (fine-tuning); "" = random initialisation.
    """

    model: str = "graspformer_s"
    data: DatasetConfig = field(default_factory=DatasetConfig)
    out: str = "runs/train"
    epochs: int = 100
    batches_per_epoch: int = 200
    batch_size: int = 32
    lr: float = 1e-4
    lr_step: int = 25
    weight_decay: float = 1e-2
    size: int = 224
    workers: int = 0
    threads: int = 0
    max_minutes: float = 0.0
    width_norm: float = DEFAULT_WIDTH_NORM
    augment: bool = True
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    init: str = ""


#: Augmentation by dataset when the user does not say: the paper trains Jacquard without augmentation (its 54k
#: images vary enough); Cornell (885 images) needs it in every paper of the field; gflab's synthetic data is ours.
AUGMENT_BY_DATASET = {"jacquard": False, "cornell": True, "synth": True}


def default_augment(dataset: str) -> bool:
    """Whether training on ``dataset`` augments by default (:data:`AUGMENT_BY_DATASET`)."""
    return AUGMENT_BY_DATASET.get(dataset, True)


def map_loss(pred: dict, target: dict):
    """Sum over the four maps of the mean smooth-L1 loss; returns (total, per-map dict of floats)."""
    import torch.nn.functional as F

    parts = {k: F.smooth_l1_loss(pred[k], target[k]) for k in MAP_KEYS}
    total = sum(parts.values())
    return total, {k: float(v.detach()) for k, v in parts.items()}


def model_config(cfg: TrainConfig, base_desc: str) -> dict[str, Any]:
    """The JSON-able config stored in checkpoints: what the predictor needs to reproduce training's input, the
    dataset record ``gflab eval`` rebuilds the splits from (:meth:`gflab.data.DatasetConfig.from_record`; the
    same keys as before ``TrainConfig`` held a ``DatasetConfig``) and the whole training config."""
    return {
        "model": cfg.model, "in_chans": 4, "model_kwargs": dict(cfg.model_kwargs), "width_norm": cfg.width_norm,
        "input_norm": INPUT_NORM, "size": cfg.size,
        "dataset": dict(asdict(cfg.data), extra_roots=list(cfg.data.extra_roots), description=base_desc),
        "train": asdict(cfg),
    }


def validation_base(cfg: TrainConfig, splits: DatasetSplits) -> Any:
    """The base dataset validation reads: the training base, except that ``depth="mixed"`` validates on the stereo
    depth (the deployed sensor), so the accuracy that picks ``best.pt`` is not redrawn at random every epoch. The
    validation indices are the same (the same index of the root). Cornell has one depth and ignores it."""
    base = splits.val.base
    return base.with_depth("stereo") if cfg.data.depth == "mixed" and hasattr(base, "with_depth") else base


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

    from gflab.data.dataset import GraspMapDataset
    from gflab.grasp.registry import create_model

    rank, world, local_rank = _dist_info()
    device = _start_processes(world, local_rank, cfg.threads)
    seed = cfg.data.seed + 1000 * rank
    _seed_all(seed)
    out = Path(cfg.out)
    splits = training_splits(cfg.data)  # a bad root fails here, before --out is made
    out.mkdir(parents=True, exist_ok=True)
    mcfg = model_config(cfg, describe_splits(splits))
    model = create_model(cfg.model, in_chans=4, **cfg.model_kwargs).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(cfg.lr_step, 1), gamma=0.5)
    start_epoch, best_acc = starting_point(cfg, model, opt, sched, resume, rank)
    if rank == 0:
        (out / "config.json").write_text(json.dumps(mcfg, indent=2))
    train_ds = GraspMapDataset(splits.train.base, splits.train.indices, size=cfg.size, train=True,
                               width_norm=cfg.width_norm, seed=seed, augment=cfg.augment)
    net = _data_parallel(model, device, local_rank) if world > 1 else model
    val = (validation_base(cfg, splits), splits.val.indices)
    t_start = time.time()
    deadline = t_start + cfg.max_minutes * 60 if cfg.max_minutes > 0 else math.inf
    history: list[dict[str, Any]] = []
    stopped_early = False
    for epoch in range(start_epoch, cfg.epochs):
        loader = epoch_loader(train_ds, cfg, seed, epoch)
        row, stopped_early = train_epoch(net, opt, loader, cfg, device, epoch, deadline, bar=rank == 0)
        sched.step()
        if rank == 0:
            best_acc = validate_and_save(model, mcfg, val, row, best_acc, (opt, sched, stopped_early), out)
            history.append(row)
        if world > 1:
            stopped_early = _all_ranks_stop(stopped_early, device)
        if stopped_early:
            if rank == 0:
                print(f"[gflab] --max-minutes {cfg.max_minutes} reached; resume with --resume", flush=True)
            break
    if world > 1:
        _end_processes()
    return {"best_val_acc": best_acc, "epochs": history, "last": str(out / "last.pt"), "best": str(out / "best.pt"),
            "seconds": time.time() - t_start, "stopped_early": stopped_early, "weights_digest": weights_digest(model)}


# ---------------------------------------------------------------------------------------------------------------
# the steps of a run

def training_splits(data: DatasetConfig) -> DatasetSplits:
    """:func:`gflab.data.make_dataset` of the run's dataset; DatasetError when it leaves fewer than 2 training
    images."""
    splits = make_dataset(data)
    if len(splits.train) < 2:
        raise DatasetError(f"{data.root}: only {len(splits.train)} training images; need at least 2")
    return splits


def describe_splits(splits: DatasetSplits) -> str:
    """The dataset line recorded in checkpoints: kind, roots and the training/validation sizes."""
    c = splits.config
    return f"{c.kind}:{'+'.join(c.roots)} ({len(splits.train)} train / {len(splits.val)} val images)"


def starting_point(cfg: TrainConfig, model, opt, sched, resume: bool, rank: int) -> tuple[int, float]:
    """(first epoch, best validation accuracy so far): ``--resume`` from ``out/last.pt`` when it exists, else epoch
    0, with the weights of ``cfg.init`` when given (fine-tuning)."""
    last = Path(cfg.out) / "last.pt"
    start_epoch, best_acc = 0, -1.0
    if resume and last.exists():
        start_epoch, best_acc = restore_training_state(last, model, opt, sched)
        if rank == 0:
            print(f"[gflab] resuming {last} at epoch {start_epoch} (best val acc {best_acc:.3f})")
    elif resume and rank == 0:
        print(f"[gflab] --resume: {last} not found, starting fresh")
    if start_epoch == 0 and cfg.init:
        load_init_weights(cfg, model)
        if rank == 0:
            print(f"[gflab] starting from the weights of {cfg.init}")
    return start_epoch, best_acc


def load_init_weights(cfg: TrainConfig, model) -> None:
    """Load the weights of the checkpoint ``cfg.init`` into ``model`` (in place).

    Raises: DatasetError when it holds another model; CheckpointError for a bad file or mismatching weights.
    """
    from gflab.grasp.checkpoint import load_state_into, read_checkpoint

    ck = read_checkpoint(cfg.init, map_location="cpu")
    if (ck.get("config") or {}).get("model") not in (None, cfg.model):
        raise DatasetError(f"{cfg.init}: a {ck['config']['model']} checkpoint cannot start a {cfg.model} run")
    load_state_into(model, {k: v.float() for k, v in ck["state_dict"].items()}, cfg.init)


def epoch_loader(train_ds, cfg: TrainConfig, seed: int, epoch: int):
    """The DataLoader of one epoch: ``batches_per_epoch`` batches drawn with replacement.

    Every epoch's randomness is a function of (seed, rank, epoch) only, so a resumed run repeats the epochs an
    uninterrupted run would have done (with workers=0 bit for bit; workers' seeds come from torch's RNG).
    """
    import torch
    from torch.utils.data import DataLoader, RandomSampler

    _seed_epoch(seed, epoch)
    train_ds.set_epoch(epoch)
    gen = torch.Generator().manual_seed(seed * 100003 + epoch)
    sampler = RandomSampler(train_ds, replacement=True, num_samples=cfg.batches_per_epoch * cfg.batch_size,
                            generator=gen)
    return DataLoader(train_ds, batch_size=cfg.batch_size, sampler=sampler, num_workers=cfg.workers,
                      drop_last=True, persistent_workers=False)


def train_epoch(net, opt, loader, cfg: TrainConfig, device, epoch: int, deadline: float, bar: bool = True
                ) -> tuple[dict[str, Any], bool]:
    """One epoch of optimiser steps; returns (its metrics row: epoch, lr, batches, seconds and the mean training
    losses ``train_loss``, ``train_quality`` ...; whether the ``deadline`` (a ``time.time()``) stopped it early).
    ``bar``: a progress bar on an interactive terminal."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    net.train()
    sums, n_b, t_ep, stopped = {k: 0.0 for k in ("loss", *MAP_KEYS)}, 0, time.time(), False
    with Progress(TextColumn("[bold]epoch {task.fields[ep]}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TextColumn("loss {task.fields[loss]:.4f}"), TextColumn("{task.fields[speed]:.1f} img/s"),
                  TimeRemainingColumn(), disable=not (bar and _tty_progress())) as prog:
        task = prog.add_task("train", total=cfg.batches_per_epoch, ep=epoch, loss=0.0, speed=0.0)
        for x, y, _ in loader:
            loss, parts = map_loss(net(x.to(device)), {k: v.to(device) for k, v in y.items()})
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
                stopped = True
                break
    row: dict[str, Any] = {"epoch": epoch, "lr": opt.param_groups[0]["lr"], "batches": n_b,
                           "seconds": round(time.time() - t_ep, 2)}
    row.update({f"train_{k}": round(v / max(n_b, 1), 6) for k, v in sums.items()})
    return row, stopped


def validate_and_save(model, mcfg: dict[str, Any], val: tuple[Any, list[int]], row: dict[str, Any], best_acc: float,
                      state: tuple[Any, Any, bool], out: Path) -> float:
    """Rank 0's end of an epoch: validation accuracy into ``row`` (``val_acc``), ``last.pt`` (with the optimizer and
    scheduler of ``state`` = (opt, sched, stopped early)), ``best.pt`` when it is the best so far, the row appended
    to ``metrics.csv`` and a log line. Returns the best validation accuracy so far."""
    from gflab.grasp.checkpoint import save_checkpoint

    (base, indices), (opt, sched, partial) = val, state
    acc = evaluate_model(model, mcfg, base, indices, progress=False)["accuracy"] if indices else float("nan")
    row["val_acc"] = round(float(acc), 4)
    is_best = row["val_acc"] > best_acc
    best_acc = max(best_acc, row["val_acc"])
    ck_cfg = dict(mcfg, epoch=row["epoch"], metrics={"val_acc": row["val_acc"], "train_loss": row["train_loss"]})
    extra = {"optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": row["epoch"],
             "best_acc": best_acc, "partial_epoch": partial}
    save_checkpoint(out / "last.pt", model, ck_cfg, extra=extra)
    if is_best:
        save_checkpoint(out / "best.pt", model, ck_cfg)
    metrics = out / "metrics.csv"
    new = not metrics.exists()
    with metrics.open("a", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(row))
        if new:
            wr.writeheader()
        wr.writerow(row)
    print(f"[gflab] epoch {row['epoch']}: loss {row['train_loss']:.4f} val_acc {row['val_acc']:.3f} "
          f"({row['seconds']:.0f}s){' *best' if is_best else ''}", flush=True)
    return best_acc


# ---------------------------------------------------------------------------------------------------------------
# processes, seeds and devices

def _dist_info() -> tuple[int, int, int]:
    """(rank, world_size, local_rank) from torchrun's environment (1 process when absent)."""
    return int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)), int(os.environ.get("LOCAL_RANK", 0))


def _start_processes(world: int, local_rank: int, threads: int):
    """Join torchrun's process group when ``world`` > 1 (nccl on GPUs, gloo on CPU), set the CPU ``threads``
    (0 = torch's default); returns this process's torch device."""
    import torch

    if world > 1:
        import torch.distributed as dist

        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    device = torch.device(f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu")
    if threads > 0:
        torch.set_num_threads(threads)
    return device


def _data_parallel(model, device, local_rank: int):
    """``model`` wrapped in DistributedDataParallel (gradients averaged over the ranks)."""
    import torch

    return torch.nn.parallel.DistributedDataParallel(model, device_ids=[local_rank] if device.type == "cuda" else None)


def _all_ranks_stop(stopped: bool, device) -> bool:
    """Whether any rank stopped early; also keeps the ranks in step while rank 0 validates and writes."""
    import torch
    import torch.distributed as dist

    stop = torch.tensor([1.0 if stopped else 0.0], device=device)
    dist.all_reduce(stop)
    dist.barrier()
    return bool(stop.item() > 0)


def _end_processes() -> None:
    import torch.distributed as dist

    dist.barrier()
    dist.destroy_process_group()


def _seed_all(seed: int) -> None:
    """Seed Python's, numpy's and torch's global RNGs."""
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _seed_epoch(seed: int, epoch: int) -> None:
    """Seed Python's, numpy's and torch's global RNGs from (seed, epoch)."""
    _seed_all((int(seed) * 100003 + int(epoch) * 7919 + 1) % (2**31 - 1))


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
