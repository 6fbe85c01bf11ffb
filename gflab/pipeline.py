"""The main job: capture → point cloud → GraspFormer → 6-DoF pose → RM65-B plan → SAPIEN replay → Rerun recording.

:func:`run_grasp` is the chain (one banner per stage); :func:`run_detect` stops after the 6-DoF poses. The CLI and the
notebook call these. Outputs of ``gflab grasp`` (folder ``runs/<scene>-<timestamp>/`` by default):

- ``grasp.json``: see :func:`grasp_json` for the schema;
- ``trajectory.npz``: ``t`` (N,), ``q``/``qd``/``qdd`` (N, 6), ``gripper`` (N,), ``phase_names``, ``phase_bounds`` (P, 2);
- ``maps.npz``: the predicted maps at model resolution (float16) and the crop transform;
- ``overlay.png``: the colour image with the ranked grasps;
- ``run.rrd``: the Rerun recording (``rerun run.rrd``).

Detection uses the predictor's metric ``"tiles"`` crop policy (0.35 m square tiles around the objects at their depth,
batched, merged by quality): objects keep the scale seen in training however far or spread out they are.

Virtual mounting: a capture without ``T_base_camera`` gets a robot base standing on the detected table plane, facing the
objects, with the best collision-free grasp :data:`gflab.robot.mounting.MOUNT_DISTANCE_M` from the base axis (inside the
RM65-B's top-down reach band); the mounting is recorded in ``grasp.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from gflab.errors import GflabError, NoGraspError, PlanningError
from gflab.types import Capture, GraspPlan, GraspPose, ReplayResult

STAGE_NAMES = ("capture", "pointcloud", "detect", "lift", "plan", "replay", "record")


@dataclass
class DetectResult:
    """Everything the detection half of the chain produced."""

    capture: Capture
    cloud: Any  # gflab.pointcloud.SceneCloud
    prediction: Any  # gflab.grasp.predictor.PredictionResult
    poses: list[GraspPose]
    collision_free: list[bool]
    T_base_camera: np.ndarray | None
    mounting: str  # "capture" | "virtual" | "none"
    weights: str
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class GraspRun:
    """The outcome of :func:`run_grasp`."""

    detect: DetectResult
    plan: GraspPlan | None
    chosen_rank: int | None
    replay: ReplayResult | None
    attempts: list[dict[str, Any]]
    timings: dict[str, float]
    out_dir: Path | None = None


class _Stages:
    """Timing and one-line banners per stage (rich status spinner on a terminal)."""

    def __init__(self, verbose: bool = True) -> None:
        from rich.console import Console

        self.console = Console(stderr=True, highlight=False)
        self.verbose = verbose
        self.timings: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str, text: str) -> Iterator[None]:
        t0 = time.perf_counter()
        if self.verbose:
            with self.console.status(f"[bold cyan]{name}[/] {text}"):
                yield
        else:
            yield
        dt = time.perf_counter() - t0
        self.timings[name] = self.timings.get(name, 0.0) + dt
        if self.verbose:
            self.console.print(f"[green]✓[/] [bold]{name:<10}[/] {text} [dim]({dt:.2f} s)[/]")


def _weights_path(weights: str | Path | None) -> Path:
    from gflab.weights import default_weights

    if weights is None:
        return default_weights()
    p = Path(weights)
    if not p.exists():
        raise GflabError(f"{p}: weights file not found")
    return p


BASE_CLEARANCE_M = 0.13
"""Horizontal clearance between the virtual robot's base axis and any object point (the base is ~0.1 m wide)."""


def mounting_for(cloud, poses: list[GraspPose]) -> np.ndarray:
    """Virtual ``T_base_camera`` for a capture without one (see :func:`gflab.robot.mounting.virtual_mounting`).

    The base stands on the table plane with the first pose's tcp at the mounting distance from its axis. The side it
    stands on is searched: first beyond the objects along the image's up direction (the usual far side of a table
    seen by a camera), then turning in 30° steps both ways around the grasp; the first position with
    :data:`BASE_CLEARANCE_M` of free table around the base axis (no object cluster point closer) is used, else the
    one with the most clearance.
    """
    from gflab.geometry import transform_points
    from gflab.robot.mounting import virtual_mounting

    if cloud.plane is None:
        raise NoGraspError("no table plane found: cannot place the virtual robot (give T_base_camera in camera.json)")
    target = poses[0].T_camera_tcp[:3, 3]
    n = np.asarray(cloud.plane.normal, float)
    p0 = np.asarray(cloud.plane.origin, float)
    up = np.array([0.0, -1.0, 0.0])
    up = up - (up @ n) * n
    up /= np.linalg.norm(up)
    side = np.cross(n, up)
    pts = np.concatenate([np.asarray(c.points, float) for c in cloud.clusters]) if cloud.clusters else np.zeros((0, 3))
    best, best_clear = None, -1.0
    for k in (0, 1, -1, 2, -2, 3, -3, 4, -4, 5, -5, 6):
        a = np.radians(30.0 * k)
        hint = np.cos(a) * up + np.sin(a) * side
        T = virtual_mounting(n, p0, target, camera_up_hint=hint)
        if not len(pts):
            return T
        pb = transform_points(T, pts)
        clear = float(np.min(np.hypot(pb[:, 0], pb[:, 1])))
        if clear >= BASE_CLEARANCE_M:
            return T
        if clear > best_clear:
            best, best_clear = T, clear
    return best


def with_base(pose: GraspPose, T_base_camera: np.ndarray) -> GraspPose:
    """The pose with ``T_base_tcp`` recomputed from its camera-frame pose and ``T_base_camera``."""
    return dataclasses.replace(pose, T_base_tcp=np.asarray(T_base_camera, float) @ pose.T_camera_tcp)


def run_detect(scene_dir: str | Path, *, weights: str | Path | None = None, top_k: int = 5,
               stages: _Stages | None = None, predictor=None, policy: str | None = None) -> DetectResult:
    """Capture → cloud → GraspFormer → lifted, collision-ranked 6-DoF poses (best first)."""
    from gflab.capture import load_capture

    st = stages or _Stages(verbose=False)
    with st.stage("capture", f"loading {scene_dir}"):
        cap = load_capture(scene_dir)
    with st.stage("pointcloud", "RGB-D → cloud, table plane, object clusters"):
        from gflab.pointcloud import build_scene_cloud

        cloud = build_scene_cloud(cap)
    wpath = "<in-memory>"
    with st.stage("detect", "GraspFormer grasp maps → ranked grasps"):
        if predictor is None:
            from gflab.grasp.predictor import GraspPredictor

            wp = _weights_path(weights)
            wpath = str(wp)
            predictor = GraspPredictor.from_checkpoint(wp, policy="tiles")
        predictor.set_capture(cap, cloud, policy=policy)
        pred = predictor.predict(top_k=max(4 * top_k, 20), threshold=0.05)
    with st.stage("lift", "2D grasps → 6-DoF poses, gripper collision check"):
        from gflab.grasp.gripper_model import rank_grasps_with_reports
        from gflab.grasp.lift import lift_grasps

        poses = lift_grasps(pred.grasps, cap, cloud)
        ranked = rank_grasps_with_reports(poses, cloud) if poses else []
        poses = [p for p, _ in ranked]
        free = [bool(r.free) for _, r in ranked]
        T_bc, mounting = cap.T_base_camera, "capture"
        if T_bc is None:
            if poses:
                T_bc, mounting = mounting_for(cloud, poses), "virtual"
            else:
                mounting = "none"
        if T_bc is not None:
            poses = [with_base(p, T_bc) for p in poses]
            if cap.T_base_camera is None:
                cloud = dataclasses.replace(cloud, T_base_camera=T_bc)
    return DetectResult(cap, cloud, pred, poses, free, T_bc, mounting, wpath, dict(st.timings))


def planning_scene_for(det: DetectResult, target_pose: GraspPose):
    """Table + object proxies (convex hulls of the clusters extended down to the table) in the base frame."""
    from gflab.geometry import transform_points
    from gflab.robot.collision import Obstacle, PlanningScene

    T = det.T_base_camera
    plane_b = det.cloud.plane.transformed(T) if det.cloud.plane is not None else None
    n = np.asarray(plane_b.normal, float) if plane_b is not None else np.array([0.0, 0.0, 1.0])
    if n[2] < 0:
        n = -n
    offset = float(n @ np.asarray(plane_b.origin, float)) if plane_b is not None else 0.0
    obstacles, centres = [], []
    for c in det.cloud.clusters:
        pts = transform_points(T, np.asarray(c.points, float))
        foot = pts - ((pts @ n) - offset)[:, None] * n[None, :]
        obstacles.append(Obstacle(f"cluster_{c.id}", np.concatenate([pts, foot])))
        centres.append(pts.mean(axis=0))
    target = None
    if obstacles:
        p = target_pose.T_base_tcp[:3, 3]
        d = []
        for o in obstacles:
            v = o.vertices
            lo, hi = v.min(axis=0), v.max(axis=0)
            d.append(float(np.linalg.norm(np.maximum(np.maximum(lo - p, 0), p - hi))))
        k = int(np.argmin(d))
        if d[k] < 0.03:
            target = obstacles[k].name
    return PlanningScene(table_normal=n, table_offset=offset, obstacles=obstacles, target=target)


def sim_objects_for(det: DetectResult) -> tuple[list, str]:
    """Objects for the replay: true meshes from ``scene.json`` when the capture has one, else convex hulls of the
    point-cloud clusters extended down to the table. Returns (objects, source)."""
    from gflab.geometry import transform_points
    from gflab.sim.objects import objects_from_clusters, objects_from_scene_json

    cap = det.capture
    if cap.path and (Path(cap.path) / "scene.json").exists() and det.mounting == "capture":
        return objects_from_scene_json(cap.path), "scene.json"
    T = det.T_base_camera
    pts = [transform_points(T, np.asarray(c.points, float)) for c in det.cloud.clusters]
    table_z = 0.0
    return objects_from_clusters(pts, table_z=table_z, names=[f"cluster_{c.id}" for c in det.cloud.clusters]), \
        "clusters"


def remount(det: DetectResult, pose_index: int) -> DetectResult:
    """For a virtual mounting: the detection re-based on a robot placed for candidate ``pose_index``."""
    T = mounting_for(det.cloud, [det.poses[pose_index]])
    return dataclasses.replace(det, T_base_camera=T, poses=[with_base(p, T) for p in det.poses],
                               cloud=dataclasses.replace(det.cloud, T_base_camera=T))


def plan_first_feasible(det: DetectResult, max_attempts: int = 8
                        ) -> tuple[GraspPlan | None, int | None, list, DetectResult]:
    """Plan the ranked candidates in order until one is feasible.

    With a virtual mounting the robot is placed anew for each candidate (see :func:`mounting_for`), so every
    candidate gets a reachable base position. Returns (plan, rank, attempts log, the detection the plan is
    expressed in — its ``T_base_camera`` is the mounting used).
    """
    from gflab.robot.planning import plan_grasp

    attempts = []
    for i in range(min(max_attempts, len(det.poses))):
        d = remount(det, i) if det.mounting == "virtual" else det
        pose = d.poses[i]
        try:
            scene = planning_scene_for(d, pose)
            plan = plan_grasp(pose, scene)
            attempts.append({"rank": i + 1, "ok": True})
            return plan, i + 1, attempts, d
        except PlanningError as e:
            attempts.append({"rank": i + 1, "ok": False, "reason": e.reason, "error": str(e)})
    return None, None, attempts, det


def run_grasp(scene_dir: str | Path, *, out: str | Path | None = None, weights: str | Path | None = None,
              top_k: int = 5, sim: bool = True, seed: int = 0, verbose: bool = True, predictor=None,
              render: bool = True) -> GraspRun:
    """The whole chain; writes the outputs into ``out`` (see the module docstring) and returns the run."""
    st = _Stages(verbose=verbose)
    scene_dir = Path(scene_dir)
    det = run_detect(scene_dir, weights=weights, top_k=top_k, stages=st, predictor=predictor)
    if not det.poses:
        raise NoGraspError(f"{scene_dir}: no feasible grasp: the detector found no grasp that lifts to a valid "
                           f"6-DoF pose within the gripper's stroke")
    with st.stage("plan", "RM65-B: pre-grasp, approach, close, lift (Pinocchio IK, TOPP-RA)"):
        plan, rank, attempts, det = plan_first_feasible(det)
    if plan is None:
        why = "; ".join(f"#{a['rank']}: {a['reason']}" for a in attempts)
        err = NoGraspError(f"{scene_dir}: no feasible grasp: every candidate failed planning ({why})")
        err.attempts = attempts  # type: ignore[attr-defined]
        raise err
    replay = None
    if sim:
        with st.stage("replay", "SAPIEN physics replay of the plan"):
            from gflab.sim.replay import replay_plan

            objs, _src = sim_objects_for(det)
            replay = replay_plan(plan, objs, seed=seed, render=render)
    run = GraspRun(det, plan, rank, replay, attempts, st.timings)
    out_dir = Path(out) if out is not None else Path("runs") / f"{scene_dir.name}-{datetime.now():%Y%m%d-%H%M%S}"
    with st.stage("record", f"writing {out_dir}"):
        write_run(run, out_dir, top_k=top_k)
    run.out_dir = out_dir
    return run


# ---------------------------------------------------------------------------------------------------------------
# outputs

def grasp_json(run: GraspRun, top_k: int) -> dict[str, Any]:
    """The ``grasp.json`` document.

    Schema: ``scene`` (capture folder), ``weights``, ``mounting`` ("capture" | "virtual"), ``T_base_camera`` (4×4),
    ``grasps`` (ranked: rank, quality, pixel [u, v], angle_rad, width_px, width_m, T_base_tcp, collision_free),
    ``chosen`` (rank, T_base_tcp actually planned, width_m), ``plan`` (duration_s, phases {name: [t0, t1]}, approach_m,
    lift_m, n_samples, attempts), ``sim`` (success, lift_height_m, reason, object_id) or null with ``--no-sim``,
    ``timings_s`` per stage.
    """
    from gflab.grasp.lift import pose_to_dict

    det = run.detect
    grasps = []
    for i, (p, free) in enumerate(zip(det.poses[:top_k], det.collision_free[:top_k])):
        d = pose_to_dict(p, i + 1, det.T_base_camera is not None)
        d["collision_free"] = free
        grasps.append(d)
    plan = run.plan
    doc: dict[str, Any] = {
        "scene": str(det.capture.path), "weights": det.weights, "mounting": det.mounting,
        "T_base_camera": None if det.T_base_camera is None else np.asarray(det.T_base_camera).tolist(),
        "grasps": grasps,
        "chosen": None if plan is None else {"rank": run.chosen_rank, "T_base_tcp": plan.T_base_tcp.tolist(),
                                             "width_m": float(plan.width_m)},
        "plan": None if plan is None else {
            "duration_s": plan.trajectory.duration,
            "phases": {k: [float(a), float(b)] for k, (a, b) in plan.trajectory.phases.items()},
            "approach_m": float(plan.approach_m), "lift_m": float(plan.lift_m),
            "n_samples": int(len(plan.trajectory.t)), "attempts": run.attempts},
        "sim": None if run.replay is None else {
            "success": bool(run.replay.success), "lift_height_m": float(run.replay.lift_height_m),
            "reason": run.replay.reason, "object_id": run.replay.object_id},
        "timings_s": {k: round(v, 3) for k, v in run.timings.items()},
    }
    return doc


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + f".tmp-{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_run(run: GraspRun, out_dir: Path, top_k: int = 5) -> None:
    """Write grasp.json, trajectory.npz, maps.npz, overlay.png and run.rrd into ``out_dir``.

    Everything is written into a temporary folder next to ``out_dir`` first and moved in at the end, so a failure
    leaves no half-written run.
    """
    import cv2

    from gflab.viz import draw_grasps

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        t_rec = time.perf_counter()
        write_recording(run, tmp / "run.rrd", top_k=top_k)
        if run.plan is not None:
            tr = run.plan.trajectory
            names = list(tr.phases)
            np.savez(tmp / "trajectory.npz", t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, gripper=tr.gripper,
                     phase_names=np.array(names), phase_bounds=np.array([tr.phases[k] for k in names], float),
                     q_grasp=run.plan.q_grasp, T_base_tcp=run.plan.T_base_tcp, width_m=run.plan.width_m,
                     approach_m=run.plan.approach_m, lift_m=run.plan.lift_m)
        pred = run.detect.prediction
        np.savez_compressed(tmp / "maps.npz", **{k: np.asarray(v, np.float16) for k, v in pred.maps.items()})
        top = [p.grasp2d for p in run.detect.poses[:top_k]]
        img = draw_grasps(run.detect.capture.color, pred=top)
        cv2.imwrite(str(tmp / "overlay.png"), img[..., ::-1])
        doc = grasp_json(run, top_k)
        doc["timings_s"]["record"] = round(time.perf_counter() - t_rec, 3)
        (tmp / "grasp.json").write_text(json.dumps(doc, indent=2))
        out_dir.mkdir(parents=True, exist_ok=True)
        for f in tmp.iterdir():
            os.replace(f, out_dir / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_recording(run: GraspRun, path: Path, top_k: int = 5) -> Path:
    """Log every stage of a run into one Rerun recording and save it."""
    from gflab import record as R

    det = run.detect
    rec = R.Recorder(recording_name=f"gflab grasp {Path(str(det.capture.path)).name}")
    T = det.T_base_camera if det.T_base_camera is not None else np.eye(4)
    R.log_stage(rec, "capture")
    R.log_capture(rec, det.capture, T_base_camera=T, jpeg_quality=90)
    R.log_stage(rec, "pointcloud")
    from gflab.geometry import transform_points

    R.log_pointcloud(rec, transform_points(T, det.cloud.points), det.cloud.colors)
    if det.cloud.plane is not None:
        pb = det.cloud.plane.transformed(T)
        R.log_table_plane(rec, pb.normal, pb.origin)
    R.log_clusters(rec, [transform_points(T, np.asarray(c.points)) for c in det.cloud.clusters])
    R.log_stage(rec, "detect")
    maps = {k: v for k, v in det.prediction.maps.items() if k in ("quality", "angle", "width")}
    R.log_maps(rec, maps)
    R.log_grasps_2d(rec, [p.grasp2d for p in det.poses[:top_k]])
    R.log_stage(rec, "lift")
    if det.poses:
        R.log_grasp_candidates(rec, det.poses[:top_k])
    if run.plan is not None:
        R.log_grasp_pose(rec, run.plan.T_base_tcp, run.plan.width_m, quality=det.poses[(run.chosen_rank or 1) - 1].quality)
        R.log_stage(rec, "plan")
        from gflab.robot.kinematics import get_robot

        robot = get_robot()
        tcp = np.array([robot.fk(q)[:3, 3] for q in run.plan.trajectory.q])
        R.log_joint_trajectory(rec, run.plan.trajectory, tcp)
    if run.replay is not None and (run.replay.extra or {}).get("frames") is not None:
        R.log_stage(rec, "replay")
        R.log_replay_result(rec, run.replay, **_replay_geometry(run))
    R.log_summary(rec, summary_dict(run))
    tmp = path.with_name(path.name + ".part")
    rec.save(tmp)
    os.replace(tmp, path)
    return path


def _replay_geometry(run: GraspRun) -> dict[str, Any]:
    """Link and object geometry for the recording (robot boxes from our description; object meshes)."""
    kw: dict[str, Any] = {}
    try:
        from gflab.robot.description import link_boxes

        kw["link_geometry"] = link_boxes()
    except ImportError:
        pass
    geo = (run.replay.extra or {}).get("object_meshes") if run.replay is not None else None
    if geo:
        kw["object_meshes"] = geo
    return kw


def summary_dict(run: GraspRun) -> dict[str, Any]:
    """A compact summary of a run (printed by the CLI, logged into the recording)."""
    det = run.detect
    d: dict[str, Any] = {"scene": str(det.capture.path), "mounting": det.mounting, "candidates": len(det.poses)}
    if run.plan is not None:
        p = det.poses[(run.chosen_rank or 1) - 1]
        g = p.grasp2d
        xyz = run.plan.T_base_tcp[:3, 3]
        d.update({"chosen rank": run.chosen_rank, "pixel": f"({g.center[0]:.1f}, {g.center[1]:.1f})",
                  "angle": f"{np.degrees(g.angle):.1f}°", "width": f"{g.width:.1f} px / {100 * p.width_m:.1f} cm",
                  "quality": f"{p.quality:.3f}",
                  "tcp (base)": f"({xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f}) m",
                  "plan duration": f"{run.plan.trajectory.duration:.2f} s"})
    if run.replay is not None:
        d["sim"] = f"{'SUCCESS' if run.replay.success else 'FAILED'} ({run.replay.reason}), lift " \
                   f"{100 * run.replay.lift_height_m:.1f} cm"
    d["timings"] = ", ".join(f"{k} {v:.2f}s" for k, v in run.timings.items())
    return d


# ---------------------------------------------------------------------------------------------------------------
# CLI fronts

def run_grasp_cli(scene_dir: Path, out: Path | None, weights: Path | None, top_k: int, sim: bool, seed: int) -> None:
    """`gflab grasp`: run the chain and print a compact summary."""
    from rich.console import Console
    from rich.table import Table

    t0 = time.perf_counter()
    run = run_grasp(scene_dir, out=out, weights=weights, top_k=top_k, sim=sim, seed=seed)
    con = Console()
    tab = Table(title=f"gflab grasp {scene_dir}", show_header=False)
    for k, v in summary_dict(run).items():
        tab.add_row(str(k), str(v))
    tab.add_row("outputs", f"{run.out_dir}/ grasp.json trajectory.npz overlay.png run.rrd")
    tab.add_row("total", f"{time.perf_counter() - t0:.2f} s")
    con.print(tab)


def run_detect_cli(scene_dir: Path, top_k: int, json_out: Path | None, weights: Path | None) -> None:
    """`gflab detect`: print and optionally write the ranked 6-DoF grasps."""
    from rich.console import Console
    from rich.table import Table

    from gflab.grasp.lift import pose_to_dict

    det = run_detect(scene_dir, weights=weights, top_k=top_k, stages=_Stages(verbose=True))
    has_base = det.T_base_camera is not None
    recs = []
    for i, (p, free) in enumerate(zip(det.poses[:top_k], det.collision_free[:top_k])):
        r = pose_to_dict(p, i + 1, has_base)
        r["collision_free"] = free
        recs.append(r)
    doc = {"scene": str(scene_dir), "weights": det.weights, "mounting": det.mounting,
           "T_base_camera": None if det.T_base_camera is None else det.T_base_camera.tolist(), "grasps": recs}
    con = Console()
    frame = "base" if has_base else "camera"
    tab = Table(title=f"{len(recs)} grasps in {scene_dir} (poses in the {frame} frame, mounting: {det.mounting})")
    for c in ("rank", "quality", "pixel (u, v)", "angle °", "width px", "width cm", "tcp xyz (m)", "free"):
        tab.add_column(c)
    for r, p in zip(recs, det.poses):
        T = p.T_base_tcp if has_base else p.T_camera_tcp
        tab.add_row(str(r["rank"]), f"{r['quality']:.3f}", f"({r['pixel'][0]:.0f}, {r['pixel'][1]:.0f})",
                    f"{np.degrees(r['angle_rad']):.1f}", f"{r['width_px']:.1f}", f"{100 * r['width_m']:.1f}",
                    "({:.3f}, {:.3f}, {:.3f})".format(*T[:3, 3]), "yes" if r["collision_free"] else "no")
    con.print(tab)
    if not recs:
        raise NoGraspError(f"{scene_dir}: no grasp found")
    if json_out is not None:
        json_out = Path(json_out)
        json_out.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write_bytes(json_out, json.dumps(doc, indent=2).encode())
        con.print(f"wrote {json_out}")


def load_plan(run_dir: Path) -> GraspPlan:
    """Rebuild the GraspPlan saved in a run folder's ``trajectory.npz``."""
    from gflab.types import JointTrajectory

    f = Path(run_dir) / "trajectory.npz"
    if not f.exists():
        raise GflabError(f"{f}: not found (is {run_dir} a folder written by `gflab grasp`?)")
    z = np.load(f)
    phases = {str(n): (float(a), float(b)) for n, (a, b) in zip(z["phase_names"], z["phase_bounds"])}
    traj = JointTrajectory(z["t"], z["q"], z["qd"], z["qdd"], z["gripper"], phases)
    return GraspPlan(traj, z["q_grasp"], z["T_base_tcp"], float(z["width_m"]), float(z["approach_m"]),
                     float(z["lift_m"]))


def run_replay_cli(run_dir: Path, seed: int = 0) -> None:
    """`gflab replay`: re-run the saved plan in the simulator, update grasp.json's sim block and rewrite run.rrd."""
    from rich.console import Console

    run_dir = Path(run_dir)
    gj = run_dir / "grasp.json"
    if not gj.exists():
        raise GflabError(f"{gj}: not found (is {run_dir} a folder written by `gflab grasp`?)")
    try:
        doc = json.loads(gj.read_text())
    except json.JSONDecodeError as e:
        raise GflabError(f"{gj}: not valid JSON ({e})") from e
    plan = load_plan(run_dir)
    st = _Stages(verbose=True)
    det = run_detect(doc["scene"], weights=doc.get("weights") if doc.get("weights") != "<in-memory>" else None,
                     stages=st)
    if doc.get("T_base_camera") is not None and det.mounting == "virtual":
        T = np.asarray(doc["T_base_camera"], float)
        det = dataclasses.replace(det, T_base_camera=T, poses=[with_base(p, T) for p in det.poses],
                                  cloud=dataclasses.replace(det.cloud, T_base_camera=T))
    with st.stage("replay", "SAPIEN physics replay of the saved plan"):
        from gflab.sim.replay import replay_plan

        objs, _ = sim_objects_for(det)
        replay = replay_plan(plan, objs, seed=seed)
    run = GraspRun(det, plan, (doc.get("chosen") or {}).get("rank", 1), replay, (doc.get("plan") or {}).get("attempts", []),
                   st.timings, run_dir)
    with st.stage("record", f"rewriting {run_dir / 'run.rrd'}"):
        write_recording(run, run_dir / "run.rrd")
        doc["sim"] = {"success": bool(replay.success), "lift_height_m": float(replay.lift_height_m),
                      "reason": replay.reason, "object_id": replay.object_id}
        _atomic_write_bytes(gj, json.dumps(doc, indent=2).encode())
    Console().print(f"replay: {'SUCCESS' if replay.success else 'FAILED'} ({replay.reason}), "
                    f"lift {100 * replay.lift_height_m:.1f} cm; wrote {run_dir / 'run.rrd'}")
