"""The ``gflab`` command line. A thin front: every command imports its implementation lazily, so
``gflab --help`` never imports torch, open3d, sapien or pinocchio.

Errors a user can fix (bad files, impossible requests) are raised as :class:`gflab.errors.GflabError`
and printed as one clear line with a non-zero exit code.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from gflab.errors import GflabError

app = typer.Typer(
    name="gflab",
    help="gflab: a grasp lab — GraspFormer grasps from RGB-D, RM65-B planning, SAPIEN replay, Rerun recordings.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks (models, planning, simulated grasping, ablations).", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


@app.command()
def grasp(
    scene_dir: Path = typer.Argument(..., help="Capture folder (color.png, depth.png, camera.json)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default runs/<scene>-<timestamp>/)."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Model checkpoint (default: the shipped GraspFormer)."),
    top_k: int = typer.Option(5, "--top-k", help="Number of grasp candidates to consider."),
    no_sim: bool = typer.Option(False, "--no-sim", help="Skip the SAPIEN replay."),
    seed: int = typer.Option(0, "--seed", help="Seed for the replay."),
) -> None:
    """Capture -> point cloud -> GraspFormer -> 6-DoF pose -> plan -> replay -> recording."""
    from gflab.pipeline import run_grasp_cli

    run_grasp_cli(scene_dir, out=out, weights=weights, top_k=top_k, sim=not no_sim, seed=seed)


@app.command()
def detect(
    scene_dir: Path = typer.Argument(..., help="Capture folder."),
    top_k: int = typer.Option(5, "--top-k", help="Number of grasps to report."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the ranked grasps as JSON here."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Model checkpoint (default: shipped)."),
) -> None:
    """Detect ranked 6-DoF grasps in a capture."""
    from gflab.pipeline import run_detect_cli

    run_detect_cli(scene_dir, top_k=top_k, json_out=json_out, weights=weights)


@app.command()
def replay(run_dir: Path = typer.Argument(..., help="A folder written by `gflab grasp`.")) -> None:
    """Replay a saved run in the simulator and re-write its recording."""
    from gflab.pipeline import run_replay_cli

    run_replay_cli(run_dir)


@app.command()
def synth(
    out: Path = typer.Argument(..., help="Output dataset root (Jacquard layout)."),
    n_scenes: int = typer.Option(100, "--n-scenes", help="Number of scenes to make."),
    split: str = typer.Option("train", "--split", help="Object split: train or test."),
    seed: int = typer.Option(0, "--seed", help="Seed; the same seed gives the same dataset."),
    jobs: int = typer.Option(1, "--jobs", help="Worker processes."),
    kind: str = typer.Option("mixed", "--kind", help="single | clutter | mixed."),
    size: int = typer.Option(224, "--size", help="Image size in pixels (square top-down renders)."),
    renderer: str = typer.Option("auto", "--renderer", help="auto | sapien | open3d."),
    noise: bool = typer.Option(True, "--noise/--no-noise", help="Stereo-like depth noise and holes."),
    views: int = typer.Option(1, "--views", help="Camera views per scene (images per scene folder)."),
    max_open: float = typer.Option(0.085, "--max-open", help="Gripper stroke the labels assume, metres."),
) -> None:
    """Generate labelled synthetic grasp data in the Jacquard format (resumable)."""
    from gflab.data.synth.generate import generate_dataset

    generate_dataset(out, n_scenes=n_scenes, split=split, seed=seed, jobs=jobs, kind=kind, size=size,
                     renderer=renderer, noise=noise, views=views, max_open=max_open)


@app.command()
def train(
    model: str = typer.Option("graspformer_s", "--model", help="Registered model name (see `gflab models`)."),
    dataset: str = typer.Option("synth", "--dataset", help="jacquard | cornell | synth."),
    root: Path = typer.Option(..., "--root", help="Dataset root."),
    out: Path = typer.Option(..., "--out", help="Run folder (checkpoints, metrics.csv)."),
    epochs: int = typer.Option(100, "--epochs"),
    batches_per_epoch: int = typer.Option(200, "--batches-per-epoch"),
    batch_size: int = typer.Option(32, "--batch-size"),
    lr: float = typer.Option(1e-4, "--lr"),
    lr_step: int = typer.Option(25, "--lr-step", help="Halve the learning rate every this many epochs."),
    split: str = typer.Option("object", "--split", help="object | image: how the test split is held out."),
    size: int = typer.Option(224, "--size", help="Input size."),
    depth: str = typer.Option("perfect", "--depth", help="Jacquard depth: perfect | stereo."),
    seed: int = typer.Option(0, "--seed"),
    resume: bool = typer.Option(False, "--resume", help="Continue from RUN_DIR/last.pt."),
    workers: int = typer.Option(0, "--workers", help="DataLoader worker processes."),
    threads: int = typer.Option(0, "--threads", help="torch CPU threads (0 = default)."),
    max_minutes: float = typer.Option(0.0, "--max-minutes", help="Stop cleanly after this wall time (0 = no limit)."),
) -> None:
    """Train a grasp detector (paper recipe by default)."""
    from gflab.train import TrainConfig, train as run_train

    cfg = TrainConfig(model=model, dataset=dataset, root=str(root), out=str(out), epochs=epochs,
                      batches_per_epoch=batches_per_epoch, batch_size=batch_size, lr=lr, lr_step=lr_step,
                      split=split, size=size, depth=depth, seed=seed, workers=workers, threads=threads,
                      max_minutes=max_minutes)
    run_train(cfg, resume=resume)


@app.command("eval")
def eval_cmd(
    weights: Optional[Path] = typer.Option(None, "--weights", help="Checkpoint (default: shipped GraspFormer)."),
    dataset: str = typer.Option("synth", "--dataset", help="jacquard | cornell | synth."),
    root: Path = typer.Option(..., "--root", help="Dataset root."),
    split: str = typer.Option("test", "--split", help="test (the held-out split) | all (every image)."),
    split_kind: str = typer.Option("object", "--split-kind", help="object | image (how test was held out)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    save_overlays: Optional[Path] = typer.Option(None, "--save-overlays", help="Folder for overlay images."),
    depth: str = typer.Option("perfect", "--depth", help="Jacquard depth: perfect | stereo."),
    seed: int = typer.Option(0, "--seed", help="Split seed (must match training)."),
) -> None:
    """Top-1 rectangle-metric accuracy on an untouched split."""
    from gflab.eval import evaluate_cli

    evaluate_cli(weights=weights, dataset=dataset, root=root, split=split, split_kind=split_kind,
                 json_out=json_out, save_overlays=save_overlays, depth=depth, seed=seed)


@app.command()
def models() -> None:
    """List the registered grasp models."""
    from gflab.grasp.registry import list_models

    for name in list_models(include_test=True):
        typer.echo(name)


@bench_app.command("models")
def bench_models(json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here.")) -> None:
    """Parameters, GFLOPs and CPU latency of every model; HIGSA vs softmax attention scaling."""
    from gflab.grasp.bench import run_model_bench

    run_model_bench(json_out)


@bench_app.command("plan")
def bench_plan(json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here.")) -> None:
    """Planning time and success rate over a grid of top-down grasps."""
    from gflab.robot.bench import run_plan_bench

    run_plan_bench(json_out)


@bench_app.command("sim")
def bench_sim(
    n: int = typer.Option(10, "--n", help="Number of fresh synthetic scenes (trials)."),
    objects: str = typer.Option("test", "--objects", help="Object split: test (unseen in training) | train."),
    seed: int = typer.Option(0, "--seed", help="Seed of the trial set (scene seeds are derived from it)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Model checkpoint (default: the shipped GraspFormer)."),
    keep: Optional[Path] = typer.Option(None, "--keep", help="Keep the scenes and runs in this folder (default: temp)."),
    n_objects: int = typer.Option(3, "--n-objects", help="Objects per scene (1..8)."),
    noise: bool = typer.Option(True, "--noise/--no-noise", help="D435i-like depth noise in the captures."),
    oracle: bool = typer.Option(False, "--oracle", help="Use the scenes' reference grasps instead of the model "
                                                       "(upper bound of lifting, planning and replay)."),
    top_k: int = typer.Option(5, "--top-k", help="Grasp candidates per scene, as `gflab grasp`."),
) -> None:
    """Simulated grasp success rate: the full `gflab grasp` chain on N fresh synthetic scenes."""
    from gflab.bench_sim import run_sim_bench_cli

    run_sim_bench_cli(n, objects, seed, json_out, weights, keep, n_objects=n_objects, noise=noise, oracle=oracle,
                      top_k=top_k)


@bench_app.command("ablation")
def bench_ablation(
    budget_batches: int = typer.Option(600, "--budget-batches", help="Training batches per variant, the same for "
                                       "all (rounded up to even; about 0.5 s each at the defaults on this CPU)."),
    size: int = typer.Option(128, "--size", help="Input size in pixels (multiple of 32)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    root: Optional[Path] = typer.Option(None, "--root", help="Synthetic data root with train/ and test/ (default: "
                                                             "data/synth, or a small generated one when absent)."),
    model: str = typer.Option("graspformer_s", "--model", help="GraspFormer variant to ablate."),
    batch_size: int = typer.Option(16, "--batch-size"),
    lr: float = typer.Option(5e-4, "--lr", help="AdamW learning rate (halved for the second half of the budget)."),
    variants: Optional[str] = typer.Option(None, "--variants", help="Comma-separated subset of the variants."),
    max_test: int = typer.Option(0, "--max-test", help="Evaluate on the first N test images only (0 = all)."),
    seed: int = typer.Option(0, "--seed"),
    threads: int = typer.Option(0, "--threads", help="torch CPU threads (0 = default)."),
    keep: Optional[Path] = typer.Option(None, "--keep", help="Keep the variants' run folders here (default: temp)."),
) -> None:
    """DCM ablations and HIGSA vs softmax attention: same budget, same data, top-1 accuracy and parameters."""
    from gflab.bench_ablation import run_ablation_cli

    run_ablation_cli(budget_batches=budget_batches, size=size, json_out=json_out, root=root, model=model,
                     batch_size=batch_size, lr=lr, variants=variants, max_test=max_test, seed=seed, threads=threads,
                     keep=keep)


def main() -> None:
    """Console-script entry point: run the app, turning GflabError into a clean message and exit code 2."""
    try:
        app()
    except GflabError as e:
        typer.secho(f"gflab: error: {e}", fg=typer.colors.RED, err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        typer.secho("gflab: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
