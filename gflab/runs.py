"""Run folders: what ``gflab grasp`` writes, and what ``gflab replay`` reads back (no weights, no new detection).

A run folder (``runs/<scene>-<timestamp>/`` by default) holds:

- ``grasp.json`` – the document of :func:`grasp_json` (schema there);
- ``trajectory.npz`` – the plan: ``t`` (N,), ``q``/``qd``/``qdd`` (N, 6), ``gripper`` (N,), ``phase_names``,
  ``phase_bounds`` (P, 2), ``q_grasp``, ``T_base_tcp``, ``width_m``, ``approach_m``, ``lift_m``;
- ``geometry.npz`` – the scene in the base frame (:class:`gflab.types.SceneGeometry`): ``points``, ``colors``,
  ``table_normal``/``table_origin`` (absent without a table), ``object_names``, ``object_points`` (concatenated),
  ``object_sizes`` (points per object) and ``camera_position``;
- ``maps.npz`` – the detector's maps at model resolution (float16);
- ``overlay.png`` – the colour image with the ranked grasps;
- ``run.rrd`` – the Rerun recording (``rerun run.rrd``).

Every file of a run is written into a temporary folder first and moved in at the end (:func:`gflab.fileio.atomic_dir`),
so a failure leaves no half-written run.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gflab.errors import GflabError
from gflab.fileio import atomic_dir, atomic_path, atomic_write_json
from gflab.results import GraspRun
from gflab.types import Grasp2D, GraspPlan, GraspPose, JointTrajectory, PlanAttempt, ReplayResult, SceneGeometry


def replay_json(replay: ReplayResult | None, trials: tuple[bool, ...] = (), seed: int = 0) -> dict[str, Any] | None:
    """The ``sim`` block of ``grasp.json``: the (first) replay's verdict, and with several trials ``trials``,
    ``successes``, ``success_rate`` and ``seed``."""
    if replay is None:
        return None
    doc: dict[str, Any] = {"success": bool(replay.success), "lift_height_m": float(replay.lift_height_m),
                           "reason": replay.reason, "object_id": replay.object_id}
    if len(trials) > 1:
        doc.update(trials=len(trials), successes=int(sum(trials)), success_rate=round(sum(trials) / len(trials), 4),
                   seed=int(seed))
    return doc


def pose_json(pose: GraspPose, rank: int, free: bool, has_base: bool = True) -> dict[str, Any]:
    """One ``grasps`` record: rank, quality, pixel [u, v], angle_rad, width_px, jaw_px, width_m, depth_m,
    collision_free, and ``T_base_tcp`` (with a base) and ``T_camera_tcp`` as 4×4 nested lists."""
    g = pose.grasp2d
    rec: dict[str, Any] = {
        "rank": int(rank), "quality": float(pose.quality), "pixel": [float(g.center[0]), float(g.center[1])],
        "angle_rad": float(g.angle), "width_px": float(g.width), "jaw_px": float(g.jaw), "width_m": float(pose.width_m),
        "depth_m": float(pose.depth_m), "collision_free": bool(free),
        "T_camera_tcp": np.asarray(pose.T_camera_tcp, float).tolist()}
    if has_base:
        rec["T_base_tcp"] = np.asarray(pose.T_base_tcp, float).tolist()
    return rec


def pose_from_json(rec: dict[str, Any]) -> GraspPose:
    """Inverse of :func:`pose_json` (without a base, ``T_base_tcp`` = ``T_camera_tcp``)."""
    g = Grasp2D(tuple(rec["pixel"]), float(rec["angle_rad"]), float(rec["width_px"]), float(rec.get("jaw_px", 10.0)),
                float(rec["quality"]))
    T_ct = np.asarray(rec["T_camera_tcp"], float)
    T_bt = np.asarray(rec.get("T_base_tcp", T_ct), float)
    return GraspPose(T_bt, float(rec["width_m"]), float(rec["quality"]), g, T_ct, float(rec.get("depth_m", 0.0)))


def grasp_json(run: GraspRun) -> dict[str, Any]:
    """The ``grasp.json`` document.

    Schema: ``scene`` (capture folder), ``weights``, ``mounting`` ("capture" | "virtual" | "none"),
    ``T_base_camera`` (4×4 or null), ``grasps`` (the ranked candidates, see :func:`pose_json`), ``rejected`` (image
grasps that did not become candidates: pixel, angle_rad, width_px, quality, reason), ``chosen`` (rank,
    T_base_tcp actually planned, width_m) or null, ``plan`` (duration_s, phases {name: [t0, t1]}, approach_m,
    lift_m, n_samples) or null, ``attempts`` (every candidate tried: rank, ok, reason, error), ``sim`` (success,
    lift_height_m, reason, object_id; with ``--trials N``: trials, successes, success_rate, seed) or null with
    ``--no-sim``, ``timings_s`` per stage.
    """
    det = run.detect
    has_base = det.T_base_camera is not None
    plan = run.plan
    return {
        "scene": str(det.capture.path), "weights": det.weights, "mounting": det.mounting,
        "T_base_camera": None if det.T_base_camera is None else np.asarray(det.T_base_camera).tolist(),
        "grasps": [pose_json(p, i + 1, f, has_base) for i, (p, f) in enumerate(zip(det.poses, det.collision_free))],
        "chosen": None if plan is None else {"rank": run.chosen_rank, "T_base_tcp": plan.T_base_tcp.tolist(),
                                             "width_m": float(plan.width_m)},
        "plan": None if plan is None else {
            "duration_s": plan.trajectory.duration,
            "phases": {k: [float(a), float(b)] for k, (a, b) in plan.trajectory.phases.items()},
            "approach_m": float(plan.approach_m), "lift_m": float(plan.lift_m),
            "n_samples": int(len(plan.trajectory.t))},
        "rejected": [r.to_json() for r in det.rejected],
        "attempts": [a.to_json() for a in run.attempts],
        "sim": replay_json(run.replay, run.trial_successes, run.trial_seed),
        "timings_s": {k: round(v, 3) for k, v in run.timings.items()},
    }


def save_plan(plan: GraspPlan, path: Path) -> None:
    """Write ``trajectory.npz`` (see the module docstring)."""
    tr = plan.trajectory
    names = list(tr.phases)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, gripper=tr.gripper, phase_names=np.array(names),
                 phase_bounds=np.array([tr.phases[k] for k in names], float).reshape(-1, 2), q_grasp=plan.q_grasp,
                 T_base_tcp=plan.T_base_tcp, width_m=plan.width_m, approach_m=plan.approach_m, lift_m=plan.lift_m)


def load_plan(run_dir: str | Path) -> GraspPlan:
    """The plan saved in a run folder's ``trajectory.npz``."""
    f = Path(run_dir) / "trajectory.npz"
    z = _load_npz(f, run_dir)
    try:
        phases = {str(n): (float(a), float(b)) for n, (a, b) in zip(z["phase_names"], z["phase_bounds"])}
        traj = JointTrajectory(z["t"], z["q"], z["qd"], z["qdd"], z["gripper"], phases)
        return GraspPlan(traj, z["q_grasp"], z["T_base_tcp"], float(z["width_m"]), float(z["approach_m"]),
                         float(z["lift_m"]))
    except KeyError as e:
        raise GflabError(f"{f}: missing array {e} (written by an older gflab?)") from e


def save_geometry(geometry: SceneGeometry, path: Path) -> None:
    """Write ``geometry.npz`` (see the module docstring)."""
    arrays: dict[str, Any] = {
        "points": np.asarray(geometry.points, np.float32), "colors": np.asarray(geometry.colors, np.float32),
        "object_names": np.array(geometry.object_names, dtype=str),
        "object_sizes": np.array([len(p) for p in geometry.object_points], np.int64),
        "object_points": (np.concatenate(geometry.object_points).astype(np.float64) if geometry.object_points
                          else np.zeros((0, 3)))}
    if geometry.table_normal is not None and geometry.table_origin is not None:
        arrays.update(table_normal=np.asarray(geometry.table_normal, float),
                      table_origin=np.asarray(geometry.table_origin, float))
    if geometry.camera_position is not None:
        arrays["camera_position"] = np.asarray(geometry.camera_position, float)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)


def load_geometry(run_dir: str | Path) -> SceneGeometry:
    """The scene geometry saved in a run folder's ``geometry.npz``."""
    f = Path(run_dir) / "geometry.npz"
    z = _load_npz(f, run_dir)
    try:
        sizes = np.asarray(z["object_sizes"], int)
        pts = np.split(np.asarray(z["object_points"], float), np.cumsum(sizes)[:-1]) if len(sizes) else []
        return SceneGeometry(points=np.asarray(z["points"], float), colors=np.asarray(z["colors"], float),
                             table_normal=np.asarray(z["table_normal"], float) if "table_normal" in z else None,
                             table_origin=np.asarray(z["table_origin"], float) if "table_origin" in z else None,
                             object_names=tuple(str(n) for n in z["object_names"]), object_points=tuple(pts),
                             camera_position=np.asarray(z["camera_position"], float) if "camera_position" in z
                             else None)
    except KeyError as e:
        raise GflabError(f"{f}: missing array {e}") from e


def _load_npz(f: Path, run_dir: str | Path) -> Any:
    if not f.is_file():
        raise GflabError(f"{f}: not found (is {run_dir} a folder written by `gflab grasp`?)")
    try:
        return np.load(f)
    except (OSError, ValueError) as e:
        raise GflabError(f"{f}: not a readable .npz file ({e})") from e


def write_recording(run: GraspRun, path: str | Path, geometry: SceneGeometry | None = None) -> Path:
    """The Rerun recording of a run (every stage; see :func:`gflab.record.record_run`), saved to ``path``
    (``geometry``: the run's :meth:`~gflab.results.DetectResult.geometry` when already computed)."""
    from gflab.console import summary_dict
    from gflab.record import record_run

    det = run.detect
    geometry = det.geometry() if geometry is None else geometry
    sim_objects = None
    if run.replay is not None:
        from gflab.sim.objects import objects_for_replay

        sim_objects = objects_for_replay(geometry, det.capture.path, calibrated=det.mounting == "capture").objects
    return record_run(path, name=Path(str(det.capture.path)).name, geometry=geometry, capture=det.capture,
                      T_base_camera=det.T_base_camera, candidates=det.poses, maps=det.prediction.maps, plan=run.plan,
                      chosen=run.chosen_pose, replay=run.replay, summary=summary_dict(run), sim_objects=sim_objects)


def write_run(run: GraspRun, out_dir: str | Path) -> Path:
    """Write a run's folder (see the module docstring) atomically; returns ``out_dir``."""
    import time

    import cv2

    from gflab.viz import draw_grasps, draw_robot_base

    det = run.detect
    out_dir = Path(out_dir)
    with atomic_dir(out_dir) as tmp:
        t0 = time.perf_counter()
        geometry = det.geometry()
        write_recording(run, tmp / "run.rrd", geometry)
        save_geometry(geometry, tmp / "geometry.npz")
        if run.plan is not None:
            save_plan(run.plan, tmp / "trajectory.npz")
        with open(tmp / "maps.npz", "wb") as f:
            np.savez_compressed(f, **{k: np.asarray(v, np.float16) for k, v in det.prediction.maps.items()})
        img = draw_grasps(det.capture.color, pred=[p.grasp2d for p in det.poses],
                          rejected=[r.grasp2d for r in det.rejected])
        if det.T_base_camera is not None:
            draw_robot_base(img, det.T_base_camera, det.capture.intrinsics,
                            "robot base (virtual)" if det.mounting == "virtual" else "robot base")
        if not cv2.imwrite(str(tmp / "overlay.png"), img[..., ::-1]):
            raise GflabError(f"{out_dir}: could not write overlay.png")
        doc = grasp_json(run)
        doc["timings_s"]["record"] = round(time.perf_counter() - t0, 3)
        atomic_write_json(tmp / "grasp.json", doc)
    return out_dir


@dataclass(frozen=True, eq=False)
class SavedRun:
    """A run folder read back: its ``grasp.json`` document, plan, geometry, candidates and maps."""

    run_dir: Path
    doc: dict[str, Any]
    plan: GraspPlan
    geometry: SceneGeometry
    candidates: tuple[GraspPose, ...]
    maps: dict[str, np.ndarray]

    @property
    def T_base_camera(self) -> np.ndarray | None:
        """The mounting the plan was made for."""
        T = self.doc.get("T_base_camera")
        return None if T is None else np.asarray(T, float)

    @property
    def chosen(self) -> GraspPose | None:
        """The planned candidate."""
        rank = (self.doc.get("chosen") or {}).get("rank")
        return self.candidates[rank - 1] if rank and rank <= len(self.candidates) else None


def load_run(run_dir: str | Path) -> SavedRun:
    """Read a run folder written by :func:`write_run` (clear errors for a missing or broken file)."""
    run_dir = Path(run_dir)
    gj = run_dir / "grasp.json"
    if not gj.is_file():
        raise GflabError(f"{gj}: not found (is {run_dir} a folder written by `gflab grasp`?)")
    try:
        doc = json.loads(gj.read_text())
        candidates = tuple(pose_from_json(r) for r in doc.get("grasps", []))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise GflabError(f"{gj}: not a gflab grasp.json ({type(e).__name__}: {e})") from e
    maps_f = run_dir / "maps.npz"
    maps = {k: np.asarray(v, np.float32) for k, v in np.load(maps_f).items()} if maps_f.is_file() else {}
    return SavedRun(run_dir, doc, load_plan(run_dir), load_geometry(run_dir), candidates, maps)


def attempts_from_json(doc: dict[str, Any]) -> tuple[PlanAttempt, ...]:
    """The planner's attempts of a ``grasp.json`` document."""
    return tuple(PlanAttempt.from_json(a) for a in doc.get("attempts", []))
