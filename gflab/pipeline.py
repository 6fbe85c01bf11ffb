"""The recipe: capture → point cloud → grasp detector → 6-DoF poses → robot plan → physics replay → run folder.

:func:`run_grasp` is the whole chain (one banner per stage), :func:`run_detect` its detection half (up to the ranked
6-DoF candidates), :func:`plan_candidates` the planning step, :func:`replay_run` the replay of a saved run folder.
Each stage call is one line into the stage's own module; the CLI and the notebook are thin fronts over these.

Detection uses the predictor's metric ``"tiles"`` crop policy (0.35 m square tiles around the objects at their depth,
batched, merged by quality): objects keep the scale seen in training however far or spread out they are.

``top_k``: the number of 6-DoF candidates kept, reported and tried by the planner, best first (collision-free ones
first). The detector decodes up to ``4 · top_k`` image grasps to find them (some do not lift to a valid pose).

Virtual mounting: a capture without ``T_base_camera`` gets a robot standing on the detected table plane, placed for
each candidate anew (:func:`gflab.robot.mounting.virtual_placements`: when planning fails from the best placement,
other free sides and distances in the reach band are tried before the candidate is dropped); the mounting used is in
``grasp.json`` and drawn in the overlay.
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

from gflab.errors import GflabError, NoFeasiblePlanError, NoGraspError, PlanningError
from gflab.sim.judge import ReplayConfig
from gflab.results import DetectResult, GraspRun, PlanOutcome
from gflab.types import GraspPlan, PlanAttempt, ReplayResult

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np

    from gflab.grasp.detector_process import DetectorProcess
    from gflab.grasp.predictor import PredictionResult
    from gflab.grasp.protocol import Predictor
    from gflab.pointcloud.scene import SceneCloud
    from gflab.types import Capture, Grasp2D
    from gflab.sim.objects import ReplayScene

#: Candidates kept and planned by default.
DEFAULT_TOP_K = 8
#: Image grasps decoded per kept candidate.
DECODE_FACTOR = 4
#: Lowest quality of a decoded image grasp.
QUALITY_THRESHOLD = 0.05
#: Detector grasps each object gets from its own pixels when the global list gives it fewer
#: (:meth:`~gflab.grasp.predictor.GraspPredictor.predict_objects`): in clutter the largest objects take the global
#: peaks.
OBJECT_GRASPS = 2
#: An object's own grasp within this many pixels of one already listed is the same grasp.
SAME_GRASP_PX = 5.0


class Stages:
    """Timing of the stages and a one-line banner per stage (a rich spinner while it runs, when verbose)."""

    def __init__(self, verbose: bool = True) -> None:
        from rich.console import Console

        self.console = Console(stderr=True, highlight=False)
        self.verbose = verbose
        self.timings: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str, text: str) -> Iterator[None]:
        """Time the block as stage ``name``."""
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


def resolve_weights(weights: str | Path | None) -> Path:
    """The checkpoint to load: ``weights``, or the shipped default when None (clear error when missing). The name of
    a parameter-free baseline (``geometric``, ``center_guess``; :mod:`gflab.grasp.baselines`) passes as is."""
    from gflab.grasp.baseline_names import BASELINES, is_baseline_name
    from gflab.weights import default_weights

    if weights is None:
        return default_weights()
    p = Path(weights)
    if is_baseline_name(weights):
        return p
    if not p.is_file():
        raise GflabError(f"{p}: weights file not found (or name a baseline: {', '.join(BASELINES)})")
    return p


#: what the detection half imports besides the detector (gflab's modules and, imported lazily inside them, the heavy
#: libraries): the point cloud, the refinement, the virtual mounting
DETECT_MODULES = ("cv2", "open3d", "scipy.spatial", "gflab.capture", "gflab.pointcloud", "gflab.lift.refine",
                  "gflab.lift.analytic", "gflab.robot.mounting")
#: what planning and writing the run import. Not Rerun (``gflab.record``): imported this early, it left a later
#: Ctrl-C unanswered (the process ran to its end with exit 0 in the safe-outputs test); ``gflab grasp`` has the
#: detector's process import it and write the recording, a predictor in this process imports it when the recording
#: is written.
#: trimesh: the replay's hulls and drawn meshes, the true meshes of a synthetic capture in ``geometry.npz``.
#: TOPP-RA through :mod:`gflab.robot.toppra_loader` (without matplotlib).
PLAN_MODULES = ("pinocchio", "coal", "gflab.robot.toppra_loader", "gflab.robot.planning", "gflab.runs", "trimesh")
#: the replay's modules (SAPIEN)
REPLAY_MODULES = ("sapien", "gflab.sim.trials", "gflab.sim.replay", "gflab.sim.objects")


def prefetch_modules(names: Sequence[str], stop: "Callable[[], bool] | None" = None, first: int = 0) -> list[str]:
    """Import ``names`` in order now: what a command does while its
    :class:`~gflab.grasp.detector_process.DetectorProcess` loads PyTorch and the weights on the other core, so the
    two loads run side by side. Importing is all it does: no file of the user's is read and nothing is computed.
    A Ctrl-C (or SIGTERM, SIGHUP) during an import is raised once the import is over, even when the library
    swallowed it (trimesh's optional imports catch ``BaseException``): :func:`gflab.interrupts.signals_kept`.

    ``stop``: asked after each of the names past the ``first`` ones; once it says True the rest are left for later
    (the detector loaded first: the command goes on and imports them while the detector works). Returns the names
    not imported."""
    import importlib

    from gflab.interrupts import signals_kept

    names = list(names)
    for i, name in enumerate(names):
        if stop is not None and i >= first and stop():
            return names[i:]
        with signals_kept():
            importlib.import_module(name)
    return []


def _while_detecting(names: Sequence[str], warm_renderer: bool) -> None:
    """What ``gflab grasp`` does while its detector process detects: import ``names`` (:func:`prefetch_modules`) and,
    for a rendered replay, start the renderer (:func:`gflab.sim.scene.warm_up_renderer`; no data of the user's)."""
    prefetch_modules(names)
    if warm_renderer:
        from gflab.sim.scene import warm_up_renderer

        warm_up_renderer()


def load_predictor(weights: str | Path | None = None, exported: bool = False):
    """The detector ``gflab grasp`` uses: :class:`~gflab.grasp.predictor.GraspPredictor` from ``weights`` (default:
    the shipped checkpoint; or a baseline's name) with the metric ``"tiles"`` crop policy. Benchmarks load it here so
    they measure exactly what the command does.

    ``exported``: run the checkpoint's cached ONNX export when there is one (:mod:`gflab.grasp.exported`; its
    maps are PyTorch's within 1e-4), without importing PyTorch; otherwise, and for a baseline, PyTorch."""
    from gflab.grasp.baseline_names import is_baseline_name
    from gflab.grasp.predictor import GraspPredictor

    path = resolve_weights(weights)
    if is_baseline_name(path):
        from gflab.grasp.baselines import load_baseline

        return GraspPredictor(*load_baseline(str(path)), policy="tiles")
    if exported:
        from gflab.grasp.exported import load_exported

        found = load_exported(path)
        if found is not None:
            return GraspPredictor(found[0], found[1], policy="tiles")
    return GraspPredictor.from_checkpoint(path, policy="tiles")


def run_detect(scene_dir: str | Path, *, weights: str | Path | None = None, top_k: int = DEFAULT_TOP_K,
               stages: Stages | None = None, predictor: "Predictor | None" = None,
               policy: str | None = None, analytic: bool = True) -> DetectResult:
    """Capture → cloud → detector → at most ``top_k`` lifted, collision-ranked 6-DoF candidates (best first).

    ``analytic``: also the analytic candidates through each object's centre of mass
    (:func:`gflab.lift.analytic.axis_grasps`); off, only the detector's grasps are refined (to measure a detector
    alone).

    With a virtual mounting the detection is based on a robot placed for the first candidate.
    """
    from gflab.capture import load_capture
    from gflab.lift.refine import refine_candidates
    from gflab.pointcloud import build_scene_cloud
    from gflab.robot.mounting import place_virtual_robot

    if top_k < 1:
        raise GflabError(f"--top-k {top_k}: need at least one candidate")
    st = stages or Stages(verbose=False)
    with st.stage("capture", f"loading {scene_dir}"):
        cap = load_capture(scene_dir)
    with st.stage("pointcloud", "RGB-D → cloud, table plane, object clusters"):
        cloud = build_scene_cloud(cap)
    weights_used = "<in-memory>"
    from gflab.grasp.detector_process import DetectorProcess

    refined = None
    with st.stage("detect", "grasp maps → ranked image grasps"):
        if predictor is None:
            weights_used = str(resolve_weights(weights))
            predictor = load_predictor(weights_used)
        predictor.set_capture(cap, cloud, policy=policy)
        if isinstance(predictor, DetectorProcess):  # the child also refines them all, while this process imports
            pred, grasps, extra, refined = predictor.detect_and_refine(cloud, top_k, analytic)
        else:
            pred, grasps = detect_grasps(predictor, cloud, top_k)
    with st.stage("lift", "image grasps → refined 6-DoF candidates, gripper collision check"):
        if refined is None:
            extra, coms = analytic_grasps(cap, cloud, pred, analytic)
            ranked, rejected = refine_candidates(grasps, cap, cloud, analytic=extra, coms=coms)
        else:
            ranked, rejected = refine_candidates(grasps, cap, cloud, analytic=extra, refined=refined)
        ranked = ranked[:top_k]
        det = DetectResult(cap, cloud, pred, tuple(p for p, _ in ranked), tuple(f for _, f in ranked),
                           cap.T_base_camera, "capture" if cap.T_base_camera is not None else "none", weights_used,
                           rejected=tuple(rejected))
        if cap.T_base_camera is not None:
            det = det.rebased(cap.T_base_camera)
        elif det.poses:
            det = replace(det.rebased(place_virtual_robot(cloud, det.poses[0].T_camera_tcp[:3, 3])), mounting="virtual")
    return replace(det, timings=dict(st.timings))


def detect_grasps(predictor: "Predictor", cloud: "SceneCloud", top_k: int = DEFAULT_TOP_K
                  ) -> tuple["PredictionResult", list["Grasp2D"]]:
    """The detector's image grasps on the capture last set (``predictor.set_capture``): its global list of
    ``DECODE_FACTOR * top_k`` and, when it can, each object's own (:func:`with_object_grasps`). Returns (the
    prediction, the grasps in order)."""
    pred = predictor.predict(top_k=DECODE_FACTOR * top_k, threshold=QUALITY_THRESHOLD)
    grasps = list(pred.grasps)
    if OBJECT_GRASPS > 0 and hasattr(predictor, "predict_objects") and cloud.clusters:
        grasps = with_object_grasps(grasps, predictor.predict_objects(cloud.labels, OBJECT_GRASPS, QUALITY_THRESHOLD),
                                    cloud.labels)
    return pred, grasps


def analytic_grasps(capture: "Capture", cloud: "SceneCloud", pred: "PredictionResult", analytic: bool = True
                    ) -> tuple[list["Grasp2D"], list[np.ndarray]]:
    """(the analytic image grasps through each object's centre of mass, :func:`gflab.lift.analytic.axis_grasps`,
    ranked by the detector's quality map; none when ``analytic`` is off, the objects' centres of mass
    :func:`gflab.lift.robustness.cluster_com_feet`)."""
    from gflab.lift.analytic import axis_grasps
    from gflab.lift.robustness import cluster_com_feet

    quality = pred.maps_original(("quality",))["quality"] if "quality" in (pred.maps or {}) else None
    coms = cluster_com_feet(cloud)  # once per capture: the analytic candidates and the refinement share them
    return (axis_grasps(capture, cloud, quality, coms=coms) if analytic else []), coms


def detect_and_refine(predictor: "Predictor", capture: "Capture", cloud: "SceneCloud", top_k: int = DEFAULT_TOP_K,
                      analytic: bool = True) -> tuple["PredictionResult", list["Grasp2D"], list["Grasp2D"], list]:
    """:func:`detect_grasps`, :func:`analytic_grasps` and :func:`gflab.lift.refine.refine_all` of them all (the
    detector's first, in order), as :func:`gflab.lift.refine.refine_candidates` would: what ``gflab grasp``'s
    detector process does in one request (:meth:`~gflab.grasp.detector_process.DetectorProcess.detect_and_refine`)
    while the command imports its later stages. Returns (prediction, detector grasps, analytic grasps, refined)."""
    from gflab.lift.refine import refine_items

    pred, grasps = detect_grasps(predictor, cloud, top_k)
    extra, coms = analytic_grasps(capture, cloud, pred, analytic)
    return pred, grasps, extra, refine_items(grasps, extra, capture, cloud, coms)


def with_object_grasps(grasps: Sequence["Grasp2D"], object_grasps: Sequence["Grasp2D"], labels: np.ndarray,
                       per_object: int = OBJECT_GRASPS, same_px: float = SAME_GRASP_PX) -> list["Grasp2D"]:
    """The detector's global list ``grasps`` (kept first, in order), then from ``object_grasps`` (each object's own,
    :meth:`~gflab.grasp.predictor.GraspPredictor.predict_objects`) those that bring an object up to ``per_object``
    grasps and are not within ``same_px`` pixels of one already listed. ``labels``: H×W object id per pixel (-1
    none); a grasp belongs to the object under its centre."""
    H, W = labels.shape

    def object_of(g: "Grasp2D") -> int:
        u, v = int(round(g.center[0])), int(round(g.center[1]))
        return int(labels[v, u]) if 0 <= u < W and 0 <= v < H else -1

    from collections import Counter

    out = list(grasps)
    count = Counter(object_of(g) for g in out)
    for g in object_grasps:
        i = object_of(g)
        if i < 0 or count[i] >= per_object:
            continue
        if any(math.hypot(g.center[0] - k.center[0], g.center[1] - k.center[1]) <= same_px for k in out):
            continue
        out.append(g)
        count[i] += 1
    return out


def mountings_for(det: DetectResult, index: int) -> list[DetectResult]:
    """The detections based on the robot placements to try for candidate ``index``: the calibrated one as it is,
    or with a virtual mounting the robot placed for that candidate — the best placement first, then others
    (:func:`gflab.robot.mounting.virtual_placements`)."""
    from gflab.robot.mounting import virtual_placements

    if det.mounting != "virtual":
        return [det]
    return [det.rebased(T) for T in virtual_placements(det.cloud, det.poses[index].T_camera_tcp[:3, 3])]


def plan_candidates(det: DetectResult, replay_config: ReplayConfig = ReplayConfig()
                    ) -> tuple[GraspPlan | None, int | None, tuple[PlanAttempt, ...], DetectResult]:
    """Plan the candidates in rank order until one is feasible.

    Returns (plan, its 1-based rank, every attempt, the detection the plan is expressed in — with a virtual mounting
    its ``T_base_camera`` is the placement used). The plan lifts at least the judge's success height.
    """
    from gflab.robot.collision import PlanningScene
    from gflab.robot.planning import PlannerSettings, plan_grasp

    settings = replace(PlannerSettings(), min_lift_m=replay_config.min_lift_m)
    attempts: list[PlanAttempt] = []
    for i in range(len(det.poses)):
        if not det.collision_free[i]:  # never execute a grasp the gripper check flags
            attempts.append(PlanAttempt(i + 1, False, "gripper collides",
                                        "the gripper check finds scene points inside the open gripper"))
            continue
        errors: list[PlanningError] = []
        for d in mountings_for(det, i):
            pose = d.poses[i]
            try:
                plan = plan_grasp(pose, PlanningScene.from_geometry(d.geometry(), pose.T_base_tcp[:3, 3]),
                                  settings=settings)
            except PlanningError as e:
                errors.append(e)
                continue
            attempts.append(PlanAttempt(i + 1, True))
            return plan, i + 1, tuple(attempts), d
        e = errors[0]
        more = f" (and from {len(errors) - 1} other robot placement(s))" if len(errors) > 1 else ""
        attempts.append(PlanAttempt(i + 1, False, e.reason, f"{e}{more}"))
    return None, None, tuple(attempts), det


def replay(det: DetectResult, plan: GraspPlan, *, config: ReplayConfig = ReplayConfig(), seed: int = 0,
           render: bool = False) -> ReplayResult:
    """Replay ``plan`` in the physics simulator with the objects of the detection's scene (one exact replay)."""
    return replay_trials(det, plan, 1, seed, config=config, render=render)[0]


def plan_selected(det: DetectResult, selected: int | None, candidates: Sequence[int] | None = None) -> PlanOutcome:
    """Plan the selected candidate with :func:`plan_candidates`, falling back to the other
    ``candidates`` (``det.poses`` indices, default all, in rank order) when it is infeasible.

    Returns a :class:`PlanOutcome` whose ranks refer to ``det.poses`` (1-based); ``plan`` is None with no
    attempts when ``selected`` is None.
    """
    if selected is None or not det.poses:
        return PlanOutcome(None, None)
    rest = [i for i in (range(len(det.poses)) if candidates is None else candidates) if i != selected]
    order = [int(selected)] + [int(i) for i in rest]
    t0 = time.perf_counter()
    plan, rank, attempts, used = plan_candidates(det.reordered(order))
    dt = time.perf_counter() - t0
    attempts = tuple(replace(a, rank=order[a.rank - 1] + 1) for a in attempts)
    det_used = det if used.T_base_camera is det.T_base_camera else det.rebased(used.T_base_camera)
    return PlanOutcome(plan, None if rank is None else order[rank - 1] + 1, attempts, tuple(order), dt, det_used)

def _replay_scene(det: DetectResult) -> "ReplayScene":
    """The objects a replay of ``det`` simulates (:func:`gflab.sim.objects.objects_for_replay`)."""
    from gflab.sim.objects import objects_for_replay

    return objects_for_replay(det.geometry(), det.capture.path, calibrated=det.mounting == "capture")


def replay_once(det: DetectResult, plan: GraspPlan, config: ReplayConfig = ReplayConfig()) -> ReplayResult | None:
    """The deterministic replay of ``plan`` in the scene of ``det`` (synthetic ground truth or the rebuilt
    objects); None when the scene has no object. ``extra`` also says where the objects came from
    (``"object_source"``: ``"scene.json"`` or ``"clusters"``) and how long the replay took (``"replay_wall_s"``)."""
    from gflab.sim.replay import replay_plan

    scene = _replay_scene(det)
    if not scene.objects:
        return None
    t0 = time.perf_counter()
    rep = replay_plan(plan, scene.objects, config=config, table_z=scene.table_z)
    return replace(rep, extra={**rep.extra, "object_source": scene.source, "replay_wall_s": time.perf_counter() - t0})


def replay_trials(det: DetectResult, plan: GraspPlan, n: int, seed: int = 0, *,
                  config: ReplayConfig = ReplayConfig(), render: bool = False) -> list[ReplayResult]:
    """The deterministic replay and ``n - 1`` perturbed ones (:mod:`gflab.sim.trials`; ``seed`` picks them)."""
    from gflab.sim.trials import perturbed_trials

    scene = _replay_scene(det)
    if not scene.objects:
        raise NoGraspError(f"{det.capture.path}: no object in the scene to replay the grasp with")
    return perturbed_trials(plan, scene.objects, n, seed, config=config, render=render, table_z=scene.table_z)


def run_grasp(scene_dir: str | Path, *, out: str | Path | None = None, weights: str | Path | None = None,
              top_k: int = DEFAULT_TOP_K, sim: bool = True, verbose: bool = True,
              predictor: "Predictor | None" = None, render: bool = True,
              replay_config: ReplayConfig = ReplayConfig(), trials: int = 1, seed: int = 0,
              stills: bool = False, overwrite: bool = False, verify: int = 0, verify_trials: int = 3,
              analytic: bool = True) -> GraspRun:
    """The whole chain; writes the run folder ``out`` (default ``runs/<scene>-<timestamp>``, see :mod:`gflab.runs`).

    ``trials`` > 1 replays the chosen grasp that many times, perturbed from the second on (``seed`` picks the
    perturbations, :mod:`gflab.sim.trials`); the recorded replay is the first, the success rate is in ``grasp.json``.
    ``stills``: also PNG pictures of the 3-D view at the pre-grasp, closed and lifted moments (:mod:`gflab.stills`).
    ``verify`` > 0 replays the best ``verify`` candidates that plan, ``verify_trials`` perturbed trials each, in the
    scene rebuilt from the capture, and executes the one with the most successes (:mod:`gflab.verify`); the run's
    ``verification`` says what was tried. ``analytic``: as :func:`run_detect`.

    Before any compute the output folder is checked and locked (:func:`gflab.fileio.claim_output_dir`: a non-empty
    folder only with ``overwrite``, never a capture folder) and the weights file is checked; without ``predictor``
    the detector loads in a worker process while the point cloud is built
    (:class:`~gflab.grasp.detector_process.DetectorProcess`), and a checkpoint it cannot load is raised when
    detection starts. The run is written into a temporary sibling folder (stills included) that replaces ``out`` as
    a whole at the end.

    Raises:
        GflabError: an unusable ``out`` (a file, under a file, a dangling link, read-only, non-empty without
            ``overwrite``, a capture folder, or being written by another run), or bad weights.
        NoGraspError: no candidate lifted to a 6-DoF pose.
        NoFeasiblePlanError: every candidate failed planning (its ``attempts`` say why).
    """
    from gflab.fileio import claim_output_dir

    st = Stages(verbose=verbose)
    scene_dir = Path(scene_dir)
    out_dir = Path(out) if out is not None else Path("runs") / f"{scene_dir.name}-{datetime.now():%Y%m%d-%H%M%S}"
    with claim_output_dir(out_dir, overwrite=overwrite):
        weights_used, worker = None, None
        if predictor is None:  # the weights file is checked before the point cloud is built
            from gflab.grasp.detector_process import DetectorProcess

            weights_used = str(resolve_weights(weights))
            predictor = worker = DetectorProcess(weights_used)
        try:
            if worker is not None:  # while the child loads the detector, this process loads the later stages'
                later = prefetch_modules(DETECT_MODULES + PLAN_MODULES + (REPLAY_MODULES if sim else ()),
                                         stop=worker.poll_loaded, first=len(DETECT_MODULES))
                worker.wait_loaded()  # a bad checkpoint stops here, before any compute
                # while the child detects: what its loading left unimported, and the replay's renderer started
                worker.meanwhile(lambda: _while_detecting(later, warm_renderer=sim and render))
            det = run_detect(scene_dir, weights=weights, top_k=top_k, stages=st, predictor=predictor,
                             analytic=analytic)
            if worker is not None:  # idle from now on: it writes the recording at the end (write_run_files)
                worker.prepare_recording()
            return _plan_replay_record(det, scene_dir, out_dir, st, worker, weights_used, overwrite=overwrite,
                                       verbose=verbose, sim=sim, trials=trials, seed=seed, render=render,
                                       verify=verify, verify_trials=verify_trials, replay_config=replay_config,
                                       stills=stills)
        finally:
            if worker is not None:
                worker.close()


def _plan_replay_record(det: DetectResult, scene_dir: Path, out_dir: Path, st: Stages,
                        worker: "DetectorProcess | None", weights_used: str | None, *, overwrite: bool,
                        verbose: bool, sim: bool, trials: int, seed: int, render: bool, verify: int,
                        verify_trials: int, replay_config: ReplayConfig, stills: bool) -> GraspRun:
    """The rest of :func:`run_grasp` after the detection: plan (or verify), replay, write the run folder."""
    from gflab.fileio import atomic_dir
    from gflab.runs import write_run_files

    if weights_used is not None:
        det = replace(det, weights=weights_used)
    if verbose:
        from gflab.capture import capture_notes

        for note in capture_notes(det.capture):  # also in grasp.json's "notes"
            st.console.print(f"[yellow]note[/] {note}")
    if not det.poses:
        if not det.cloud.clusters:
            raise NoGraspError(f"{scene_dir}: no object to grasp: no object stands on the detected table")
        from gflab.viz.overlay import counted_reasons

        why = counted_reasons(r.reason for r in det.rejected) if det.rejected else "no detection"
        raise NoGraspError(f"{scene_dir}: no feasible grasp: none of the {len(det.rejected)} detected grasps is "
                           f"on an object that fits the gripper ({why})")
    verification = None
    if verify > 0:
        from gflab.verify import verify_candidates

        with st.stage("verify", f"the best {verify} candidates, {verify_trials} perturbed replays each, in the "
                                f"scene rebuilt from the capture"):
            verification = verify_candidates(det, verify, verify_trials, seed, replay_config)
        plan, rank, attempts, det = (verification.plan, verification.chosen_rank, verification.attempts,
                                     verification.det)
    else:
        with st.stage("plan", "robot: pre-grasp, approach, close, lift (Pinocchio IK, TOPP-RA)"):
            plan, rank, attempts, det = plan_candidates(det, replay_config)
    if plan is None:
        tried = _objects_tried(det, attempts)
        if all(a.reason == "gripper collides" for a in attempts):
            raise NoFeasiblePlanError(f"{scene_dir}: no feasible grasp: the gripper collides with the scene at "
                                      f"every one of the {len(attempts)} candidates ({tried})", attempts)
        why = "; ".join(f"#{a.rank}{_on(det, a.rank)}: {a.reason}" for a in attempts)
        raise NoFeasiblePlanError(f"{scene_dir}: no feasible grasp: every candidate failed planning ({why}; "
                                  f"{tried})", attempts)
    result, outcomes = None, ()
    if sim:
        what = "SAPIEN physics replay of the plan" + (f" ({trials} trials, perturbed)" if trials > 1 else "")
        with st.stage("replay", what):
            results = replay_trials(det, plan, trials, seed, config=replay_config, render=render)
        result, outcomes = results[0], tuple(bool(r.success) for r in results)
    run = GraspRun(det, plan, rank, result, attempts, st.timings, trial_successes=outcomes, trial_seed=seed,
                   verification=verification)
    with atomic_dir(out_dir, overwrite=overwrite) as tmp:
        with st.stage("record", f"writing {out_dir}"):
            write_run_files(run, tmp, shown=out_dir, recorder=worker)
        if stills:
            from gflab.stills import write_stills

            with st.stage("stills", "pictures of the 3-D view (Rerun's headless viewer)"):
                write_stills(tmp / "run.rrd", tmp, plan.trajectory.phases)
    return replace(run, out_dir=str(out_dir))


def _on(det: DetectResult, rank: int) -> str:
    """`` on cluster_<id>`` for the candidate of 1-based ``rank`` (empty when its object is unknown)."""
    oid = det.poses[rank - 1].object_id if 0 < rank <= len(det.poses) else -1
    return f" on cluster_{oid}" if oid >= 0 else ""


def _objects_tried(det: DetectResult, attempts: Sequence[PlanAttempt]) -> str:
    """Which objects the failed candidates were on, and which objects had none: for the no-feasible-grasp error."""
    on = sorted({det.poses[a.rank - 1].object_id for a in attempts if 0 < a.rank <= len(det.poses)} - {-1})
    without = [c.id for c in det.cloud.clusters if c.id not in on]
    text = "objects tried: " + (", ".join(f"cluster_{i}" for i in on) or "none known")
    if without:
        text += "; objects without a candidate: " + ", ".join(f"cluster_{i}" for i in without)
    return text


def replay_run(run_dir: str | Path, *, config: ReplayConfig = ReplayConfig(), verbose: bool = True,
               stills: bool = False) -> ReplayResult:
    """Replay the plan saved in a run folder with the scene it saved (no weights, no detection); rewrites the
    run's ``run.rrd`` and the ``sim`` block of its ``grasp.json`` (holding the folder's writer lock).

    The objects come from the folder alone: the true objects stored in ``geometry.npz`` (schema 2, synthetic scenes
    with a calibrated base) or the saved object clusters; only a schema-1 run re-reads ``scene.json`` from its capture
    folder. The capture's images go into the recording when the capture folder is still there.

    Raises:
        GflabError: a missing or malformed run file (every field is checked, :func:`gflab.runs.load_run`), a plan
            outside the robot's joint limits, or another process writing the folder.
    """
    from gflab.capture import load_capture
    from gflab.console import replay_line
    from gflab.errors import CaptureError
    from gflab.fileio import atomic_write_json, lock_dir
    from gflab.record import record_run
    from gflab.runs import load_run, replay_json
    from gflab.sim.objects import ReplayScene, objects_for_replay
    from gflab.sim.replay import replay_plan

    st = Stages(verbose=verbose)
    run_dir = Path(run_dir)
    if not (run_dir / "grasp.json").is_file():
        load_run(run_dir)  # the one-line "not found" error, before anything is locked or created
    with lock_dir(run_dir):
        with st.stage("load", f"reading {run_dir}"):
            saved = load_run(run_dir)
        scene = saved.doc.get("scene")
        calibrated = saved.doc.get("mounting") == "capture"
        with st.stage("replay", "SAPIEN physics replay of the saved plan"):
            if saved.sim_objects is not None:
                sim_scene = ReplayScene(list(saved.sim_objects), "geometry.npz", saved.sim_table_z)
            else:  # schema 1 reads scene.json through the stored path, as it did
                sim_scene = objects_for_replay(saved.geometry, scene if saved.schema < 2 else None,
                                               calibrated=calibrated)
            if not sim_scene.objects:
                raise NoGraspError(f"{run_dir}: the saved scene has no object to replay the grasp with")
            result = replay_plan(saved.plan, sim_scene.objects, config=config, table_z=sim_scene.table_z)
        with st.stage("record", f"rewriting {run_dir / 'run.rrd'}"):
            try:
                capture = load_capture(scene) if scene else None
            except CaptureError:
                capture = None  # the capture folder moved: the recording goes without the camera images
            sim_doc = replay_json(result)
            old_sim = saved.doc.get("sim") or {}
            sim_doc.update({k: old_sim[k] for k in ("verified", "judged_in") if k in old_sim})  # the same scene
            doc = dict(saved.doc, sim=sim_doc)
            record_run(run_dir / "run.rrd", name=Path(str(scene)).name, geometry=saved.geometry, capture=capture,
                       T_base_camera=saved.T_base_camera, candidates=saved.candidates, maps=saved.maps,
                       plan=saved.plan, chosen=saved.chosen, replay=result,
                       summary={"scene": scene, "mounting": doc.get("mounting"), "sim": replay_line(result)},
                       sim_objects=sim_scene.objects)
            atomic_write_json(run_dir / "grasp.json", doc)
        if stills:
            from gflab.stills import write_stills

            with st.stage("stills", "pictures of the 3-D view (Rerun's headless viewer)"):
                write_stills(run_dir / "run.rrd", run_dir, saved.plan.trajectory.phases)
    return result
