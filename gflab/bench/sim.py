"""Simulated grasp trials: `gflab bench sim`.

N fresh synthetic tabletop captures (:func:`gflab.data.synth.captures.make_capture_scene`, objects from the
``test`` split = never seen in training, unless ``--objects train``; ``--kind standard``: ``--n-objects`` objects apart
on the table, ``--kind dense``: 8–20 objects touching, stacks of two, totes and small tables, the count drawn by each
scene's seed), the whole ``gflab grasp`` chain on each
(:func:`gflab.pipeline.run_grasp`: cloud → detector → 6-DoF lift → RM65-B plan → SAPIEN replay → outputs), and the
simulated success rate — the reproducible counterpart of the paper's 141/150 real RM65-B grasps.

Scene seeds follow from ``--seed`` (:func:`scene_seeds`) and never equal the shipped samples' seeds (101/202/303).
A seed for which the generator finds no valid layout (a :class:`~gflab.errors.DatasetError`) is replaced by the next
one of the stream, so every trial is a grasp attempt; such replacements are counted in the JSON (``regenerated``).

Every trial ends in exactly one class (:data:`CLASSES`):

- ``success`` — the replay's judge saw a pinch: closed on the target, lifted, held between the pads
  (``ReplayResult.success``, :mod:`gflab.sim.judge`);
- ``no grasp found`` — detection/lifting gave no 6-DoF candidate (:class:`~gflab.errors.NoGraspError`);
- ``unreachable`` / ``collision`` — every candidate failed planning; the class is the most common planning
  reason over the attempts (``reach`` and ``ik`` → unreachable, ``collision`` → collision; ties go to the
  best-ranked candidate's reason);
- ``off centre`` / ``hooked`` / ``resting on the fingers`` / ``slipped`` / ``not lifted`` / ``missed`` / ``wrong object`` /
  ``unstable`` — the replay's own reason
  (:func:`gflab.sim.replay.replay_plan`);
- ``error`` — any other exception raised by the chain (type and message in ``reason``); a bug, not a grasp outcome.

JSON (``--json PATH``, written atomically)::

    {"n", "success", "success_rate", "classes": {class: count, ...},   # counts add up to n
     "scenes": [{"seed", "scene", "success", "class", "reason", "wall_s", "gen_s", "lift_height_m",
                 "chosen_rank", "n_candidates", "attempts", "object_id", "timings_s"}, ...],
     "wall_s": {"mean", "median", "total"}, "objects", "kind", "n_objects" (null for dense), "noise", "seed", "weights",
     "verify": {"k", "trials"} or null, "predictor", "regenerated", "machine", "date", "seed_set", "provenance",
     "command", "schema"}

Development and reporting sets: trial-set seeds below :data:`REPORTING_SEEDS_FROM` (1000) are for choosing;
seeds from 1000 up are reporting sets, run once per adopted change (n ≥ 200) and never used to choose.
``gflab bench compare A.json B.json`` pairs two runs scene by scene (:mod:`gflab.bench.compare`).

``wall_s`` is the chain's wall time per scene (capture loading to written outputs); ``gen_s`` the scene generation.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from gflab.stats import wilson_interval
from gflab.report import machine_info, provenance, report_console, utc_now, write_report
from gflab.data.synth.captures import CAPTURE_KINDS, DENSE_OBJECTS, make_capture_scene
from gflab.data.synth.objects import TEST_HALVES, user_objects
from gflab.errors import DatasetError, GflabError, NoFeasiblePlanError, NoGraspError
from gflab.sim.judge import REPLAY_FAILURES, physics_preset
from gflab.types import PlanAttempt

CLASSES = ("success", "no grasp found", "unreachable", "collision", *REPLAY_FAILURES, "error")
SAMPLE_SEEDS = frozenset({101, 202, 303})  # seeds of samples/scene01..03: never used for trials
PLANNING_CLASS = {"reach": "unreachable", "ik": "unreachable", "collision": "collision"}


@dataclass
class SceneTrial:
    """One trial of :func:`run_sim_bench`.

    Attributes:
        seed: the scene's generator seed. scene: folder name. success: the replay succeeded.
        cls: one of :data:`CLASSES`. reason: the replay's reason, the planning reasons, or the error message.
        wall_s: seconds of the grasp chain. gen_s: seconds to generate the scene.
        lift_height_m: the target's final height gain in the replay (NaN without a replay).
        chosen_rank: rank of the planned candidate (None when nothing was planned).
        n_candidates: 6-DoF candidates after lifting (None when unknown). attempts: the planning log.
        object_id: the replay's target object. timings_s: per-stage seconds of the chain.
    """

    seed: int
    scene: str
    success: bool
    cls: str
    reason: str
    wall_s: float
    gen_s: float
    lift_height_m: float = float("nan")
    chosen_rank: int | None = None
    n_candidates: int | None = None
    attempts: list[dict[str, Any]] = field(default_factory=list)
    object_id: str | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    reconstruction: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["class"] = d.pop("cls")
        d["lift_height_m"] = None if not math.isfinite(self.lift_height_m) else round(self.lift_height_m, 4)
        d["wall_s"], d["gen_s"] = round(self.wall_s, 3), round(self.gen_s, 3)
        return d


#: Trial-set seeds from this one up are the reporting sets: used once per adopted change, never to choose. Below it
#: are the development sets (choose rules and weights on these).
REPORTING_SEEDS_FROM = 1000


def seed_set(seed: int) -> str:
    """``"reporting"`` for a trial-set seed of the reporting range (:data:`REPORTING_SEEDS_FROM` up), else
    ``"development"``."""
    return "reporting" if seed >= REPORTING_SEEDS_FROM else "development"


def scene_seeds(seed: int, n: int) -> list[int]:
    """``n`` distinct scene seeds derived from ``seed`` (numpy SeedSequence), never one of :data:`SAMPLE_SEEDS`."""
    out: list[int] = []
    ss = np.random.SeedSequence([int(seed), 0x5117])
    k = 0
    while len(out) < n:
        block = ss.generate_state(n + 8 + k, dtype=np.uint32)[k:]
        for s in block:
            s = int(s) % 1_000_000_007
            if s not in SAMPLE_SEEDS and s not in out:
                out.append(s)
                if len(out) == n:
                    break
        k += len(block)
    return out


def planning_class(attempts: "list[PlanAttempt] | tuple[PlanAttempt, ...]") -> str:
    """The failure class of a run whose every candidate failed planning (see the module docstring)."""
    reasons = [PLANNING_CLASS.get(str(a.reason), "unreachable") for a in attempts if not a.ok]
    if not reasons:
        return "unreachable"
    counts = {r: reasons.count(r) for r in reasons}
    best = max(counts.values())
    return next(r for r in reasons if counts[r] == best)  # ties: the best-ranked candidate's reason


def run_trial(scene_dir: Path, out_dir: Path, seed: int, predictor, top_k: int = 8, gen_s: float = 0.0,
              physics: str = "nominal", compare_reconstruction: bool = False, verify: int = 0,
              verify_trials: int = 3, analytic: bool = True) -> SceneTrial:
    """Run the ``gflab grasp`` chain on one capture folder and classify the outcome.

    Never raises for a failed trial: an unexpected exception in the chain is returned as class ``error`` with the
    exception type and message in ``reason`` (a bug, to be looked at — the tests require none)."""
    from gflab.pipeline import run_grasp

    t0 = time.perf_counter()
    name = Path(scene_dir).name
    try:
        run = run_grasp(scene_dir, out=out_dir, predictor=predictor, top_k=top_k, sim=True, verbose=False,
                        replay_config=physics_preset(physics), verify=verify, verify_trials=verify_trials,
                        analytic=analytic)
    except NoFeasiblePlanError as e:
        why = ", ".join(f"#{a.rank} {a.reason}" for a in e.attempts)
        return SceneTrial(seed, name, False, planning_class(e.attempts), f"planning failed: {why}",
                          time.perf_counter() - t0, gen_s, attempts=[a.to_json() for a in e.attempts])
    except NoGraspError as e:
        return SceneTrial(seed, name, False, "no grasp found", str(e), time.perf_counter() - t0, gen_s,
                          n_candidates=0)
    except Exception as e:  # noqa: BLE001 - one broken trial must not lose a long benchmark; it is counted as "error"
        return SceneTrial(seed, name, False, "error", f"{type(e).__name__}: {e}", time.perf_counter() - t0, gen_s)
    wall = time.perf_counter() - t0
    rp = run.replay
    cls = "success" if rp.success else (rp.reason if rp.reason in CLASSES else "error")
    rec = None
    if compare_reconstruction:
        from gflab.sim.compare import compare_reconstruction as compare

        chk = compare(run.detect, run.plan, physics_preset(physics))
        rec = {"success_true": bool(chk.true.success), "success_reconstructed": bool(chk.reconstructed.success),
               "reason_reconstructed": chk.reconstructed.reason, "agree": chk.agree,
               "surface_error_m": None if not math.isfinite(chk.surface_error_m) else round(chk.surface_error_m, 4)}
    return SceneTrial(seed, name, bool(rp.success), cls, rp.reason, wall, gen_s, float(rp.lift_height_m),
                      run.chosen_rank, len(run.detect.poses), [a.to_json() for a in run.attempts], rp.object_id,
                      {k: round(v, 3) for k, v in run.timings.items()}, rec)


def run_sim_bench(n: int = 10, objects: str = "test", seed: int = 0, weights: str | Path | None = None,
                  keep: str | Path | None = None, predictor=None, n_objects: int | None = None, noise: bool = True,
                  top_k: int = 8, progress: bool | None = None, max_regenerate: int | None = None,
                  physics: str = "nominal", compare_reconstruction: bool = False,
                  overwrite: bool = False, verify: int = 0, verify_trials: int = 3,
                  kind: str = "standard", analytic: bool | None = None) -> dict[str, Any]:
    """Generate ``n`` synthetic captures and run the full grasp chain on each; returns the JSON document.

    Args:
        n: number of trials (≥ 1). objects: object split the scenes draw from, ``test`` (unseen) or ``train``.
        seed: the trial set's seed (:func:`scene_seeds`). weights: checkpoint for the detector (default: the shipped
            GraspFormer, :func:`gflab.weights.default_weights`); ignored when ``predictor`` is given.
        keep: folder to keep the scenes (``KEEP/scenes/``) and runs (``KEEP/runs/``) in; default a temporary folder
            removed at the end.
        predictor: any :class:`gflab.grasp.protocol.Predictor` (e.g. :class:`gflab.grasp.reference.ReferencePredictor`).
        n_objects: objects per scene of the standard kind (1..8, default 3); refused for ``dense``.
        noise: D435i-like depth noise in the captures. top_k: as ``gflab grasp``.
        kind: ``standard`` or ``dense`` (:data:`gflab.data.synth.captures.CAPTURE_KINDS`); dense scenes draw their
            own count.
        progress: rich progress bar on stderr (default: when stderr is a terminal).
        max_regenerate: how many seeds may be replaced because no layout was found (default n).
        verify, verify_trials: as ``gflab grasp --verify`` (:mod:`gflab.verify`): in the scene rebuilt from each
            synthetic capture, never its true meshes, which judge the executed grasp.
        analytic: also the analytic candidates (:func:`gflab.pipeline.run_detect`); None = on, but off for a
            :class:`~gflab.grasp.reference.ReferencePredictor` (the oracle measures the reference grasps alone).

    Raises:
        GflabError: bad options or a missing checkpoint (before any scene is generated).
    """
    if n < 1:
        raise GflabError(f"--n {n}: need at least one scene")
    from contextlib import ExitStack

    from gflab.fileio import check_output_dir, kept_dir

    if keep is not None:  # a non-empty --keep is refused unless overwrite (then emptied), before any compute
        check_output_dir(keep, overwrite)
    pool, split = _object_pool(objects)
    if kind not in CAPTURE_KINDS:
        raise GflabError(f"--kind {kind!r}: use {' or '.join(CAPTURE_KINDS)}")
    if kind == "dense" and n_objects is not None:
        raise GflabError(f"--n-objects {n_objects}: a dense scene draws its own count ({DENSE_OBJECTS[0]}-"
                         f"{DENSE_OBJECTS[1]} objects); leave --n-objects out with --kind dense")
    if kind == "standard":
        n_objects = 3 if n_objects is None else n_objects
        if not 1 <= n_objects <= 8:
            raise GflabError(f"--n-objects {n_objects}: use 1..8")
    if predictor is None:
        from gflab.pipeline import load_predictor, resolve_weights

        wpath = resolve_weights(weights)
        predictor = load_predictor(wpath)  # the tiles crop policy, as `gflab grasp`
        wdesc, pdesc = str(wpath), "GraspPredictor"
    else:
        wdesc, pdesc = None, type(predictor).__name__
    if analytic is None:
        analytic = pdesc != "ReferencePredictor"
    if progress is None:
        progress = sys.stderr.isatty() and os.environ.get("GFLAB_NO_PROGRESS") is None
    max_regenerate = n if max_regenerate is None else max_regenerate

    started = time.perf_counter()
    keeping = ExitStack()
    if keep is not None:
        keeping.enter_context(kept_dir(keep, overwrite))  # locked while the benchmark fills it
    root = Path(keep) if keep is not None else Path(tempfile.mkdtemp(prefix="gflab-bench-sim-"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        trials, regenerated = _run_trials(
            root, scene_seeds(seed, n + max_regenerate), n, split, progress,
            lambda s, d: make_capture_scene(d, s, split=split, n_objects=n_objects, noise=noise, pool=pool,
                                            kind=kind),
            lambda d, out, s, gen_s: run_trial(d, out, s, predictor, top_k=top_k, gen_s=gen_s, physics=physics,
                                               compare_reconstruction=compare_reconstruction, verify=verify,
                                               verify_trials=verify_trials, analytic=analytic))
    finally:
        keeping.close()
        if keep is None:
            shutil.rmtree(root, ignore_errors=True)

    classes = {c: sum(t.cls == c for t in trials) for c in CLASSES}
    walls = np.array([t.wall_s for t in trials])
    n_ok = classes["success"]
    return {
        "n": len(trials), "success": n_ok, "success_rate": n_ok / len(trials), "classes": classes,
        "scenes": [t.to_json() for t in trials],
        "wall_s": {"mean": round(float(walls.mean()), 3), "median": round(float(np.median(walls)), 3),
                   "total": round(float(walls.sum()), 3)},
        "objects": objects, "kind": kind, "n_objects": n_objects, "noise": noise, "seed": seed, "top_k": top_k,
        "physics": physics,
        "verify": {"k": verify, "trials": verify_trials} if verify else None, "analytic": analytic,
        "reconstruction": _reconstruction_summary(trials) if compare_reconstruction else None,
        "weights": wdesc, "predictor": pdesc, "regenerated": regenerated,
        "kept": None if keep is None else str(Path(keep).resolve()),
        "machine": machine_info(), "date": utc_now(), "seed_set": seed_set(seed),
        "provenance": provenance(wdesc, physics, started),
        "command": f"gflab bench sim --n {n} --objects {objects} --seed {seed}"
                   + (" --kind dense" if kind == "dense" else "" if n_objects == 3 else f" --n-objects {n_objects}")
                   + ("" if noise else " --no-noise") + (" --oracle" if pdesc == "ReferencePredictor" else "")
                   + f" --physics {physics}" + (" --compare-reconstruction" if compare_reconstruction else "")
                   + (f" --verify {verify} --verify-trials {verify_trials}" if verify else "")
                   + ("" if analytic or pdesc == "ReferencePredictor" else " --no-analytic"),
    }


def _object_pool(objects: str) -> tuple[list[str] | None, str]:
    """(object ids to draw from, split label): the generator's split for ``test``/``train`` (None: its own list), or
    the meshes of a folder (label ``user``)."""
    if objects in ("test", "train", *TEST_HALVES):
        return None, objects
    if not Path(objects).is_dir():
        raise GflabError(f"--objects {objects!r}: use test (unseen objects; test-dev and test-report are its "
                         "halves), train, or a folder of mesh files")
    try:
        return user_objects(objects), "user"
    except DatasetError as e:
        raise GflabError(f"--objects {objects}: {e}") from e


def _run_trials(root: Path, seeds: list[int], n: int, split: str, progress: bool,
                make_scene: Callable[[int, Path], Path],
                run_one: Callable[[Path, Path, int, float], SceneTrial]) -> tuple[list[SceneTrial], list[dict]]:
    """Make scenes from ``seeds`` in order until ``n`` trials ran (a seed without a valid layout is replaced by the
    next one and listed); returns (trials, the replaced seeds with their errors)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    trials: list[SceneTrial] = []
    regenerated: list[dict[str, Any]] = []
    con = Console(stderr=True, highlight=False)
    with Progress(TextColumn("[bold]bench sim"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[stage]}"), TextColumn("[green]{task.fields[ok]} ok"),
                  TimeElapsedColumn(), console=con, disable=not progress) as prog:
        task = prog.add_task("sim", total=n, stage="", ok=0)
        it = iter(seeds)
        while len(trials) < n:
            s = next(it, None)
            if s is None:
                raise GflabError(f"bench sim: {len(regenerated)} scene seeds had no valid layout; "
                                 f"stopped after {len(trials)} of {n} trials")
            name = f"sim-{split}-{len(trials):03d}-s{s}"
            prog.update(task, stage=f"generating {name}")
            t0 = time.perf_counter()
            try:
                scene_dir = make_scene(s, root / "scenes" / name)
            except DatasetError as e:
                regenerated.append({"seed": s, "error": str(e)})
                continue
            prog.update(task, stage=f"grasping {name}")
            tr = run_one(scene_dir, root / "runs" / name, s, time.perf_counter() - t0)
            trials.append(tr)
            if not progress:
                con.print(f"[dim]{len(trials)}/{n}[/] {name}: "
                          f"{'[green]success' if tr.success else '[red]' + tr.cls}[/] ({tr.reason}) "
                          f"[dim]{tr.wall_s:.1f} s[/]")
            prog.update(task, advance=1, ok=sum(t.success for t in trials))
    return trials, regenerated


def _reconstruction_summary(trials: list[SceneTrial]) -> dict[str, Any]:
    """Agreement of the verdicts in the true and the rebuilt scene, and the visible-surface error (m)."""
    checked = [t.reconstruction for t in trials if t.reconstruction is not None]
    errs = [c["surface_error_m"] for c in checked if c["surface_error_m"] is not None]
    return {"n": len(checked), "agreement": round(sum(c["agree"] for c in checked) / max(len(checked), 1), 4),
            "success_true": sum(c["success_true"] for c in checked),
            "success_reconstructed": sum(c["success_reconstructed"] for c in checked),
            "surface_error_m": round(float(np.mean(errs)), 4) if errs else None}


def print_sim_tables(doc: dict[str, Any], console=None) -> None:
    """The per-scene table, the failure classes and the aggregate (rich)."""
    from rich.table import Table

    con = console or report_console()
    dense = "dense " if doc.get("kind") == "dense" else ""
    tab = Table(title=f"gflab bench sim — {doc['n']} {dense}scenes, {doc['objects']} objects ({doc['predictor']})")
    for c, j in (("#", "right"), ("scene seed", "right"), ("result", "left"), ("reason", "left"),
                 ("rank", "right"), ("lift cm", "right"), ("wall s", "right")):
        tab.add_column(c, justify=j)
    for i, s in enumerate(doc["scenes"]):
        lift = "" if s["lift_height_m"] is None else f"{100 * s['lift_height_m']:.1f}"
        res = "[green]success[/]" if s["success"] else f"[red]{s['class']}[/]"
        tab.add_row(str(i + 1), str(s["seed"]), res, str(s["reason"])[:60], str(s["chosen_rank"] or ""), lift,
                    f"{s['wall_s']:.1f}")
    con.print(tab)
    ct = Table(title="outcome classes")
    ct.add_column("class")
    ct.add_column("count", justify="right")
    ct.add_column("share", justify="right")
    for c, k in doc["classes"].items():
        if k:
            ct.add_row(c, str(k), f"{100 * k / doc['n']:.1f} %")
    con.print(ct)
    rc = doc.get("reconstruction")
    if rc:
        err = "" if rc["surface_error_m"] is None else f", visible-surface error {1000 * rc['surface_error_m']:.1f} mm"
        con.print(f"reconstruction check on {rc['n']} replayed plans: agreement {100 * rc['agreement']:.1f} % "
                  f"(true meshes {rc['success_true']} lifted, rebuilt from the cloud {rc['success_reconstructed']})"
                  f"{err}")
    w = doc["wall_s"]
    lo, hi = wilson_interval(doc["success"], doc["n"])
    con.print(f"[bold]success {doc['success']}/{doc['n']} = {100 * doc['success_rate']:.1f} %[/] "
              f"(95 % Wilson {100 * lo:.1f}–{100 * hi:.1f} %, {doc.get('seed_set', 'development')} seeds)  "
              f"wall per scene: mean {w['mean']:.1f} s, median {w['median']:.1f} s, total {w['total']:.0f} s  "
              f"(weights: {doc['weights'] or doc['predictor']})")


def _reference():
    from gflab.grasp.reference import ReferencePredictor

    return ReferencePredictor()


def run_sim_bench_cli(n: int, objects: str, seed: int, json_out: Path | None, weights: Path | None,
                      keep: Path | None, n_objects: int | None = None, noise: bool = True, oracle: bool = False,
                      top_k: int = 8, physics: str = "nominal", compare_reconstruction: bool = False,
                      overwrite: bool = False, verify: int = 0, verify_trials: int = 3,
                      kind: str = "standard", analytic: bool | None = None) -> dict[str, Any]:
    """`gflab bench sim`: run, print the tables, optionally write the JSON (``overwrite``: replace a non-empty
    --keep)."""
    doc = run_sim_bench(n=n, objects=objects, seed=seed, weights=weights, keep=keep, n_objects=n_objects,
                        noise=noise, top_k=top_k, predictor=_reference() if oracle else None, physics=physics,
                        compare_reconstruction=compare_reconstruction, overwrite=overwrite, verify=verify,
                        verify_trials=verify_trials, kind=kind, analytic=analytic)
    con = report_console()
    print_sim_tables(doc, con)
    if json_out is not None:
        con.print(f"wrote {write_report(doc, json_out)}")
    return doc
