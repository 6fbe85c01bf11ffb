"""``gflab bench ...``: the benchmarks (models, planning, simulated grasping, captures, ablations, labels,
segmentation, data generation)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from gflab.cli.app import EPILOG, bench_app
from gflab.cli.options import (PHYSICS_DEFAULT, TOP_K_DEFAULT, CaptureScene, JsonOpt, KeepOpt, OverwriteOpt, PhysicsOpt,
                               SeedOpt, TopKOpt, VerifyOpt, VerifyTrialsOpt, WeightsOpt)


@bench_app.command(epilog=EPILOG, name="models")
def bench_models(json_out: JsonOpt = None) -> None:
    """Parameters, GFLOPs and CPU latency of every model; HIGSA vs softmax attention scaling."""
    from gflab.bench.models import run_model_bench

    run_model_bench(json_out)


@bench_app.command(epilog=EPILOG, name="plan")
def bench_plan(json_out: JsonOpt = None) -> None:
    """Planning time and success rate over a grid of top-down grasps."""
    from gflab.bench.plan import run_plan_bench

    run_plan_bench(json_out)


@bench_app.command(epilog=EPILOG, name="sim")
def bench_sim(
    n: int = typer.Option(10, "--n", min=1, help="Number of fresh synthetic scenes (trials)."),
    objects: str = typer.Option("test", "--objects", help="Object set: test (unseen in training; its halves "
                                "test-dev, to choose on, and test-report, for figures), train, or a folder of "
                                "mesh files (OBJ/STL/PLY in metres: your own objects)."),
    seed: SeedOpt = 0,
    json_out: JsonOpt = None,
    weights: WeightsOpt = None,
    keep: KeepOpt = None,
    kind: CaptureScene = typer.Option(CaptureScene.standard, "--kind", help="Scenes: standard (--n-objects objects "
                                      "apart on the table) or dense (8-20 objects touching, stacks of two, totes and "
                                      "small tables; the count drawn by each scene's seed)."),
    n_objects: Optional[int] = typer.Option(None, "--n-objects", min=1, max=8, help="Objects per standard scene "
                                            "(default 3); not with --kind dense."),
    noise: bool = typer.Option(True, "--noise/--no-noise", help="D435i-like depth noise in the captures."),
    oracle: bool = typer.Option(False, "--oracle", help="Use the scenes' reference grasps instead of the model "
                                                       "(upper bound of lifting, planning and replay)."),
    top_k: TopKOpt = TOP_K_DEFAULT,
    physics: PhysicsOpt = PHYSICS_DEFAULT,
    compare_reconstruction: bool = typer.Option(False, "--compare-reconstruction", help=(
        "Also replay each plan in the scene rebuilt from the capture's cloud (as for a real capture) and report the "
        "agreement with the true meshes' verdict and the visible-surface error.")),
    overwrite: OverwriteOpt = False,
    verify: VerifyOpt = 0,
    verify_trials: VerifyTrialsOpt = 3,
    analytic: Optional[bool] = typer.Option(None, "--analytic/--no-analytic", help="Also candidates through each "
                                            "object's centre of mass (default: on, off with --oracle).",
                                            show_default=False),
) -> None:
    """Simulated grasp success rate: the full `gflab grasp` chain on N fresh synthetic scenes.

    With --verify K the chain verifies its best K candidates in the scene rebuilt from each synthetic capture (never
    the generator's meshes); the true meshes judge the executed grasp. Verified runs are reported apart (the
    command in the JSON says --verify), as dense ones are (it says --kind dense)."""
    from gflab.bench.sim import run_sim_bench_cli

    run_sim_bench_cli(n, objects, seed, json_out, weights, keep, n_objects=n_objects, noise=noise, oracle=oracle,
                      top_k=top_k, physics=physics.value, compare_reconstruction=compare_reconstruction,
                      overwrite=overwrite, verify=verify, verify_trials=verify_trials, kind=kind.value,
                      analytic=analytic)


@bench_app.command(epilog=EPILOG, name="ablation")
def bench_ablation(
    budget_batches: int = typer.Option(600, "--budget-batches", help="Training batches per variant, the same for "
                                       "all (rounded up to even; about 0.5 s each at the defaults on this CPU)."),
    size: int = typer.Option(128, "--size", help="Input size in pixels (multiple of 32)."),
    json_out: JsonOpt = None,
    root: Optional[Path] = typer.Option(None, "--root", help="Synthetic data root with train/ and test/ (default: "
                                                             "data/synth, or a small generated one when absent)."),
    model: str = typer.Option("graspformer_s", "--model", help="GraspFormer variant to ablate."),
    batch_size: int = typer.Option(16, "--batch-size", min=1, help="Images per training batch."),
    lr: float = typer.Option(5e-4, "--lr", help="AdamW learning rate (halved for the second half of the budget)."),
    variants: Optional[str] = typer.Option(None, "--variants", help="Comma-separated subset of the variants."),
    max_test: int = typer.Option(0, "--max-test", help="Evaluate on the first N test images only (0 = all)."),
    seed: SeedOpt = 0,
    threads: int = typer.Option(0, "--threads", help="torch CPU threads (0 = default)."),
    keep: KeepOpt = None,
) -> None:
    """DCM ablations and HIGSA vs softmax attention: same budget, same data, top-1 accuracy and parameters."""
    from gflab.bench.ablation import run_ablation_cli

    run_ablation_cli(budget_batches=budget_batches, size=size, json_out=json_out, root=root, model=model,
                     batch_size=batch_size, lr=lr, variants=variants, max_test=max_test, seed=seed, threads=threads,
                     keep=keep)


@bench_app.command(epilog=EPILOG, name="captures")
def bench_captures(
    dirs: list[Path] = typer.Argument(..., help="Capture folders (color.png, depth.png, camera.json)."),
    json_out: JsonOpt = None,
    weights: WeightsOpt = None,
    keep: KeepOpt = None,
    physics: PhysicsOpt = PHYSICS_DEFAULT,
    pictures: Optional[Path] = typer.Option(None, "--pictures", help="Write each capture beside its simulated scene "
                                            "rendered from the capture's camera (PNG) into this folder."),
    trials: int = typer.Option(1, "--trials", min=1, help="Also replay each executed grasp this many times, "
                               "perturbed from the second on (object poses, friction, masses, tcp offset); the "
                               "success rate is reported next to the exact replay."),
    seed: SeedOpt = 0,
    overwrite: OverwriteOpt = False,
) -> None:
    """The whole chain on each capture: completed or the error, the executed grasp, the replay's outcome."""
    from gflab.bench.captures import run_captures_cli

    run_captures_cli(list(dirs), json_out, weights, keep, physics=physics.value, pictures=pictures, trials=trials,
                     seed=seed, overwrite=overwrite)


@bench_app.command(epilog=EPILOG, name="labels")
def bench_labels(
    n: int = typer.Option(10, "--n", min=1, help="Fresh synthetic scenes (3 objects each, the seeds of bench sim)."),
    seed: SeedOpt = 0,
    per_object: int = typer.Option(2, "--per-object", min=1, help="Random reference labels drawn per object."),
    objects: str = typer.Option("test", "--objects", help="Object split: test (unseen) or train."),
    physics: PhysicsOpt = PHYSICS_DEFAULT,
    json_out: JsonOpt = None,
    keep: KeepOpt = None,
) -> None:
    """Geometric training labels checked by physics: random labels planned and replayed with the true meshes."""
    from gflab.bench.labels import run_labels_cli

    run_labels_cli(n, seed, per_object, objects, physics.value, json_out, keep)


@bench_app.command(epilog=EPILOG, name="segmentation")
def bench_segmentation(
    n: int = typer.Option(30, "--n", min=1, help="Fresh synthetic captures (unseen objects, oblique noisy view)."),
    n_objects: int = typer.Option(5, "--n-objects", min=1, max=8, help="Objects per scene."),
    seed: SeedOpt = 0,
    json_out: JsonOpt = None,
) -> None:
    """Precision and recall of the object clusters against the true instance masks of synthetic captures."""
    from gflab.bench.segmentation import run_segmentation_cli

    run_segmentation_cli(n, n_objects, seed, json_out)


@bench_app.command(epilog=EPILOG, name="synth")
def bench_synth(
    n: int = typer.Option(60, "--n", min=1, help="Scenes of each kind (single object, clutter)."),
    json_out: JsonOpt = None,
) -> None:
    """Throughput of the synthetic data generator (labelled scenes per second, on one core)."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from gflab.bench.synth import run_synth_bench

    run_synth_bench(n, json_out)


@bench_app.command(epilog=EPILOG, name="compare")
def bench_compare(
    a: Path = typer.Argument(..., help="JSON of the first run (bench sim, bench captures or gflab eval)."),
    b: Path = typer.Argument(..., help="JSON of the second run of the same benchmark on the same items."),
    json_out: JsonOpt = None,
    gate: Optional[Path] = typer.Option(None, "--gate", help="A gate (benchmarks/gates/*.json, committed before "
                                        "the runs): exit 0 when the paired result passes its rule, 1 when not."),
) -> None:
    """Paired comparison of two runs: both rates with Wilson intervals, the discordant items, the difference with
    Newcombe's paired interval and McNemar's exact p; refuses runs whose item sets differ."""
    from gflab.bench.compare import run_compare_cli
    from gflab.errors import GflabError

    if not run_compare_cli(a, b, json_out, gate):
        raise GflabError(f"{gate}: the gate's rule is not met (see above)")
