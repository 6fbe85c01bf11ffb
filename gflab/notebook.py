"""The inspection notebook's widget and text summaries (``notebooks/inspect_scene.ipynb``).

The notebook's cells stay thin: the work is :mod:`gflab.pipeline`'s (``run_detect``, ``plan_selected``,
``replay_once``), the pictures are :mod:`gflab.viz.panels`' (re-exported here for the notebook), and this module
shows them: text summaries, :class:`Inspector`, the recording. Pictures are shown as PNG bytes in an
:class:`ipywidgets.Image` (no matplotlib).
Widgets are plain ipywidgets objects: they can be created and driven from Python with no live front end (a headless
nbclient run just creates them), and :class:`Inspector` re-draws through ``observe`` callbacks when a slider moves.

Typical use (what the notebook does)::

    det = pipeline.run_detect(scene_dir, weights=resolve_weights(), top_k=8)
    insp = Inspector(det, threshold=0.1, top_k=8); display(insp.widget)
    outcome = plan_candidate(det, insp.selected)            # plans the selected candidate first
    replay = replay_outcome(det, outcome)                   # SAPIEN replay, None when there is no plan
    export_recording(det, outcome, replay, "runs/notebook/scene01.rrd")

Heavy imports (cv2, ipywidgets, torch through the pipeline) happen inside the functions.
"""

from __future__ import annotations

import os

# before rerun / open3d are imported: the embedded viewer's assets come with the rerun-notebook wheel (never from the
# internet), and Open3D stays quiet about its Jupyter web visualiser; a user's own setting wins
os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "inline")
os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gflab import pipeline
from gflab.errors import CheckpointError, GflabError
from gflab.pipeline import plan_selected as plan_candidate
from gflab.results import DetectResult, GraspRun, PlanOutcome
from gflab.sim.judge import ReplayConfig
from gflab.types import GraspPose, ReplayResult
from gflab.viz.panels import (capture_panel, cloud_panel, depth_image, heatmap_panel, height_plot,  # noqa: F401
                              overlay_image, png_bytes, put_label, scatter_view, tile)

if TYPE_CHECKING:  # pragma: no cover
    import ipywidgets

WEIGHTS_ENV = "GFLAB_WEIGHTS"
"""Environment variable that overrides the notebook's weights (a gflab checkpoint path)."""

_PACKAGE_ROOT = Path(__file__).resolve().parents[1]
REPO_ROOT = _PACKAGE_ROOT if (_PACKAGE_ROOT / "pyproject.toml").exists() else Path.cwd()
"""The source checkout gflab runs from (where ``samples/`` lives), else the working directory."""

# ---------------------------------------------------------------------------------------------------------------
# paths

def resolve_path(p: str | Path) -> Path:
    """An input path as given when absolute or existing from the working directory, else relative to
    :data:`REPO_ROOT` (a notebook's working directory is ``notebooks/``, samples live at the repo root)."""
    p = Path(p).expanduser()
    if p.is_absolute() or p.exists():
        return p
    q = REPO_ROOT / p
    return q if q.exists() else p


def output_path(p: str | Path) -> Path:
    """An output path: absolute as given, relative ones under :data:`REPO_ROOT` (so ``runs/`` is the repo's)."""
    p = Path(p).expanduser()
    return p if p.is_absolute() else REPO_ROOT / p


def resolve_weights(weights: str | Path | None = None) -> Path:
    """The checkpoint the notebook uses: ``weights`` when given, else ``$GFLAB_WEIGHTS`` when set, else the shipped
    default (:func:`gflab.weights.default_weights`). Relative paths: see :func:`resolve_path`.

    Raises:
        CheckpointError: the chosen file does not exist (the message names it and the override variable).
    """
    chosen = weights or os.environ.get(WEIGHTS_ENV)
    try:
        return pipeline.resolve_weights(resolve_path(chosen) if chosen else None)
    except GflabError as e:
        hint = f"set by {'weights' if weights else '$' + WEIGHTS_ENV}" if chosen else f"or set ${WEIGHTS_ENV}"
        raise CheckpointError(f"{e} ({hint})") from e


# ---------------------------------------------------------------------------------------------------------------
# images


def image_widget(rgb: np.ndarray, width: int | None = None) -> "ipywidgets.Image":
    """An :class:`ipywidgets.Image` showing an RGB image (PNG); ``width`` in screen pixels (default: native)."""
    import ipywidgets as w

    kw = {"width": int(width)} if width else {}
    return w.Image(value=png_bytes(rgb), format="png", **kw)


# ---------------------------------------------------------------------------------------------------------------
# candidates, overlay, heat maps

def candidate_indices(det: DetectResult, threshold: float, top_k: int | None = None) -> list[int]:
    """Indices into ``det.poses`` (ranked best first) whose quality is at least ``threshold``, the first ``top_k``."""
    idx = [i for i, p in enumerate(det.poses) if p.quality >= threshold]
    return idx if top_k is None else idx[: max(int(top_k), 0)]


# ---------------------------------------------------------------------------------------------------------------
# text

def detection_text(det: DetectResult) -> str:
    """One paragraph about a detection: capture, cloud, weights, decoded and lifted grasps, timings."""
    cap, cl = det.capture, det.cloud
    lines = [f"capture: {cap.path} ({cap.shape[1]}×{cap.shape[0]}, {cap.device or 'unknown device'})",
             f"point cloud: {len(cl.points)} points, table plane {'found' if cl.plane is not None else 'NOT found'}, "
             f"{len(cl.clusters)} object cluster(s)",
             f"weights: {det.weights}",
             f"GraspFormer: {len(det.prediction.grasps)} grasp(s) decoded, {len(det.poses)} lifted to 6-DoF poses "
             f"({sum(det.collision_free)} collision-free); robot mounting: {det.mounting}",
             "timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in det.timings.items())]
    if not det.poses:
        lines.append("no grasp: the detector found no grasp that lifts to a valid 6-DoF pose "
                     "(the cells below still run and say so)")
    return "\n".join(lines)


def pose_text(det: DetectResult, index: int | None) -> str:
    """The 6-DoF pose of candidate ``index`` (into ``det.poses``): its 4×4 (base frame when known), its object width
    (across the closing line) and the jaw opening the planner would command for it (object width + open margin, at
    most the stroke)."""
    from gflab.robot.spec import robot_spec

    if index is None:
        return "no grasp candidate above the threshold"
    p = det.poses[index]
    g = p.grasp2d
    has_base = det.T_base_camera is not None
    T = p.T_base_tcp if has_base else p.T_camera_tcp
    mat = np.array2string(np.asarray(T), precision=4, suppress_small=True, floatmode="fixed")
    opening = robot_spec().gripper.opening(p.width_m)
    return (f"candidate #{index + 1}: quality {p.quality:.3f}, pixel ({g.center[0]:.1f}, {g.center[1]:.1f}), "
            f"angle {np.degrees(g.angle):.1f}°, object width {1000 * p.width_m:.1f} mm ({g.width:.1f} px in the "
            f"image), jaw opening {1000 * opening:.1f} mm, depth {p.depth_m:.3f} m, "
            f"gripper {'collision-free' if det.collision_free[index] else 'COLLIDES'}\n"
            f"T_{'base' if has_base else 'camera'}_tcp (z = approach, x = closing direction) =\n{mat}\n"
            f"object_width_m = {p.width_m:.4f}, opening_m = {opening:.4f}")


def plan_text(outcome: PlanOutcome) -> str:
    """Duration, phases (start/end/length) and the failed attempts of a :class:`PlanOutcome`."""
    fails = [f"#{a.rank}: {a.error or a.reason}" for a in outcome.attempts if not a.ok]
    if outcome.plan is None:
        if not outcome.attempts:
            return "plan: no grasp candidate to plan"
        return "plan: NO feasible plan; every tried candidate failed:\n  " + "\n  ".join(fails)
    plan = outcome.plan
    tr = plan.trajectory
    rows = [f"plan for candidate #{outcome.rank} (planned in {outcome.seconds:.2f} s): duration {tr.duration:.2f} s, "
            f"{len(tr.t)} samples, approach {100 * plan.approach_m:.1f} cm, lift {100 * plan.lift_m:.1f} cm, "
            f"jaw opening {1000 * plan.width_m:.1f} mm",
            f"  {'phase':<10}{'start s':>9}{'end s':>9}{'length s':>10}"]
    for k, (a, b) in tr.phases.items():
        rows.append(f"  {k:<10}{a:9.2f}{b:9.2f}{b - a:10.2f}")
    if fails:
        rows.append("  skipped before it: " + "; ".join(fails))
    return "\n".join(rows)


# ---------------------------------------------------------------------------------------------------------------
# replay and recording


def replay_outcome(det: DetectResult, outcome: PlanOutcome, config: ReplayConfig = ReplayConfig()
                   ) -> ReplayResult | None:
    """The replay of the planned grasp (:func:`gflab.pipeline.replay_once`); None when there is no plan."""
    if outcome.plan is None:
        return None
    return pipeline.replay_once(outcome.det if outcome.det is not None else det, outcome.plan, config)


def replay_text(replay: ReplayResult | None) -> str:
    """One line with the replay's outcome (or why there is none)."""
    if replay is None:
        return "replay: skipped (no plan to replay)"
    ex = replay.extra or {}
    src = ex.get("object_source")
    max_lift = float(ex.get("max_lift_m", replay.lift_height_m))
    return (f"replay: {'SUCCESS' if replay.success else 'FAILED'} ({replay.reason}), lift height "
            f"{100 * replay.lift_height_m:.1f} cm (max {100 * max_lift:.1f} cm), "
            f"target {replay.object_id}" + (f", objects from {src}" if src else "")
            + (f", {ex['replay_wall_s']:.2f} s wall" if "replay_wall_s" in ex else ""))


def make_run(det: DetectResult, outcome: PlanOutcome, replay: ReplayResult | None) -> GraspRun:
    """A :class:`gflab.results.GraspRun` from the notebook's pieces (timings: detection + plan + replay)."""
    timings = dict(det.timings)
    if outcome.attempts:
        timings["plan"] = outcome.seconds
    if replay is not None and "replay_wall_s" in (replay.extra or {}):
        timings["replay"] = float(replay.extra["replay_wall_s"])
    return GraspRun(outcome.det if outcome.det is not None else det, outcome.plan, outcome.rank, replay,
                    outcome.attempts, timings)


def recording_viewer(rrd: str | Path, height: int = 640):
    """A Rerun viewer widget (rerun-notebook) showing the recording ``rrd`` with the blueprint saved in it; its
    assets come from the installed package (``RERUN_NOTEBOOK_ASSET=inline``), not from the internet."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):  # its import prints "Loading inline widget ..." into the cell
        from rerun_notebook import Viewer

    v = Viewer(width="auto", height=int(height))
    v.send_rrd(Path(rrd).read_bytes())
    return v


def export_recording(det: DetectResult, outcome: PlanOutcome, replay: ReplayResult | None, path: str | Path) -> Path:
    """Write the Rerun recording of the notebook's run with :func:`gflab.runs.write_recording` (relative paths
    under :data:`REPO_ROOT`). Returns the ``.rrd`` path."""
    from gflab.runs import write_recording

    return write_recording(make_run(det, outcome, replay), output_path(path))


# ---------------------------------------------------------------------------------------------------------------
# widgets

class Inspector:
    """Sliders for the quality threshold, top-k and the candidate, with the overlay, heat maps, pose and cloud
    views that follow them (``observe`` callbacks), and a button that plans and replays the selected candidate.

    Works with no front end: the widgets are created, and setting ``threshold.value`` / ``candidate.value`` from
    Python re-draws exactly as a user's slider move would.

    Attributes:
        det: the detection being inspected.
        threshold: FloatSlider, minimum grasp quality.
        zoom: Checkbox, show the overlay on the network's crop only (default) or on the whole image.
        top_k: IntSlider, how many of the ranked candidates above the threshold to offer.
        candidate: IntSlider, 1-based position among the offered candidates (disabled when there are none).
        overlay, maps, cloud: Image widgets; pose: HTML (pre) with the 6-DoF pose.
        plan_button: Button; plan_info (HTML) and plan_plot (Image) show its result; ``last`` keeps
            (PlanOutcome, ReplayResult | None) of the last press.
        widget: the whole panel (VBox) to display.
    """

    def __init__(self, det: DetectResult, threshold: float = 0.1, top_k: int = 8, image_width: int = 640) -> None:
        import ipywidgets as w

        self.det = det
        self.requested_top_k = int(top_k)
        n = max(len(det.poses), 1)
        self.threshold = w.FloatSlider(value=float(threshold), min=0.0, max=1.0, step=0.01,
                                       description="quality ≥", continuous_update=False)
        self.top_k = w.IntSlider(value=min(int(top_k), n), min=1, max=n, description="top-k",
                                 continuous_update=False)
        self.candidate = w.IntSlider(value=1, min=1, max=1, description="candidate", continuous_update=False)
        self.zoom = w.Checkbox(value=True, description="zoom to the workspace", indent=False)
        self.status = w.HTML()
        self.overlay = w.Image(format="png", width=image_width)
        self.maps = w.Image(format="png", width=image_width)
        self.cloud = w.Image(format="png", width=image_width)
        self.pose = w.HTML()
        self.plan_button = w.Button(description="plan + replay selected", icon="play",
                                    layout=w.Layout(width="auto"))
        self.plan_info = w.HTML()
        self.plan_plot = w.Image(format="png", width=image_width, layout=w.Layout(display="none"))
        self.viewer = None  # an embedded Rerun viewer (recording_viewer) that a press updates
        self.last: tuple[PlanOutcome, ReplayResult | None] | None = None
        self.threshold.observe(self._on_filter, names="value")
        self.top_k.observe(self._on_filter, names="value")
        self.candidate.observe(self._on_candidate, names="value")
        self.zoom.observe(self._on_candidate, names="value")
        self.plan_button.on_click(self._on_plan_click)
        self._on_filter()
        self.widget = w.VBox([w.HBox([self.threshold, self.top_k, self.candidate, self.zoom]), self.status, self.overlay,
                              self.maps, self.pose, self.cloud,
                              w.HBox([self.plan_button]), self.plan_info, self.plan_plot])

    @property
    def candidates(self) -> list[int]:
        """``det.poses`` indices offered by the sliders (quality ≥ threshold, first top-k)."""
        return candidate_indices(self.det, self.threshold.value, self.top_k.value)

    @property
    def selected(self) -> int | None:
        """The ``det.poses`` index of the selected candidate, or None when none passes the threshold."""
        c = self.candidates
        return c[min(self.candidate.value, len(c)) - 1] if c else None

    @property
    def selected_pose(self) -> GraspPose | None:
        """The selected 6-DoF pose, or None."""
        i = self.selected
        return None if i is None else self.det.poses[i]

    def _on_filter(self, _change: Any = None) -> None:
        c = self.candidates
        self.candidate.max = max(len(c), 1)
        self.candidate.disabled = len(c) <= 1
        self._on_candidate()

    def _on_candidate(self, _change: Any = None) -> None:
        import html

        det, sel, c = self.det, self.selected, self.candidates
        capped = (f"; top-k stops at {len(det.poses)}: only {len(det.poses)} grasps became 6-DoF candidates "
                  f"({len(det.rejected)} rejected, grey)" if self.top_k.max < self.requested_top_k else "")
        self.status.value = (f"<b>{len(c)}</b> of {len(det.poses)} lifted grasps offered "
                             f"(quality ≥ {self.threshold.value:.2f}, top-{self.top_k.value}{capped})"
                             + ("" if c else " — <b>no grasp</b> to inspect")
                             + "<br><i>the cells below use the candidate selected when they run; "
                               "'plan + replay selected' plans the current one here (and updates the embedded "
                               "viewer); the export cell exports the last press when there was one</i>")
        self.overlay.value = png_bytes(overlay_image(det, c, sel, zoom=self.zoom.value))
        self.maps.value = png_bytes(heatmap_panel(det.prediction, self.threshold.value, det.capture,
                                                  self.selected_pose))
        self.cloud.value = png_bytes(cloud_panel(det.cloud, det.T_base_camera, self.selected_pose))
        self.pose.value = f"<pre>{html.escape(pose_text(det, sel))}</pre>"

    def _on_plan_click(self, _button: Any) -> None:
        import html

        from gflab.errors import GflabError

        self.plan_info.value = "<pre>planning and replaying …</pre>"
        try:
            self.plan_and_replay()
        except GflabError as e:  # shown in the panel: a callback has no cell to raise into
            self.plan_info.value = f"<pre>error: {html.escape(str(e))}</pre>"

    def plan_and_replay(self) -> tuple[PlanOutcome, ReplayResult | None]:
        """Plan the selected candidate (falling back to the other offered ones), replay it, show and keep both."""
        import html

        outcome = plan_candidate(self.det, self.selected, self.candidates)
        replay = replay_outcome(self.det, outcome)
        self.plan_info.value = f"<pre>{html.escape(plan_text(outcome))}\n{html.escape(replay_text(replay))}</pre>"
        if replay is not None:
            self.plan_plot.value = png_bytes(height_plot(replay, outcome.plan))
            self.plan_plot.layout.display = ""
        else:  # no picture: hide the image widget rather than show a broken-image icon
            self.plan_plot.layout.display = "none"
        self.last = (outcome, replay)
        if self.viewer is not None and outcome.plan is not None:
            import tempfile

            with tempfile.TemporaryDirectory() as td:
                rrd = export_recording(self.det, outcome, replay, Path(td) / "selected.rrd")
                self.viewer.send_rrd(rrd.read_bytes())
        return outcome, replay
