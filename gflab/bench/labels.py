"""Geometric grasp labels checked by simulated lifts: ``gflab bench labels``.

The synthetic generator labels grasps geometrically (:mod:`gflab.data.synth.labels`: antipodal top-down closing lines
inside the friction cone, fingers free in the scene). This benchmark asks how many of those labels the physics
agrees with: N fresh synthetic scenes (:func:`gflab.data.synth.captures.make_capture_scene`, as ``gflab bench sim``
makes them, same seeds), ``--per-object K`` labels drawn at random (seeded) from each object's reference grasps
(``scene.json`` keeps up to 30 per object), each executed as labelled — closing along the label's axis through the
contact midpoint, the pad tips where the labels put them, approach straight down — with the RM65-B planner against the scene's true convex pieces, and
replayed in SAPIEN with the true meshes (:func:`gflab.sim.replay.replay_plan`, the label's object as the target).

A label the planner cannot execute (out of reach, no IK, the arm would collide) says nothing about the label and is
counted apart; the **agreement** is the share of planned labels that lift (labels are positives: a geometric label
is right when the simulated grasp lifts).

JSON (``--json PATH``)::

    {"n_scenes", "per_object", "labels", "planned", "lifted", "agreement", "classes": {outcome: count},
     "trials": [{"scene", "seed", "object", "label", "width_m", "planned", "outcome", "lift_height_m"[, "error"]},
                ...],
     "physics", "objects", "seed", "machine", "date", "command"}
"""

from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from gflab.report import machine_info, report_console, utc_now, write_report
from gflab.errors import DatasetError, GflabError, PlanningError
from gflab.types import GraspPose
from gflab.sim.judge import physics_preset


def label_pose(center: np.ndarray, axis: np.ndarray, width: float) -> GraspPose:
    """The 6-DoF grasp of a top-down reference label (base frame, z up): closing along the horizontal part of
    ``axis`` (3,) through the contact midpoint ``center`` (3,) m, approach straight down, the pad tips where the
    labels put them (:class:`gflab.data.synth.labels.LabelGripper` ``tip_below_contact`` under the contacts), so the
    tcp — the pads' middle — is half a pad length above the tips; ``width`` m is the contact distance. Only
    ``T_base_tcp`` and ``width_m`` are meaningful (what the planner reads): a label has no image rectangle, so
    ``grasp2d`` is an empty placeholder and ``T_camera_tcp`` repeats the base-frame pose."""
    from gflab.data.synth.labels import LabelGripper
    from gflab.geometry import make_T
    from gflab.robot.spec import robot_spec
    from gflab.types import Grasp2D, GraspPose

    x = np.asarray(axis, float).copy()
    x[2] = 0.0
    nx = float(np.linalg.norm(x))
    if nx < 1e-9:
        raise GflabError(f"label axis {axis} is vertical: not a top-down grasp")
    x /= nx
    z = np.array([0.0, 0.0, -1.0])
    lift = robot_spec().gripper.pad_length_m / 2.0 - LabelGripper.for_robot().tip_below_contact
    T = make_T(np.stack([x, np.cross(z, x), z], axis=1), np.asarray(center, float) + np.array([0.0, 0.0, lift]))
    return GraspPose(T, float(width), 1.0, Grasp2D((0.0, 0.0), 0.0, 0.0, 0.0, 1.0), T.copy())


def _planning_scene(objects: list, target: str):
    """Table z = 0 and every object's true convex pieces (base frame); the fingers must keep off the target except
    between the pads."""
    from gflab.robot.collision import Obstacle, PlanningScene
    from gflab.sim.scene import convex_pieces

    obstacles = []
    for o in objects:
        R, t = o.T_base_object[:3, :3], o.T_base_object[:3, 3]
        for j, pv in enumerate(convex_pieces(o)):
            obstacles.append(Obstacle(f"{o.name}#{j}", np.asarray(pv, float) @ R.T + t, group=o.name))
    return PlanningScene(obstacles=obstacles, target=target, fingers_avoid_target=True)


def check_scene_labels(scene_dir: Path, per_object: int, rng: np.random.Generator, physics: str = "nominal"
                       ) -> list[dict[str, Any]]:
    """Plan and replay ``per_object`` random reference labels of every object of one synthetic capture."""
    import json

    from gflab.robot.planning import PlannerSettings, plan_grasp
    from gflab.sim.objects import objects_from_scene_json
    from gflab.sim.replay import replay_plan

    cfg = physics_preset(physics)
    doc = json.loads((Path(scene_dir) / "scene.json").read_text())
    objects = objects_from_scene_json(scene_dir)
    settings = replace(PlannerSettings(), min_lift_m=cfg.min_lift_m)
    rows = []
    for i, (o, od) in enumerate(zip(objects, doc["objects"])):
        labels = od.get("grasps_base", [])
        if not labels:
            continue
        pick = rng.choice(len(labels), size=min(per_object, len(labels)), replace=False)
        scene = _planning_scene(objects, o.name)
        targeted = [replace(x, is_target=(k == i)) for k, x in enumerate(objects)]
        for j in sorted(int(p) for p in pick):
            g = labels[j]
            row = {"scene": Path(scene_dir).name, "object": o.name, "label": j, "width_m": round(float(g["width"]), 4),
                   "planned": False, "outcome": None, "lift_height_m": None}
            try:
                plan = plan_grasp(label_pose(np.asarray(g["center"]), np.asarray(g["axis"]), float(g["width"])),
                                  scene, settings=settings)
            except PlanningError as e:
                row["outcome"] = f"planning: {e.reason}"
                row["error"] = str(e)
                rows.append(row)
                continue
            r = replay_plan(plan, targeted, config=cfg, table_z=0.0)
            row.update(planned=True, outcome="success" if r.success else r.reason,
                       lift_height_m=round(float(r.lift_height_m), 4))
            rows.append(row)
    return rows


def run_labels_bench(n: int = 10, seed: int = 0, per_object: int = 2, objects: str = "test",
                     physics: str = "nominal", keep: Path | None = None) -> dict[str, Any]:
    """``n`` fresh scenes (3 objects, noise-free captures: only the true meshes matter here), ``per_object`` random
    labels of each object planned and replayed; returns the JSON document (module docstring)."""
    from gflab.bench.sim import scene_seeds
    from gflab.data.synth.captures import make_capture_scene

    if n < 1:
        raise GflabError(f"--n {n}: need at least one scene")
    if per_object < 1:
        raise GflabError(f"--per-object {per_object}: need at least one label per object")
    if objects not in ("test", "train"):
        raise GflabError(f"--objects {objects!r}: use test (unseen objects) or train")
    physics_preset(physics)  # a bad name fails before any scene is made
    root = Path(keep) if keep is not None else Path(tempfile.mkdtemp(prefix="gflab-bench-labels-"))
    con = report_console()
    rows: list[dict[str, Any]] = []
    done = 0
    try:
        for s in scene_seeds(seed, 2 * n):
            if done == n:
                break
            name = f"labels-{objects}-{done:03d}-s{s}"
            try:
                scene_dir = make_capture_scene(root / name, s, split=objects, n_objects=3, noise=False)
            except DatasetError:
                continue  # no valid layout for this seed: the next one of the stream
            t0 = time.perf_counter()
            got = check_scene_labels(scene_dir, per_object, np.random.default_rng(s), physics)
            for r in got:
                r["seed"] = int(s)
            rows += got
            done += 1
            ok = sum(r["outcome"] == "success" for r in got)
            con.print(f"[dim]{done}/{n}[/] {name}: {ok}/{sum(r['planned'] for r in got)} planned labels lifted "
                      f"({len(got)} drawn) [dim]{time.perf_counter() - t0:.1f} s[/]")
    finally:
        if keep is None:
            shutil.rmtree(root, ignore_errors=True)
    if done < n:
        raise GflabError(f"bench labels: only {done} of {n} scene seeds had a valid layout")
    planned = [r for r in rows if r["planned"]]
    lifted = sum(r["outcome"] == "success" for r in planned)
    classes: dict[str, int] = {}
    for r in rows:
        classes[r["outcome"]] = classes.get(r["outcome"], 0) + 1
    return {"n_scenes": n, "per_object": per_object, "labels": len(rows), "planned": len(planned), "lifted": lifted,
            "agreement": round(lifted / len(planned), 4) if planned else None, "classes": classes, "trials": rows,
            "physics": physics, "objects": objects, "seed": seed, "machine": machine_info(), "date": utc_now(),
            "command": f"gflab bench labels --n {n} --seed {seed} --per-object {per_object} --objects {objects} "
                       f"--physics {physics}"}


def run_labels_cli(n: int, seed: int, per_object: int, objects: str, physics: str, json_out: Path | None,
                   keep: Path | None = None) -> dict[str, Any]:
    """`gflab bench labels`: run, print the outcome table, optionally write the JSON."""
    from rich.table import Table

    doc = run_labels_bench(n, seed, per_object, objects, physics, keep)
    con = report_console()
    tab = Table(title=f"gflab bench labels — {doc['labels']} labels of {n} scenes ({physics} physics)")
    tab.add_column("outcome")
    tab.add_column("labels", justify="right")
    for k, v in sorted(doc["classes"].items(), key=lambda kv: -kv[1]):
        tab.add_row(k, str(v))
    con.print(tab)
    agree = "—" if doc["agreement"] is None else f"{100 * doc['agreement']:.1f} %"
    con.print(f"[bold]agreement (planned labels that lift): {doc['lifted']}/{doc['planned']} = {agree}[/]")
    if json_out is not None:
        con.print(f"wrote {write_report(doc, json_out)}")
    return doc


__all__ = ["label_pose", "check_scene_labels", "run_labels_bench", "run_labels_cli"]
