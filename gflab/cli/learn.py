"""Commands that make data and models: ``synth``, ``train``, ``eval``, ``models``."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from gflab.cli.app import EPILOG, app
from gflab.cli.options import Camera, Catalogue, Dataset, Depth, ImageDepth, JsonOpt, Objects, Renderer, Scene, Split
from gflab.data.factory import DatasetConfig


class EvalSplit(str, Enum):
    """Which images ``gflab eval`` scores."""

    test = "test"
    all = "all"


@app.command(epilog=EPILOG)
def synth(
    out: Path = typer.Argument(..., help="Output dataset root (Jacquard layout)."),
    n_scenes: int = typer.Option(100, "--n-scenes", help="Number of scenes to make."),
    split: Objects = typer.Option(Objects.train, "--split", help="Object split the scenes draw from: train, test, "
                                  "or a half of test (test-dev to choose on, test-report for figures)."),
    seed: int = typer.Option(0, "--seed", help="Seed; the same seed gives the same dataset."),
    jobs: int = typer.Option(1, "--jobs", min=1, help="Worker processes."),
    kind: Scene = typer.Option(Scene.mixed, "--kind", help="Scene layout: one object, clutter, both (mixed), or "
                               "dense (8-20 objects touching, stacks of two, totes and small tables: the layout of "
                               "bench sim --kind dense; workspace camera, open3d renderer)."),
    size: int = typer.Option(224, "--size", help="Image size in pixels (square top-down renders)."),
    renderer: Renderer = typer.Option(Renderer.auto, "--renderer", help="Image renderer (sapien needs Vulkan)."),
    noise: bool = typer.Option(True, "--noise/--no-noise", help="Stereo-like depth noise and holes."),
    views: int = typer.Option(1, "--views", help="Camera views per scene (images per scene folder)."),
    max_open: Optional[float] = typer.Option(None, "--max-open", help="Gripper stroke the labels assume, metres "
                                             "(default: the robot's gripper, 0.066 m)."),
    camera: Camera = typer.Option(Camera.workspace, "--camera", help="workspace: oblique to top-down "
                                       "(35-90 deg), any azimuth, aimed at the table; topdown: tilt <= 6 deg, "
                                       "centred (the older data)."),
    shard: Optional[str] = typer.Option(None, "--shard", metavar="K/N", help="Make only the K-th of N disjoint "
                                        "parts (scenes i with i % N == K-1), e.g. one per Slurm array task."),
    catalogue: Catalogue = typer.Option(Catalogue.standard, "--catalogue", help="Object catalogue: standard, or "
                                        "large (1500 more procedural and 900 more household shapes, the same "
                                        "object-wise split)."),
    elevation: Optional[tuple[float, float]] = typer.Option(None, "--elevation", metavar="LOW HIGH",
                                                            help="Workspace cameras' elevation range, degrees "
                                                            "(90 = straight down; default 35 90), e.g. 35 60 for "
                                                            "oblique views only."),
) -> None:
    """Generate labelled synthetic grasp data in the Jacquard format (resumable)."""
    from gflab.data.synth.generate import generate_dataset

    generate_dataset(out, n_scenes=n_scenes, split=split.value, seed=seed, jobs=jobs, kind=kind.value, size=size,
                     renderer=renderer.value, noise=noise, views=views, max_open=max_open, camera=camera.value,
                     shard=_parse_shard(shard), catalogue=catalogue.value, elevation=elevation)


def _parse_shard(text: Optional[str]) -> Optional[tuple[int, int]]:
    if text is None:
        return None
    try:
        k, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise typer.BadParameter(f"{text!r}: give the shard as K/N, e.g. 3/8", param_hint="--shard") from None
    if not 1 <= k <= n:
        raise typer.BadParameter(f"{text!r}: K must be between 1 and N", param_hint="--shard")
    return k, n


@app.command(epilog=EPILOG)
def train(
    model: str = typer.Option("graspformer_s", "--model", help="Registered model name (see `gflab models`)."),
    dataset: Dataset = typer.Option(Dataset.synth, "--dataset", help="Dataset format of --root."),
    root: list[Path] = typer.Option(..., "--root", metavar="<path>", help="Dataset root; repeat to train on "
                                    "several as one (their splits pooled, ids prefixed by each root's name)."),
    out: Path = typer.Option(..., "--out", help="Run folder (checkpoints, metrics.csv)."),
    epochs: int = typer.Option(100, "--epochs", min=1, help="Epochs (paper: 100)."),
    batches_per_epoch: int = typer.Option(200, "--batches-per-epoch", min=1, help="Batches per epoch (paper: 200)."),
    batch_size: int = typer.Option(32, "--batch-size", min=1, help="Images per batch (paper: 32)."),
    lr: float = typer.Option(1e-4, "--lr", help="AdamW learning rate (paper: 1e-4)."),
    lr_step: int = typer.Option(25, "--lr-step", help="Halve the learning rate every this many epochs."),
    split: Split = typer.Option(Split.object, "--split", help="How the test split is held out."),
    size: int = typer.Option(224, "--size", help="Input size in pixels (multiple of 32)."),
    depth: Depth = typer.Option(Depth.perfect, "--depth", help="Jacquard depth image (mixed: perfect or "
                                     "stereo at random per image read)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the splits, the initialisation and the batches."),
    resume: bool = typer.Option(False, "--resume", help="Continue from RUN_DIR/last.pt."),
    init: Optional[Path] = typer.Option(None, "--init", help="Start from this checkpoint's weights (fine-tuning; "
                                        "same model)."),
    augment: Optional[bool] = typer.Option(None, "--augment/--no-augment", help="Rotation, zoom, crop and flip "
                                           "augmentation (default per dataset: off for jacquard as in the paper, "
                                           "on for synth and cornell)."),
    workers: int = typer.Option(0, "--workers", help="DataLoader worker processes."),
    threads: int = typer.Option(0, "--threads", help="torch CPU threads (0 = default)."),
    max_minutes: float = typer.Option(0.0, "--max-minutes", help="Stop cleanly after this wall time (0 = no limit)."),
) -> None:
    """Train a grasp detector (paper recipe by default)."""
    from gflab.train import TrainConfig, default_augment, train as run_train

    data = DatasetConfig(kind=dataset.value, root=str(root[0]), extra_roots=tuple(str(r) for r in root[1:]),
                         split=split.value, depth=depth.value, seed=seed)
    cfg = TrainConfig(model=model, data=data, out=str(out), epochs=epochs, batches_per_epoch=batches_per_epoch,
                      batch_size=batch_size, lr=lr, lr_step=lr_step, size=size, workers=workers, threads=threads,
                      max_minutes=max_minutes, init=str(init) if init else "",
                      augment=default_augment(dataset.value) if augment is None else augment)
    run_train(cfg, resume=resume)


@app.command("eval", epilog=EPILOG)
def eval_cmd(
    weights: Optional[Path] = typer.Option(None, "--weights", help="Checkpoint (default: shipped GraspFormer)."),
    dataset: Dataset = typer.Option(Dataset.synth, "--dataset", help="Dataset format of --root."),
    root: list[Path] = typer.Option(..., "--root", metavar="<path>", help="Dataset root; repeat for several read "
                                    "as one (as training combined them: give the same roots in the same order)."),
    split: EvalSplit = typer.Option(EvalSplit.test, "--split", help="test: the held-out split; all: every image."),
    split_kind: Optional[Split] = typer.Option(None, "--split-kind", help="How the test split was held out "
                                                   "(default: the checkpoint's when --root is its training data, "
                                                   "else object)."),
    json_out: JsonOpt = None,
    save_overlays: Optional[Path] = typer.Option(None, "--save-overlays", help="Folder for overlay images."),
    depth: ImageDepth = typer.Option(ImageDepth.perfect, "--depth", help="Jacquard depth image."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Split seed (default: the checkpoint's when --root is "
                                       "its training data, else 0)."),
    model: Optional[str] = typer.Option(None, "--model", help="Evaluate a parameter-free baseline instead of a "
                                        "checkpoint: geometric or center_guess."),
) -> None:
    """Top-1 rectangle-metric accuracy on an untouched split."""
    from gflab.eval import evaluate_cli

    evaluate_cli(weights=weights, dataset=dataset.value, root=root, split=split.value,
                 split_kind=split_kind.value if split_kind else None, json_out=json_out,
                 save_overlays=save_overlays, depth=depth.value, seed=seed, model_name=model)


@app.command(epilog=EPILOG)
def models() -> None:
    """List the registered grasp models."""
    from gflab.grasp.registry import list_models

    for name in list_models(include_test=True):
        typer.echo(name)
