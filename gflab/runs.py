"""Run folders: what ``gflab grasp`` writes, and what ``gflab replay`` reads back (no weights, no new detection).

A run folder (``runs/<scene>-<timestamp>/`` by default) holds:

- ``grasp.json`` – the document of :func:`grasp_json` (schema there), with ``"schema": 3`` (:data:`SCHEMA`);
- ``trajectory.npz`` – the plan: ``t`` (N,), ``q``/``qd``/``qdd`` (N, 6), ``gripper`` (N,), ``phase_names``,
  ``phase_bounds`` (P, 2), ``q_grasp``, ``T_base_tcp``, ``opening_m`` (the jaw opening; ``width_m`` before schema
  3), ``approach_m``, ``lift_m``;
- ``geometry.npz`` – the scene in the base frame (:class:`gflab.types.SceneGeometry`): ``points``, ``colors``,
  ``table_normal``/``table_origin`` (absent without a table), ``object_names``, ``object_points`` (concatenated),
  ``object_sizes`` (points per object), ``camera_position`` and ``schema``; for a synthetic capture with a calibrated
  base also the true objects the replay uses (``sim_names``, ``sim_T_base_object`` (K, 4, 4), ``sim_vertex_counts``,
  ``sim_vertices`` (object frames, metres, concatenated), ``sim_face_counts``, ``sim_faces``, ``sim_mass`` (kg, NaN:
  from the density), ``sim_density``, ``sim_friction``, ``sim_is_target``, ``sim_collision``, ``sim_table_z``), so a
  replay never re-reads the capture folder (it may have moved or changed);
- ``maps.npz`` – the detector's maps at model resolution (float16);
- ``overlay.png`` – the colour image with the ranked grasps (one label per place), a legend (the executed grasp with
  its object width and jaw opening, the other candidates, the rejected ones counted by reason) and the robot base;
- ``run.rrd`` – the Rerun recording (``rerun run.rrd``).

Every file of a run is written into a temporary sibling folder that is put in place as a whole at the end
(:func:`gflab.fileio.atomic_dir`: renamed, or swapped with the previous run under ``--overwrite``), so a failure or a
kill at any moment leaves the previous run or the complete new one, never a mixture.

Reading (:func:`load_run`) checks every field it uses and reports a broken file in one line naming it. Schemas: a
folder without a ``schema`` key is schema 1 (gflab before 0.1.0's safe outputs: read as it was, its true objects
re-read from the capture folder); schema 2 adds the true objects to ``geometry.npz``; schema 3 names the two
widths of ``grasp.json`` apart: ``grasps[].width_m`` (the object's width across the closing line, contact to contact)
becomes ``object_width_m``, ``chosen.width_m`` (the jaw opening planned: the object width plus the gripper's open
margin, at most the stroke) becomes ``opening_m`` (and ``trajectory.npz``'s ``width_m`` ``opening_m``). Older schemas
are read with their own keys; a newer schema is refused, naming the file.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from gflab.errors import GflabError
from gflab.fileio import atomic_dir, atomic_path, atomic_write_json
from gflab.lift.robustness import com_rule
from gflab.results import GraspRun
from gflab.types import Grasp2D, GraspPlan, GraspPose, JointTrajectory, PlanAttempt, ReplayResult, SceneGeometry

if TYPE_CHECKING:  # pragma: no cover
    from gflab.grasp.detector_process import DetectorProcess
    from gflab.sim.objects import SimObject

#: Version of the run folder's layout (``grasp.json`` and ``geometry.npz`` carry it; absent = 1).
SCHEMA = 3
#: The first schema whose ``grasp.json`` says ``object_width_m`` / ``opening_m`` (before: ``width_m`` for both).
WIDTHS_NAMED = 3
MOUNTINGS = ("capture", "virtual", "none")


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
    """One ``grasps`` record: rank, quality, pixel [u, v], angle_rad, width_px, jaw_px, object_width_m (the object's
    width across the closing line, contact to contact, m), depth_m, collision_free, source ("network" or
    "analytic"), object_id (the cloud cluster), robustness ({perturbation_share, com_offset_m, com_along_m,
    object_extent_m, com_share, stroke_margin_m, score}, :class:`~gflab.types.Robustness`; null when not scored), and
    ``T_base_tcp`` (with a base) and ``T_camera_tcp`` as 4×4 nested lists."""
    g = pose.grasp2d
    rec: dict[str, Any] = {
        "rank": int(rank), "quality": float(pose.quality), "pixel": [float(g.center[0]), float(g.center[1])],
        "angle_rad": float(g.angle), "width_px": float(g.width), "jaw_px": float(g.jaw),
        "object_width_m": float(pose.width_m), "depth_m": float(pose.depth_m), "collision_free": bool(free),
        "source": pose.source, "object_id": int(pose.object_id),
        "robustness": None if pose.robustness is None else {
            "perturbation_share": round(pose.robustness.perturbation_share, 4),
            "com_offset_m": round(pose.robustness.com_offset_m, 5),
            "com_along_m": round(pose.robustness.com_along_m, 5),
            "object_extent_m": round(pose.robustness.object_extent_m, 5),
            "com_share": round(pose.robustness.com_share, 4),
            "stroke_margin_m": round(pose.robustness.stroke_margin_m, 5), "score": round(pose.robustness.score, 4)},
        "T_camera_tcp": np.asarray(pose.T_camera_tcp, float).tolist()}
    if has_base:
        rec["T_base_tcp"] = np.asarray(pose.T_base_tcp, float).tolist()
    return rec


# --------------------------------------------------------------------------------------------------------------
# checks of what a run folder holds (one line naming the file and the field)
# --------------------------------------------------------------------------------------------------------------
def _number(v: Any, where: str, name: str) -> float:
    """A finite number (not a bool, not a string)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise GflabError(f"{where}: {name} must be a finite number, got {v!r}")
    return float(v)


def _integer(v: Any, where: str, name: str) -> int:
    """An integer (not a bool, a float or a string)."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise GflabError(f"{where}: {name} must be an integer, got {v!r}")
    return int(v)


def _matrix(v: Any, where: str, name: str, shape: tuple[int, ...] = (4, 4)) -> np.ndarray:
    """A finite float64 array of ``shape`` from nested lists of numbers (strings refused)."""
    from gflab.capture import all_numbers

    if not all_numbers(v):
        raise GflabError(f"{where}: {name} must be a {'×'.join(map(str, shape))} list of numbers")
    try:
        A = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise GflabError(f"{where}: {name} must be a {'×'.join(map(str, shape))} list of numbers") from None
    if A.shape != shape or not np.all(np.isfinite(A)):
        raise GflabError(f"{where}: {name} must be a finite {'×'.join(map(str, shape))} array, got shape {A.shape}")
    return A


def pose_from_json(rec: Any, where: str = "grasp.json", name: str = "grasps[]", schema: int = SCHEMA) -> GraspPose:
    """Inverse of :func:`pose_json` (without a base, ``T_base_tcp`` = ``T_camera_tcp``); every field checked
    (:class:`GflabError` naming ``where`` and the field). The object width is ``object_width_m``, or ``width_m`` in
    a document of a ``schema`` before :data:`WIDTHS_NAMED`."""
    if not isinstance(rec, dict):
        raise GflabError(f"{where}: {name} must be an object, got {type(rec).__name__}")
    px = rec.get("pixel")
    if not isinstance(px, list) or len(px) != 2:
        raise GflabError(f"{where}: {name}.pixel must be [u, v], got {px!r}")
    u, v = (_number(x, where, f"{name}.pixel") for x in px)
    angle = _number(rec.get("angle_rad"), where, f"{name}.angle_rad")
    width_px = _number(rec.get("width_px"), where, f"{name}.width_px")
    jaw = _number(rec.get("jaw_px", 10.0), where, f"{name}.jaw_px")
    quality = _number(rec.get("quality"), where, f"{name}.quality")
    key = object_width_key(schema)
    width_m = _number(rec.get(key), where, f"{name}.{key}")
    depth = _number(rec.get("depth_m", 0.0), where, f"{name}.depth_m")
    T_ct = _matrix(rec.get("T_camera_tcp"), where, f"{name}.T_camera_tcp")
    T_bt = _matrix(rec["T_base_tcp"], where, f"{name}.T_base_tcp") if "T_base_tcp" in rec else T_ct
    return GraspPose(T_bt, width_m, quality, Grasp2D((u, v), angle, width_px, jaw, quality), T_ct, depth)


def object_width_key(schema: int) -> str:
    """The key of a candidate's object width in a ``grasp.json`` of ``schema``."""
    return "object_width_m" if schema >= WIDTHS_NAMED else "width_m"


def opening_key(schema: int) -> str:
    """The key of the planned jaw opening in ``chosen`` of a ``grasp.json`` of ``schema``."""
    return "opening_m" if schema >= WIDTHS_NAMED else "width_m"


def grasp_json(run: GraspRun) -> dict[str, Any]:
    """The ``grasp.json`` document.

    Schema (``schema``: :data:`SCHEMA`): ``scene`` (capture folder), ``weights``, ``mounting`` ("capture" |
    "virtual" | "none"), ``T_base_camera`` (4×4 or null), ``grasps`` (the ranked candidates, see :func:`pose_json`),
    ``rejected`` (image grasps that did not become candidates: pixel, angle_rad, width_px, quality, reason),
    ``chosen`` (rank, T_base_tcp actually planned, object_width_m: the candidate's object width, opening_m: the jaw
    opening planned = object width + the gripper's open margin, at most the stroke, com_rule: {share, limit, met,
    reason when not met} of :func:`gflab.lift.robustness.com_rule`) or null, ``plan`` (duration_s, phases {name: [t0, t1]},
    approach_m, lift_m, n_samples) or null, ``attempts`` (every candidate tried: rank, ok, reason, error), ``sim``
    (success, lift_height_m, reason, object_id, verified, judged_in: "scene.json" for a synthetic capture's true
    meshes or "clusters" for the objects rebuilt from the capture; with ``--trials N``: trials, successes,
    success_rate, seed)
    or null with ``--no-sim``, ``verify`` (with ``--verify K``: k, trials, candidates [{rank, successes}],
    chosen_rank, seconds; else null), ``timings_s`` per stage, and ``notes`` (corrections made to the input, e.g. the calibration's
    rotation made orthonormal; absent when there is none).
    """
    det = run.detect
    has_base = det.T_base_camera is not None
    plan = run.plan
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "scene": str(det.capture.path), "weights": det.weights, "mounting": det.mounting,
        "T_base_camera": None if det.T_base_camera is None else np.asarray(det.T_base_camera).tolist(),
        "grasps": [pose_json(p, i + 1, f, has_base) for i, (p, f) in enumerate(zip(det.poses, det.collision_free))],
        "chosen": None if plan is None else {
            "rank": run.chosen_rank, "T_base_tcp": plan.T_base_tcp.tolist(),
            "object_width_m": None if run.chosen_pose is None else float(run.chosen_pose.width_m),
            "opening_m": float(plan.width_m),
            "com_rule": com_rule(det.poses, run.chosen_rank, run.attempts, det.collision_free)},
        "plan": None if plan is None else {
            "duration_s": plan.trajectory.duration,
            "phases": {k: [float(a), float(b)] for k, (a, b) in plan.trajectory.phases.items()},
            "approach_m": float(plan.approach_m), "lift_m": float(plan.lift_m),
            "n_samples": int(len(plan.trajectory.t))},
        "rejected": [r.to_json() for r in det.rejected],
        "attempts": [a.to_json() for a in run.attempts],
        "sim": replay_json(run.replay, run.trial_successes, run.trial_seed),
        "verify": None if run.verification is None else run.verification.as_json(),
        "timings_s": {k: round(v, 3) for k, v in run.timings.items()},
    }
    from gflab.capture import capture_notes

    if doc["sim"] is not None:  # with --verify the choice used the rebuilt scene that judges a real capture's replay
        from gflab.verify import judged_in

        doc["sim"]["verified"] = run.verification is not None
        doc["sim"]["judged_in"] = judged_in(det)
    notes = capture_notes(det.capture)
    if notes:
        doc["notes"] = notes
    return doc


def save_plan(plan: GraspPlan, path: Path) -> None:
    """Write ``trajectory.npz`` (see the module docstring)."""
    tr = plan.trajectory
    names = list(tr.phases)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, gripper=tr.gripper, phase_names=np.array(names),
                 phase_bounds=np.array([tr.phases[k] for k in names], float).reshape(-1, 2), q_grasp=plan.q_grasp,
                 T_base_tcp=plan.T_base_tcp, opening_m=plan.width_m, approach_m=plan.approach_m, lift_m=plan.lift_m)


def _array(z: Any, key: str, f: Path, *, kind: str = "f", shape: Sequence[int | None] | None = None,
           finite: bool = True) -> np.ndarray:
    """Array ``key`` of a loaded ``.npz`` checked for its kind (``"f"`` numbers, ``"i"`` integers, ``"U"`` text,
    ``"b"`` booleans), its shape (None = any length on that axis) and finiteness."""
    if key not in z:
        raise GflabError(f"{f}: missing array {key!r} (not written by gflab grasp, or by an older gflab?)")
    try:
        a = z[key]
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib_error()) as e:
        raise GflabError(f"{f}: array {key!r} cannot be read ({_why(e)})") from None
    ok_kind = {"f": a.dtype.kind in "fiu", "i": a.dtype.kind in "iu", "U": a.dtype.kind in "US",
               "b": a.dtype.kind == "b"}[kind]
    if not ok_kind:
        raise GflabError(f"{f}: array {key!r} has dtype {a.dtype}, expected "
                         f"{ {'f': 'numbers', 'i': 'integers', 'U': 'text', 'b': 'booleans'}[kind]}")
    if shape is not None and (a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape))):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise GflabError(f"{f}: array {key!r} has shape {a.shape}, expected {want}")
    if finite and kind == "f" and not np.all(np.isfinite(a)):
        raise GflabError(f"{f}: array {key!r} has non-finite values")
    return np.array(a, dtype=np.float64) if kind == "f" else np.array(a)


def zlib_error() -> type[Exception]:
    import zlib

    return zlib.error


def _why(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}" if str(e) else type(e).__name__


def load_plan(run_dir: str | Path, limits: bool = False, robot: str | None = None) -> GraspPlan:
    """The plan saved in a run folder's ``trajectory.npz``, checked: shapes, finite values, increasing times, phases
    within the trajectory, and with ``limits`` positions, velocities and accelerations within the robot's limits
    (:func:`check_plan_limits`; exports check their own, scaled limits)."""
    f = Path(run_dir) / "trajectory.npz"
    z = _load_npz(f, run_dir)
    t = _array(z, "t", f, shape=(None,))
    n = len(t)
    q, qd, qdd = (_array(z, k, f, shape=(n, 6)) for k in ("q", "qd", "qdd"))
    gripper = _array(z, "gripper", f, shape=(n,))
    names = _array(z, "phase_names", f, kind="U", shape=(None,))
    bounds = _array(z, "phase_bounds", f, shape=(len(names), 2))
    q_grasp = _array(z, "q_grasp", f, shape=(6,))
    T = _array(z, "T_base_tcp", f, shape=(4, 4))
    opening = "opening_m" if "opening_m" in z else "width_m"  # width_m: written before schema 3
    width_m, approach_m, lift_m = (float(_array(z, k, f, shape=())) for k in (opening, "approach_m", "lift_m"))
    if n < 2 or np.any(np.diff(t) <= 0):
        raise GflabError(f"{f}: sample times 't' must be at least 2 and strictly increasing")
    if np.any(bounds[:, 0] > bounds[:, 1]) or (len(bounds) and (bounds.min() < t[0] - 1e-6
                                                                 or bounds.max() > t[-1] + 1e-6)):
        raise GflabError(f"{f}: phase_bounds lie outside the trajectory's times [{t[0]:.3f}, {t[-1]:.3f}] s")
    if limits:
        check_plan_limits(f, t, q, qd, qdd, q_grasp, robot)
    phases = {str(nm): (float(a), float(b)) for nm, (a, b) in zip(names, bounds)}
    return GraspPlan(JointTrajectory(t, q, qd, qdd, gripper, phases), q_grasp, T, width_m, approach_m, lift_m)


#: Relative slack of the replay's limit checks (the planner's own check allows exactly the limit).
LIMIT_RTOL = 1e-6


def check_plan_limits(where: str | Path, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                      q_grasp: np.ndarray, robot: str | None = None) -> None:
    """Raise :class:`GflabError` naming the first joint position, velocity or acceleration outside the robot's
    limits (``q_lower``/``q_upper`` rad, ``v_max`` rad/s, ``a_max`` rad/s²) — a plan a replay refuses to run."""
    from gflab.robot.spec import DEFAULT_ROBOT, robot_spec

    spec = robot_spec(robot or DEFAULT_ROBOT)
    lo, hi = np.asarray(spec.q_lower), np.asarray(spec.q_upper)
    tol = LIMIT_RTOL * np.maximum(np.abs(lo), np.abs(hi))
    checks = (("position", "rad", np.vstack([q, q_grasp[None]]), lo - tol, hi + tol),
              ("velocity", "rad/s", qd, -spec.v_max * (1 + LIMIT_RTOL), spec.v_max * (1 + LIMIT_RTOL)),
              ("acceleration", "rad/s²", qdd, -spec.a_max * (1 + LIMIT_RTOL), spec.a_max * (1 + LIMIT_RTOL)))
    for kind, unit, arr, a, b in checks:
        bad = (arr < a) | (arr > b)
        if bad.any():
            i, j = (int(x) for x in np.argwhere(bad)[0])
            at = f"t = {t[i]:.3f} s" if i < len(t) else "the grasp configuration q_grasp"
            raise GflabError(f"{where}: {spec.arm_joints[j]} {kind} {arr[i, j]:.4f} {unit} at {at} is outside the "
                             f"{spec.name} limits [{a[j]:.4f}, {b[j]:.4f}] {unit}; refusing to replay this plan")


def save_geometry(geometry: SceneGeometry, path: Path, sim_objects: "Sequence[SimObject] | None" = None,
                  sim_table_z: float = 0.0) -> None:
    """Write ``geometry.npz`` (see the module docstring); ``sim_objects``: the true objects of a synthetic scene
    (their meshes and poses are stored, so the replay does not need the capture folder)."""
    arrays: dict[str, Any] = {
        "schema": np.int64(SCHEMA),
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
    if sim_objects:
        arrays.update(_sim_arrays(sim_objects), sim_table_z=np.float64(sim_table_z))
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)


def _sim_arrays(objects: "Sequence[SimObject]") -> dict[str, np.ndarray]:
    meshes = [o.load_mesh() for o in objects]
    faces = [np.zeros((0, 3), np.int64) if fc is None else np.asarray(fc, np.int64) for _, fc in meshes]
    return {
        "sim_names": np.array([o.name for o in objects], dtype=str),
        "sim_T_base_object": np.stack([np.asarray(o.T_base_object, float) for o in objects]),
        "sim_vertex_counts": np.array([len(v) for v, _ in meshes], np.int64),
        "sim_vertices": np.concatenate([np.asarray(v, np.float64) for v, _ in meshes]),
        "sim_face_counts": np.array([len(fc) for fc in faces], np.int64),
        "sim_faces": np.concatenate(faces),
        "sim_mass": np.array([np.nan if o.mass is None else o.mass for o in objects], float),
        "sim_density": np.array([o.density for o in objects], float),
        "sim_friction": np.array([o.friction for o in objects], float),
        "sim_is_target": np.array([o.is_target for o in objects], bool),
        "sim_collision": np.array([o.collision for o in objects], dtype=str)}


def _split(flat: np.ndarray, counts: np.ndarray, f: Path, what: str) -> list[np.ndarray]:
    if np.any(counts < 0) or int(counts.sum()) != len(flat):
        raise GflabError(f"{f}: {what} counts ({int(counts.sum())} in all) do not match the {len(flat)} stored rows")
    return np.split(flat, np.cumsum(counts)[:-1]) if len(counts) else []


def load_geometry(run_dir: str | Path) -> SceneGeometry:
    """The scene geometry saved in a run folder's ``geometry.npz`` (checked: shapes, counts, finite values)."""
    f = Path(run_dir) / "geometry.npz"
    z = _load_npz(f, run_dir)
    _check_schema(int(_array(z, "schema", f, kind="i", shape=())) if "schema" in z else 1, f)
    pts = _array(z, "points", f, shape=(None, 3))
    cols = _array(z, "colors", f, shape=(len(pts), 3))
    names = _array(z, "object_names", f, kind="U", shape=(None,))
    sizes = _array(z, "object_sizes", f, kind="i", shape=(len(names),))
    obj = _split(_array(z, "object_points", f, shape=(None, 3)), sizes, f, "object_sizes")
    table = [_array(z, k, f, shape=(3,)) if k in z else None for k in ("table_normal", "table_origin")]
    cam = _array(z, "camera_position", f, shape=(3,)) if "camera_position" in z else None
    return SceneGeometry(points=pts, colors=cols, table_normal=table[0], table_origin=table[1],
                         object_names=tuple(str(n) for n in names), object_points=tuple(obj), camera_position=cam)


def load_sim_objects(run_dir: str | Path) -> "tuple[list[SimObject], float] | None":
    """The true objects stored in ``geometry.npz`` (schema 2, synthetic scenes with a calibrated base) and the table
    height, or None when the run stored none (a real capture, a virtual base, or an older run)."""
    from gflab.sim.objects import SimObject

    f = Path(run_dir) / "geometry.npz"
    z = _load_npz(f, run_dir)
    if "sim_names" not in z:
        return None
    names = _array(z, "sim_names", f, kind="U", shape=(None,))
    k = len(names)
    T = _array(z, "sim_T_base_object", f, shape=(k, 4, 4))
    verts = _split(_array(z, "sim_vertices", f, shape=(None, 3)),
                   _array(z, "sim_vertex_counts", f, kind="i", shape=(k,)), f, "sim_vertex_counts")
    faces = _split(_array(z, "sim_faces", f, kind="i", shape=(None, 3)),
                   _array(z, "sim_face_counts", f, kind="i", shape=(k,)), f, "sim_face_counts")
    mass = _array(z, "sim_mass", f, shape=(k,), finite=False)
    density, friction = (_array(z, key, f, shape=(k,)) for key in ("sim_density", "sim_friction"))
    target = _array(z, "sim_is_target", f, kind="b", shape=(k,))
    collision = _array(z, "sim_collision", f, kind="U", shape=(k,))
    table_z = float(_array(z, "sim_table_z", f, shape=()))
    out = []
    for i in range(k):
        if len(faces[i]) and (faces[i].min() < 0 or faces[i].max() >= len(verts[i])):
            raise GflabError(f"{f}: object {names[i]!r} has face indices outside its {len(verts[i])} vertices")
        if str(collision[i]) not in ("auto", "hull", "coacd"):
            raise GflabError(f"{f}: object {names[i]!r} has an unknown collision mode {str(collision[i])!r}")
        try:
            out.append(SimObject(name=str(names[i]), T_base_object=T[i], vertices=verts[i],
                                 faces=faces[i] if len(faces[i]) else None, density=float(density[i]),
                                 mass=None if not np.isfinite(mass[i]) else float(mass[i]),
                                 friction=float(friction[i]), is_target=bool(target[i]),
                                 collision=str(collision[i])))  # type: ignore[arg-type]
        except GflabError as e:
            raise GflabError(f"{f}: {e}") from None
    return out, table_z


def _load_npz(f: Path, run_dir: str | Path) -> Any:
    """``np.load`` of a run's ``.npz`` (never unpickling: object arrays are refused), one-line errors."""
    if not f.is_file():
        raise GflabError(f"{f}: not found (is {run_dir} a folder written by `gflab grasp`?)")
    if f.stat().st_size == 0:
        raise GflabError(f"{f}: the file is empty (0 bytes; an interrupted write?)")
    try:
        z = np.load(f, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise GflabError(f"{f}: not a readable .npz file ({_why(e)})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise GflabError(f"{f}: not a .npz archive (a single array)")
    return z


def _check_schema(schema: Any, where: str | Path) -> int:
    """A supported ``schema`` (an integer 1..:data:`SCHEMA`; absent = 1)."""
    if isinstance(schema, bool) or not isinstance(schema, (int, np.integer)):
        raise GflabError(f"{where}: schema must be an integer, got {schema!r}")
    if schema < 1:
        raise GflabError(f"{where}: schema {schema} is not a gflab run schema")
    if schema > SCHEMA:
        raise GflabError(f"{where}: written by a newer gflab (schema {schema}; this gflab reads schemas 1 to "
                         f"{SCHEMA}); upgrade gflab to read it")
    return int(schema)


def load_maps(run_dir: str | Path) -> dict[str, np.ndarray]:
    """The detector's maps of a run folder (``maps.npz``; none when absent): named 2-D float arrays."""
    f = Path(run_dir) / "maps.npz"
    if not f.exists():
        return {}
    z = _load_npz(f, run_dir)
    out = {}
    for k in z.files:
        a = _array(z, k, f, finite=False)
        if a.ndim != 2:
            raise GflabError(f"{f}: map {k!r} has shape {a.shape}, expected a 2-D image")
        out[k] = a.astype(np.float32)
    return out


def recording_args(run: GraspRun, geometry: SceneGeometry | None = None,
                   sim_objects: "Sequence[SimObject] | None" = None) -> dict[str, Any]:
    """The keyword arguments of :func:`gflab.record.record_run` for a run, all but the path (``geometry``: the
    run's :meth:`~gflab.results.DetectResult.geometry` when already computed; ``sim_objects``: the objects of the
    replay when already known). Plain data: they can be sent to another process that writes the recording."""
    from gflab.console import summary_dict

    det = run.detect
    geometry = det.geometry() if geometry is None else geometry
    if run.replay is None:
        sim_objects = None
    elif sim_objects is None:
        from gflab.sim.objects import objects_for_replay

        sim_objects = objects_for_replay(geometry, det.capture.path, calibrated=det.mounting == "capture").objects
    return dict(name=Path(str(det.capture.path)).name, geometry=geometry, capture=det.capture,
                T_base_camera=det.T_base_camera, candidates=det.poses, maps=det.prediction.maps, plan=run.plan,
                chosen=run.chosen_pose, replay=run.replay, summary=summary_dict(run),
                sim_objects=list(sim_objects) if sim_objects is not None else None,
                rejected=[r.grasp2d for r in det.rejected], legend=overlay_legend(run))


def write_recording(run: GraspRun, path: str | Path, geometry: SceneGeometry | None = None,
                    sim_objects: "Sequence[SimObject] | None" = None) -> Path:
    """The Rerun recording of a run (every stage; see :func:`gflab.record.record_run`), saved to ``path``
    (``geometry``, ``sim_objects``: as :func:`recording_args`)."""
    from gflab.record import record_run

    return record_run(path, **recording_args(run, geometry, sim_objects))


def write_run(run: GraspRun, out_dir: str | Path, overwrite: bool = False) -> Path:
    """Write a run's folder (see the module docstring) atomically; returns ``out_dir``.

    Raises:
        GflabError: ``out_dir`` is not empty (without ``overwrite``), is a capture folder, or is being written by
            another run (:func:`gflab.fileio.atomic_dir`).
    """
    out_dir = Path(out_dir)
    with atomic_dir(out_dir, overwrite=overwrite) as tmp:
        write_run_files(run, tmp, shown=out_dir)
    return out_dir


def overlay_legend(run: GraspRun) -> list[tuple[str, str]]:
    """The legend of a run's ``overlay.png`` (:func:`gflab.viz.overlay.legend_lines`): the executed grasp with its
    object width and jaw opening, the other candidates (with the planner's refusals before the executed one), the
    rejected image grasps counted by reason."""
    from gflab.viz.overlay import legend_lines

    det = run.detect
    chosen = run.chosen_rank if run.plan is not None and run.chosen_pose is not None else None
    refused = [a.reason or a.error for a in run.attempts if not a.ok and (chosen is None or a.rank < chosen)]
    return legend_lines(len(det.poses), None if chosen is None else chosen - 1,
                        None if chosen is None else run.chosen_pose.width_m,  # type: ignore[union-attr]
                        None if run.plan is None else run.plan.width_m,
                        rejected=[r.reason for r in det.rejected], refused=refused,
                        executed_word="executed" if run.replay is not None else "planned")


def overlay_picture(run: GraspRun) -> np.ndarray:
    """``overlay.png`` of a run (RGB): the ranked candidates, the executed one in blue, one label per place, the
    rejected grasps faint, the legend (:func:`overlay_legend`) and the robot base (never over an object of the
    scene's labels: at the image edge with an arrow instead)."""
    from gflab.viz.overlay import draw_grasps, draw_robot_base

    det = run.detect
    objects = np.asarray(det.cloud.labels) >= 0 if getattr(det.cloud, "labels", None) is not None else None
    chosen = run.chosen_rank if run.plan is not None and run.chosen_pose is not None else None
    taken: list[tuple[int, int, int, int]] = []
    img = draw_grasps(det.capture.color, pred=[p.grasp2d for p in det.poses],
                      rejected=[r.grasp2d for r in det.rejected], executed=None if chosen is None else chosen - 1,
                      legend=overlay_legend(run), objects=objects, taken=taken)
    if det.T_base_camera is not None:
        draw_robot_base(img, det.T_base_camera, det.capture.intrinsics,
                        "robot base (virtual)" if det.mounting == "virtual" else "robot base", objects=objects,
                        taken=taken)
    return img


def write_run_files(run: GraspRun, folder: str | Path, shown: str | Path | None = None,
                    recorder: "DetectorProcess | None" = None) -> None:
    """Write every file of a run into ``folder`` (normally the temporary folder of :func:`write_run`; ``shown``
    names the final folder in messages). With ``recorder`` (the command's worker process, idle after the
    detection) ``run.rrd`` is written there while this process writes the other files: the same recording
    (:func:`recording_args`), in a process that imported Rerun while this one planned and replayed. A failure of
    either stops the worker before the error goes on, so nothing writes into ``folder`` after this returns."""
    import time

    import cv2

    from gflab.sim.objects import objects_for_replay

    det = run.detect
    tmp = Path(folder)
    t0 = time.perf_counter()
    geometry = det.geometry()
    true_scene = None
    if det.mounting == "capture" and det.capture.path and (Path(det.capture.path) / "scene.json").exists():
        true_scene = objects_for_replay(geometry, det.capture.path, calibrated=True)
    sim_objects = true_scene.objects if true_scene is not None else None
    if recorder is None:
        write_recording(run, tmp / "run.rrd", geometry, sim_objects=sim_objects)
    try:
        if recorder is not None:  # inside: a Ctrl-C in the middle of sending the data also stops the child
            recorder.start_recording(tmp / "run.rrd", recording_args(run, geometry, sim_objects))
        save_geometry(geometry, tmp / "geometry.npz", sim_objects=sim_objects,
                      sim_table_z=true_scene.table_z if true_scene is not None else 0.0)
        if run.plan is not None:
            save_plan(run.plan, tmp / "trajectory.npz")
        with atomic_path(tmp / "maps.npz") as mtmp, open(mtmp, "wb") as f:
            np.savez_compressed(f, **{k: np.asarray(v, np.float16) for k, v in det.prediction.maps.items()})
        img = overlay_picture(run)
        with atomic_path(tmp / "overlay.png") as otmp:
            if not cv2.imwrite(str(otmp), img[..., ::-1]):
                raise GflabError(f"{shown or tmp}: could not write overlay.png")
        if recorder is not None:
            recorder.finish_recording()
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    doc = grasp_json(run)
    doc["timings_s"]["record"] = round(time.perf_counter() - t0, 3)
    atomic_write_json(tmp / "grasp.json", doc)


@dataclass(frozen=True, eq=False)
class SavedRun:
    """A run folder read back: its ``grasp.json`` document, plan, geometry, candidates and maps, and (schema 2,
    synthetic scenes with a calibrated base) the true objects the replay puts on the table (``sim_objects``, None
    otherwise) with the table height ``sim_table_z``."""

    run_dir: Path
    doc: dict[str, Any]
    plan: GraspPlan
    geometry: SceneGeometry
    candidates: tuple[GraspPose, ...]
    maps: dict[str, np.ndarray]
    sim_objects: "tuple[SimObject, ...] | None" = None
    sim_table_z: float = 0.0

    @property
    def schema(self) -> int:
        """The folder's schema (1 when ``grasp.json`` has none)."""
        return int(self.doc.get("schema", 1))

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


def check_grasp_doc(doc: Any, where: str | Path) -> tuple[GraspPose, ...]:
    """Check every field of a ``grasp.json`` document that a replay or an export reads; returns the candidates.

    Raises :class:`GflabError` naming ``where`` and the field: not an object, an unsupported ``schema``, ``scene``
    not a path (text) or null, ``mounting`` not one of :data:`MOUNTINGS`, ``T_base_camera`` not a rigid 4×4 or null,
    ``grasps`` not a list of candidates, ``chosen`` not null or an object whose ``rank`` (an integer) names a
    candidate, ``sim`` / ``plan`` not an object or null, ``attempts`` not a list.
    """
    from gflab.capture import check_rigid
    from gflab.errors import CaptureError

    if not isinstance(doc, dict):
        raise GflabError(f"{where}: not a gflab grasp.json (a JSON object is expected, got {type(doc).__name__})")
    schema = _check_schema(doc.get("schema", 1), where)
    scene = doc.get("scene")
    if scene is not None and not isinstance(scene, str):
        raise GflabError(f"{where}: 'scene' must be the capture folder's path (text) or null, got {scene!r}")
    if doc.get("mounting", "none") not in MOUNTINGS:
        raise GflabError(f"{where}: 'mounting' must be one of {', '.join(MOUNTINGS)}, got {doc.get('mounting')!r}")
    if doc.get("T_base_camera") is not None:
        T = _matrix(doc["T_base_camera"], str(where), "'T_base_camera'")
        try:
            check_rigid(T, str(where))
        except CaptureError as e:
            raise GflabError(str(e)) from None
    elif doc.get("mounting") in ("capture", "virtual"):
        raise GflabError(f"{where}: 'mounting' is {doc['mounting']!r} but 'T_base_camera' is missing")
    grasps = doc.get("grasps", [])
    if not isinstance(grasps, list):
        raise GflabError(f"{where}: 'grasps' must be a list, got {type(grasps).__name__}")
    candidates = tuple(pose_from_json(r, str(where), f"grasps[{i}]", schema) for i, r in enumerate(grasps))
    for key in ("chosen", "sim", "plan"):
        if doc.get(key) is not None and not isinstance(doc[key], dict):
            raise GflabError(f"{where}: {key!r} must be an object or null, got {doc[key]!r}")
    chosen = doc.get("chosen")
    if chosen is not None:
        rank = _integer(chosen.get("rank"), str(where), "chosen.rank")
        if not 1 <= rank <= len(candidates):
            raise GflabError(f"{where}: chosen.rank {rank} names no candidate (there are {len(candidates)})")
        if opening_key(schema) in chosen:
            _number(chosen[opening_key(schema)], str(where), f"chosen.{opening_key(schema)}")
    if not isinstance(doc.get("attempts", []), list):
        raise GflabError(f"{where}: 'attempts' must be a list, got {type(doc['attempts']).__name__}")
    return candidates


def read_grasp_json(run_dir: str | Path) -> tuple[Any, Path]:
    """(the parsed ``grasp.json`` of a run folder, its path); one-line errors when it is missing, not JSON, or of a
    schema this gflab does not read (a newer one: the message names the file; the other fields are checked by
    :func:`check_grasp_doc`)."""
    gj = Path(run_dir) / "grasp.json"
    if not gj.is_file():
        raise GflabError(f"{gj}: not found (is {run_dir} a folder written by `gflab grasp`?)")
    try:
        doc = json.loads(gj.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise GflabError(f"{gj}: not a gflab grasp.json ({_why(e)})") from None
    if isinstance(doc, dict):
        _check_schema(doc.get("schema", 1), gj)
    return doc, gj


def load_run(run_dir: str | Path) -> SavedRun:
    """Read a run folder written by :func:`write_run`, every field checked (one-line errors naming the file)."""
    run_dir = Path(run_dir)
    doc, gj = read_grasp_json(run_dir)
    candidates = check_grasp_doc(doc, gj)
    if doc.get("chosen") is None:
        raise GflabError(f"{gj}: the run has no planned grasp ('chosen' is null): nothing to replay")
    plan = load_plan(run_dir, limits=True)
    geometry = load_geometry(run_dir)
    sim = load_sim_objects(run_dir)
    return SavedRun(run_dir, doc, plan, geometry, candidates, load_maps(run_dir),
                    sim_objects=None if sim is None else tuple(sim[0]), sim_table_z=0.0 if sim is None else sim[1])


def attempts_from_json(doc: dict[str, Any]) -> tuple[PlanAttempt, ...]:
    """The planner's attempts of a ``grasp.json`` document."""
    return tuple(PlanAttempt.from_json(a) for a in doc.get("attempts", []))
