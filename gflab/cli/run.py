"""Commands on one capture or run: ``grasp``, ``detect``, ``replay``, ``view``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from gflab.cli.app import EPILOG, app
from gflab.cli.options import (PHYSICS_DEFAULT, TOP_K_DEFAULT, OverwriteOpt, PhysicsOpt, SeedOpt, TopKOpt,
                               TrialsOpt, VerifyOpt, VerifyTrialsOpt, WeightsOpt, AnalyticOpt)


@app.command(epilog=EPILOG)
def grasp(
    scene_dir: Path = typer.Argument(..., help="Capture folder (color.png, depth.png, camera.json)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default runs/<scene>-<timestamp>/); a "
                                       "non-empty one is refused unless --overwrite, a capture folder always."),
    weights: WeightsOpt = None,
    top_k: TopKOpt = TOP_K_DEFAULT,
    no_sim: bool = typer.Option(False, "--no-sim", help="Skip the SAPIEN replay."),
    physics: PhysicsOpt = PHYSICS_DEFAULT,
    trials: TrialsOpt = 1,
    seed: SeedOpt = 0,
    stills: bool = typer.Option(False, "--stills", help="Also write PNG stills of the 3-D view (pre-grasp, closed, "
                                "lifted) next to overlay.png, rendered by Rerun's headless viewer."),
    overwrite: OverwriteOpt = False,
    verify: VerifyOpt = 0,
    verify_trials: VerifyTrialsOpt = 3,
    analytic: AnalyticOpt = True,
) -> None:
    """Capture -> point cloud -> GraspFormer -> 6-DoF pose -> plan -> replay -> recording.

    With --verify K the best K candidates that plan are replayed perturbed in the scene rebuilt from the capture and
    the most robust is executed; the final replay is then marked verified (the same rebuilt scene chose it)."""
    import time

    from gflab.console import print_run
    from gflab.pipeline import run_grasp
    from gflab.sim.judge import physics_preset

    t0 = time.perf_counter()
    run = run_grasp(scene_dir, out=out, weights=weights, top_k=top_k, sim=not no_sim,
                    replay_config=physics_preset(physics.value), trials=trials, seed=seed, stills=stills,
                    overwrite=overwrite, verify=verify, verify_trials=verify_trials, analytic=analytic)
    print_run(run, f"gflab grasp {scene_dir}", time.perf_counter() - t0)


@app.command(epilog=EPILOG)
def detect(
    scene_dir: Path = typer.Argument(..., help="Capture folder."),
    top_k: TopKOpt = TOP_K_DEFAULT,
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the ranked grasps as JSON here (the "
                                            "records of grasp.json's grasps: object_width_m is the object's width "
                                            "across the closing line)."),
    weights: WeightsOpt = None,
) -> None:
    """Detect ranked 6-DoF grasps in a capture."""
    from dataclasses import replace

    from gflab.console import print_detections
    from gflab.errors import NoGraspError
    from gflab.fileio import atomic_write_json, check_output_file
    from gflab.pipeline import DETECT_MODULES, Stages, prefetch_modules, resolve_weights, run_detect
    from gflab.runs import SCHEMA, pose_json

    if json_out is not None:
        check_output_file(json_out)  # before any compute
    from gflab.grasp.detector_process import DetectorProcess

    used = str(resolve_weights(weights))
    with DetectorProcess(used) as predictor:
        prefetch_modules(DETECT_MODULES)  # while the child loads the detector
        predictor.wait_loaded()  # a bad checkpoint stops here, before any compute
        det = run_detect(scene_dir, top_k=top_k, stages=Stages(verbose=True), predictor=predictor)
    det = replace(det, weights=used)
    print_detections(det, str(scene_dir))
    if not det.poses:
        raise NoGraspError(f"{scene_dir}: no grasp found")
    if json_out is not None:
        has_base = det.T_base_camera is not None
        doc = {"schema": SCHEMA, "scene": str(scene_dir), "weights": det.weights, "mounting": det.mounting,
               "T_base_camera": None if det.T_base_camera is None else det.T_base_camera.tolist(),
               "grasps": [pose_json(p, i + 1, f, has_base) for i, (p, f) in enumerate(zip(det.poses,
                                                                                         det.collision_free))]}
        typer.echo(f"wrote {atomic_write_json(json_out, doc)}")


@app.command(epilog=EPILOG)
def replay(run_dir: Path = typer.Argument(..., help="A folder written by `gflab grasp`."),
           physics: PhysicsOpt = PHYSICS_DEFAULT,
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
    port: int = typer.Option(9090, "--port", min=1, max=65535, help="HTTP port of the web viewer (1-65535)."),
    grpc_port: int = typer.Option(9876, "--grpc-port", min=1, max=65535, help="Port the recordings are served on "
                                  "(gRPC)."),
    bind: str = typer.Option("127.0.0.1", "--bind", help="Address to listen on (0.0.0.0: every interface; anyone "
                             "on the network can then read the recordings)."),
) -> None:
    """Review runs in a browser: host Rerun's web viewer with the recordings (offline; Ctrl-C stops)."""
    from gflab.view import view as serve

    serve(list(paths), port=port, grpc_port=grpc_port, bind=bind)
