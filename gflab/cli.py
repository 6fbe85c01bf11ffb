"""The ``gflab`` command line. A thin front: every command imports its implementation lazily, so
``gflab --help`` never imports torch, open3d, sapien or pinocchio.

Exit codes: 0 success; 1 a gflab error (bad input, no feasible grasp: one clear line on stderr); 2 a command-line
usage error (unknown option, bad choice: typer's message); 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from gflab.errors import GflabError

EXIT_ERROR = 1
EXIT_INTERRUPTED = 130
EPILOG = ("Exit codes: 0 success, 1 gflab error (bad input, no feasible grasp), 2 command-line usage error, "
          "130 interrupted.")

app = typer.Typer(
    name="gflab",
    help="gflab: a grasp lab — GraspFormer grasps from RGB-D, RM65-B planning, SAPIEN replay, Rerun recordings.",
    epilog=EPILOG,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks (models, planning, simulated grasping, ablations, data generation).",
                        epilog=EPILOG, no_args_is_help=True)
app.add_typer(bench_app, name="bench")


class DatasetKind(str, Enum):
    """Datasets ``gflab train``/``eval`` read."""

    jacquard = "jacquard"
    cornell = "cornell"
    synth = "synth"


class SplitKind(str, Enum):
    """How a test split is held out."""

    object = "object"
    image = "image"


class EvalSplit(str, Enum):
    """Which images ``gflab eval`` scores."""

    test = "test"
    all = "all"


class DepthKind(str, Enum):
    """Which Jacquard depth image is read."""

    perfect = "perfect"
    stereo = "stereo"


class DepthReference(str, Enum):
    """What the depth input is relative to (see gflab.grasp.preprocess)."""

    mean = "mean"
    table = "table"


class TrainDepth(str, Enum):
    """Which Jacquard depth image training reads (mixed: either, at random per read)."""

    perfect = "perfect"
    stereo = "stereo"
    mixed = "mixed"


class ObjectSet(str, Enum):
    """Object split of synthetic scenes."""

    test = "test"
    train = "train"


class SceneKind(str, Enum):
    """Synthetic scene layouts."""

    single = "single"
    clutter = "clutter"
    mixed = "mixed"


class SynthCamera(str, Enum):
    """Camera placement of synthetic scenes."""

    workspace = "workspace"
    topdown = "topdown"


class Renderer(str, Enum):
    """Renderer of synthetic images."""

    auto = "auto"
    sapien = "sapien"
    open3d = "open3d"


class Physics(str, Enum):
    """Physics presets of the replay (gflab.sim.judge.PHYSICS)."""

    nominal = "nominal"
    lenient = "lenient"


PHYSICS_HELP = ("Replay physics: nominal (mu 0.5, masses from volume x density, the retreat carried out) or lenient "
                "(mu 0.8, no retreat; the earlier settings).")

TOP_K_HELP = ("How many 6-DoF grasp candidates to keep, report and try in planning, best first (the detector decodes "
              "up to 4x as many image grasps to find them).")


@app.command(epilog=EPILOG)
def grasp(
    scene_dir: Path = typer.Argument(..., help="Capture folder (color.png, depth.png, camera.json)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default runs/<scene>-<timestamp>/)."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Model checkpoint (default: the shipped GraspFormer), or a parameter-free baseline: geometric."),
    top_k: int = typer.Option(8, "--top-k", min=1, help=TOP_K_HELP),
    no_sim: bool = typer.Option(False, "--no-sim", help="Skip the SAPIEN replay."),
    physics: Physics = typer.Option(Physics.nominal, "--physics", help=PHYSICS_HELP),
    trials: int = typer.Option(1, "--trials", min=1, help="Replay the chosen grasp this many times, perturbed from "
                               "the second on (object poses, friction, masses, tcp offset); 1 = one exact replay."),
    seed: int = typer.Option(0, "--seed", help="Seed of the perturbed trials (the same seed repeats them)."),
    stills: bool = typer.Option(False, "--stills", help="Also write PNG stills of the 3-D view (pre-grasp, closed, "
                                "lifted) next to overlay.png, rendered by Rerun's headless viewer."),
) -> None:
    """Capture -> point cloud -> GraspFormer -> 6-DoF pose -> plan -> replay -> recording."""
    import time

    from gflab.console import print_run
    from gflab.pipeline import run_grasp
    from gflab.sim.judge import physics_preset

    t0 = time.perf_counter()
    run = run_grasp(scene_dir, out=out, weights=weights, top_k=top_k, sim=not no_sim,
                    replay_config=physics_preset(physics.value), trials=trials, seed=seed, stills=stills)
    print_run(run, f"gflab grasp {scene_dir}", time.perf_counter() - t0)


@app.command(epilog=EPILOG)
def detect(
    scene_dir: Path = typer.Argument(..., help="Capture folder."),
    top_k: int = typer.Option(8, "--top-k", min=1, help=TOP_K_HELP),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the ranked grasps as JSON here."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Model checkpoint (default: shipped), or a parameter-free baseline: geometric."),
) -> None:
    """Detect ranked 6-DoF grasps in a capture."""
    from gflab.console import print_detections
    from gflab.errors import NoGraspError
    from gflab.fileio import atomic_write_json
    from gflab.pipeline import Stages, run_detect
    from gflab.runs import pose_json

    det = run_detect(scene_dir, weights=weights, top_k=top_k, stages=Stages(verbose=True))
    print_detections(det, str(scene_dir))
    if not det.poses:
        raise NoGraspError(f"{scene_dir}: no grasp found")
    if json_out is not None:
        has_base = det.T_base_camera is not None
        doc = {"scene": str(scene_dir), "weights": det.weights, "mounting": det.mounting,
               "T_base_camera": None if det.T_base_camera is None else det.T_base_camera.tolist(),
               "grasps": [pose_json(p, i + 1, f, has_base) for i, (p, f) in enumerate(zip(det.poses,
                                                                                         det.collision_free))]}
        typer.echo(f"wrote {atomic_write_json(json_out, doc)}")


@app.command(epilog=EPILOG)
def replay(run_dir: Path = typer.Argument(..., help="A folder written by `gflab grasp`."),
           physics: Physics = typer.Option(Physics.nominal, "--physics", help=PHYSICS_HELP),
           stills: bool = typer.Option(False, "--stills", help="Also rewrite the PNG stills of the 3-D view.")) -> None:
    """Replay a saved run in the simulator from what its folder saved (no weights, no detection); rewrites its
    recording and the sim block of its grasp.json."""
    from gflab.console import replay_line
    from gflab.pipeline import replay_run
    from gflab.sim.judge import physics_preset

    result = replay_run(run_dir, config=physics_preset(physics.value), stills=stills)
    typer.echo(f"replay: {replay_line(result)}; wrote {run_dir / 'run.rrd'}")


@app.command(epilog=EPILOG)
def view(
    paths: list[Path] = typer.Argument(..., help="Run folders (written by `gflab grasp`) or .rrd recordings."),
    port: int = typer.Option(9090, "--port", help="HTTP port of the web viewer."),
    grpc_port: int = typer.Option(9876, "--grpc-port", help="Port the recordings are served on (gRPC)."),
    bind: str = typer.Option("127.0.0.1", "--bind", help="Address to listen on (0.0.0.0: every interface)."),
) -> None:
    """Review runs in a browser: host Rerun's web viewer with the recordings (offline; Ctrl-C stops)."""
    from gflab.view import view as serve

    serve(list(paths), port=port, grpc_port=grpc_port, bind=bind)


@app.command(epilog=EPILOG)
def synth(
    out: Path = typer.Argument(..., help="Output dataset root (Jacquard layout)."),
    n_scenes: int = typer.Option(100, "--n-scenes", help="Number of scenes to make."),
    split: ObjectSet = typer.Option(ObjectSet.train, "--split", help="Object split the scenes draw from."),
    seed: int = typer.Option(0, "--seed", help="Seed; the same seed gives the same dataset."),
    jobs: int = typer.Option(1, "--jobs", min=1, help="Worker processes."),
    kind: SceneKind = typer.Option(SceneKind.mixed, "--kind", help="Scene layout: one object, clutter, or both."),
    size: int = typer.Option(224, "--size", help="Image size in pixels (square top-down renders)."),
    renderer: Renderer = typer.Option(Renderer.auto, "--renderer", help="Image renderer (sapien needs Vulkan)."),
    noise: bool = typer.Option(True, "--noise/--no-noise", help="Stereo-like depth noise and holes."),
    views: int = typer.Option(1, "--views", help="Camera views per scene (images per scene folder)."),
    max_open: Optional[float] = typer.Option(None, "--max-open", help="Gripper stroke the labels assume, metres "
                                             "(default: the robot's gripper, 0.066 m)."),
    camera: SynthCamera = typer.Option(SynthCamera.workspace, "--camera", help="workspace: oblique to top-down "
                                       "(35-90 deg), any azimuth, aimed at the table; topdown: tilt <= 6 deg, "
                                       "centred (the older data)."),
    shard: Optional[str] = typer.Option(None, "--shard", metavar="K/N", help="Make only the K-th of N disjoint "
                                        "parts (scenes i with i % N == K-1), e.g. one per Slurm array task."),
    more_shapes: bool = typer.Option(False, "--more-shapes", help="Draw from the larger catalogue: 1500 more "
                                     "procedural and 900 more household shapes (same object-wise split)."),
    elevation: Optional[tuple[float, float]] = typer.Option(None, "--elevation", metavar="LOW HIGH",
                                                            help="Workspace cameras' elevation range, degrees "
                                                            "(90 = straight down; default 35 90), e.g. 35 60 for "
                                                            "oblique views only."),
) -> None:
    """Generate labelled synthetic grasp data in the Jacquard format (resumable)."""
    from gflab.data.synth.generate import generate_dataset

    generate_dataset(out, n_scenes=n_scenes, split=split.value, seed=seed, jobs=jobs, kind=kind.value, size=size,
                     renderer=renderer.value, noise=noise, views=views, max_open=max_open, camera=camera.value,
                     shard=_parse_shard(shard), more_shapes=more_shapes, elevation=elevation)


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
    dataset: DatasetKind = typer.Option(DatasetKind.synth, "--dataset", help="Dataset format of --root."),
    root: list[Path] = typer.Option(..., "--root", metavar="<path>", help="Dataset root; repeat to train on "
                                    "several as one (their splits pooled, ids prefixed by each root's name)."),
    out: Path = typer.Option(..., "--out", help="Run folder (checkpoints, metrics.csv)."),
    epochs: int = typer.Option(100, "--epochs", min=1, help="Epochs (paper: 100)."),
    batches_per_epoch: int = typer.Option(200, "--batches-per-epoch", min=1, help="Batches per epoch (paper: 200)."),
    batch_size: int = typer.Option(32, "--batch-size", min=1, help="Images per batch (paper: 32)."),
    lr: float = typer.Option(1e-4, "--lr", help="AdamW learning rate (paper: 1e-4)."),
    lr_step: int = typer.Option(25, "--lr-step", help="Halve the learning rate every this many epochs."),
    split: SplitKind = typer.Option(SplitKind.object, "--split", help="How the test split is held out."),
    size: int = typer.Option(224, "--size", help="Input size in pixels (multiple of 32)."),
    depth: TrainDepth = typer.Option(TrainDepth.perfect, "--depth", help="Jacquard depth image (mixed: perfect or "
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
    angle_bins: int = typer.Option(0, "--angle-bins", min=0, help="GraspFormer only: add a head of this many "
                                   "opening-angle bins (one quality map per bin; ours, not the paper's); 0 = none."),
    positive_weight: float = typer.Option(0.0, "--positive-weight", min=0.0, help="Grasp pixels weigh 1 + this "
                                          "in the angle and width losses (ours; the paper's loss: 0)."),
    negative_weight: float = typer.Option(0.0, "--negative-weight", min=0.0, help="Object pixels without a grasp "
                                          "weigh 1 + this in the quality loss (ours; the paper's loss: 0)."),
    depth_reference: DepthReference = typer.Option(DepthReference.mean, "--depth-reference", help="Depth input "
                                                   "relative to its mean (the paper's) or to the supporting plane "
                                                   "fitted in each image (table; ours: flat whatever the camera's "
                                                   "tilt). Stored in the checkpoint; inference follows it."),
) -> None:
    """Train a grasp detector (paper recipe by default)."""
    from gflab.train import TrainConfig, default_augment, train as run_train

    cfg = TrainConfig(model=model, dataset=dataset.value, root=str(root[0]), extra_roots=[str(r) for r in root[1:]],
                      out=str(out), epochs=epochs,
                      batches_per_epoch=batches_per_epoch, batch_size=batch_size, lr=lr, lr_step=lr_step,
                      split=split.value, size=size, depth=depth.value, seed=seed, workers=workers, threads=threads,
                      max_minutes=max_minutes, init=str(init) if init else "",
                      augment=default_augment(dataset.value) if augment is None else augment,
                      model_kwargs={"angle_bins": angle_bins} if angle_bins else {},
                      depth_reference=depth_reference.value, positive_weight=positive_weight,
                      negative_weight=negative_weight)
    run_train(cfg, resume=resume)


@app.command("eval", epilog=EPILOG)
def eval_cmd(
    weights: Optional[Path] = typer.Option(None, "--weights", help="Checkpoint (default: shipped GraspFormer)."),
    dataset: DatasetKind = typer.Option(DatasetKind.synth, "--dataset", help="Dataset format of --root."),
    root: list[Path] = typer.Option(..., "--root", metavar="<path>", help="Dataset root; repeat for several read "
                                    "as one (as training combined them: give the same roots in the same order)."),
    split: EvalSplit = typer.Option(EvalSplit.test, "--split", help="test: the held-out split; all: every image."),
    split_kind: Optional[SplitKind] = typer.Option(None, "--split-kind", help="How the test split was held out "
                                                   "(default: the checkpoint's when --root is its training data, "
                                                   "else object)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    save_overlays: Optional[Path] = typer.Option(None, "--save-overlays", help="Folder for overlay images."),
    depth: DepthKind = typer.Option(DepthKind.perfect, "--depth", help="Jacquard depth image."),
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


@bench_app.command(epilog=EPILOG, name="models")
def bench_models(json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here.")) -> None:
    """Parameters, GFLOPs and CPU latency of every model; HIGSA vs softmax attention scaling."""
    from gflab.bench.models import run_model_bench

    run_model_bench(json_out)


@bench_app.command(epilog=EPILOG, name="plan")
def bench_plan(json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here.")) -> None:
    """Planning time and success rate over a grid of top-down grasps."""
    from gflab.bench.plan import run_plan_bench

    run_plan_bench(json_out)


@bench_app.command(epilog=EPILOG, name="sim")
def bench_sim(
    n: int = typer.Option(10, "--n", min=1, help="Number of fresh synthetic scenes (trials)."),
    objects: str = typer.Option("test", "--objects", help="Object set: test (unseen in training), train, or a folder of "
                                "mesh files (OBJ/STL/PLY in metres: your own objects)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the trial set (scene seeds are derived from it)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Model checkpoint (default: the shipped GraspFormer), or a parameter-free baseline: geometric."),
    keep: Optional[Path] = typer.Option(None, "--keep", help="Keep the scenes and runs in this folder (default: temp)."),
    n_objects: int = typer.Option(3, "--n-objects", min=1, max=8, help="Objects per scene."),
    noise: bool = typer.Option(True, "--noise/--no-noise", help="D435i-like depth noise in the captures."),
    oracle: bool = typer.Option(False, "--oracle", help="Use the scenes' reference grasps instead of the model "
                                                       "(upper bound of lifting, planning and replay)."),
    top_k: int = typer.Option(8, "--top-k", min=1, help=TOP_K_HELP),
    physics: Physics = typer.Option(Physics.nominal, "--physics", help=PHYSICS_HELP),
    compare_reconstruction: bool = typer.Option(False, "--compare-reconstruction", help=(
        "Also replay each plan in the scene rebuilt from the capture's cloud (as for a real capture) and report the "
        "agreement with the true meshes' verdict and the visible-surface error.")),
) -> None:
    """Simulated grasp success rate: the full `gflab grasp` chain on N fresh synthetic scenes."""
    from gflab.bench.sim import run_sim_bench_cli

    run_sim_bench_cli(n, objects, seed, json_out, weights, keep, n_objects=n_objects, noise=noise, oracle=oracle,
                      top_k=top_k, physics=physics.value, compare_reconstruction=compare_reconstruction)


@bench_app.command(epilog=EPILOG, name="ablation")
def bench_ablation(
    budget_batches: int = typer.Option(600, "--budget-batches", help="Training batches per variant, the same for "
                                       "all (rounded up to even; about 0.5 s each at the defaults on this CPU)."),
    size: int = typer.Option(128, "--size", help="Input size in pixels (multiple of 32)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    root: Optional[Path] = typer.Option(None, "--root", help="Synthetic data root with train/ and test/ (default: "
                                                             "data/synth, or a small generated one when absent)."),
    model: str = typer.Option("graspformer_s", "--model", help="GraspFormer variant to ablate."),
    batch_size: int = typer.Option(16, "--batch-size", min=1, help="Images per training batch."),
    lr: float = typer.Option(5e-4, "--lr", help="AdamW learning rate (halved for the second half of the budget)."),
    variants: Optional[str] = typer.Option(None, "--variants", help="Comma-separated subset of the variants."),
    max_test: int = typer.Option(0, "--max-test", help="Evaluate on the first N test images only (0 = all)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initialisation and the batches (the same for all variants)."),
    threads: int = typer.Option(0, "--threads", help="torch CPU threads (0 = default)."),
    keep: Optional[Path] = typer.Option(None, "--keep", help="Keep the variants' run folders here (default: temp)."),
) -> None:
    """DCM ablations and HIGSA vs softmax attention: same budget, same data, top-1 accuracy and parameters."""
    from gflab.bench.ablation import run_ablation_cli

    run_ablation_cli(budget_batches=budget_batches, size=size, json_out=json_out, root=root, model=model,
                     batch_size=batch_size, lr=lr, variants=variants, max_test=max_test, seed=seed, threads=threads,
                     keep=keep)


@bench_app.command(epilog=EPILOG, name="captures")
def bench_captures(
    dirs: list[Path] = typer.Argument(..., help="Capture folders (color.png, depth.png, camera.json)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Model checkpoint (default: the shipped GraspFormer), or a parameter-free baseline: geometric."),
    keep: Optional[Path] = typer.Option(None, "--keep", help="Keep the run folders here (default: temp)."),
    physics: Physics = typer.Option(Physics.nominal, "--physics", help=PHYSICS_HELP),
    pictures: Optional[Path] = typer.Option(None, "--pictures", help="Write each capture beside its simulated scene "
                                            "rendered from the capture's camera (PNG) into this folder."),
    trials: int = typer.Option(1, "--trials", min=1, help="Also replay each executed grasp this many times, "
                               "perturbed from the second on (object poses, friction, masses, tcp offset); the "
                               "success rate is reported next to the exact replay."),
    seed: int = typer.Option(0, "--seed", help="Seed of the perturbed trials (the same seed repeats them)."),
) -> None:
    """The whole chain on each capture: completed or the error, the executed grasp, the replay's outcome."""
    from gflab.bench.captures import run_captures_cli

    run_captures_cli(list(dirs), json_out, weights, keep, physics=physics.value, pictures=pictures, trials=trials,
                     seed=seed)


@bench_app.command(epilog=EPILOG, name="labels")
def bench_labels(
    n: int = typer.Option(10, "--n", min=1, help="Fresh synthetic scenes (3 objects each, the seeds of bench sim)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the scene set and of the labels drawn."),
    per_object: int = typer.Option(2, "--per-object", min=1, help="Random reference labels drawn per object."),
    objects: str = typer.Option("test", "--objects", help="Object split: test (unseen) or train."),
    physics: Physics = typer.Option(Physics.nominal, "--physics", help=PHYSICS_HELP),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
    keep: Optional[Path] = typer.Option(None, "--keep", help="Keep the generated scenes here (default: temp)."),
) -> None:
    """Geometric training labels checked by physics: random labels planned and replayed with the true meshes."""
    from gflab.bench.labels import run_labels_cli

    run_labels_cli(n, seed, per_object, objects, physics.value, json_out, keep)


@bench_app.command(epilog=EPILOG, name="segmentation")
def bench_segmentation(
    n: int = typer.Option(30, "--n", min=1, help="Fresh synthetic captures (unseen objects, oblique noisy view)."),
    n_objects: int = typer.Option(5, "--n-objects", min=1, max=8, help="Objects per scene."),
    seed: int = typer.Option(0, "--seed", help="Seed of the scene set."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
) -> None:
    """Precision and recall of the object clusters against the true instance masks of synthetic captures."""
    from gflab.bench.segmentation import run_segmentation_cli

    run_segmentation_cli(n, n_objects, seed, json_out)


@bench_app.command(epilog=EPILOG, name="synth")
def bench_synth(
    n: int = typer.Option(60, "--n", min=1, help="Scenes of each kind (single object, clutter)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write results JSON here."),
) -> None:
    """Throughput of the synthetic data generator (labelled scenes per second, on one core)."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from gflab.bench.synth import run_synth_bench

    run_synth_bench(n, json_out)


def main() -> None:
    """Console-script entry point: exit 1 with one clear line for a gflab error, 130 on Ctrl-C (typer: 2 for usage)."""
    from typer.exceptions import TyperException

    try:
        code = app(standalone_mode=False)
    except GflabError as e:
        typer.secho(f"gflab: error: {e}", fg=typer.colors.RED, err=True)
        sys.exit(EXIT_ERROR)
    except (KeyboardInterrupt, typer.Abort):
        typer.secho("gflab: interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except TyperException as e:  # usage errors (typer's click): exit 2
        e.show()
        sys.exit(getattr(e, "exit_code", 2))
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
