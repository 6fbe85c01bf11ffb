"""Helpers for the inspection notebook (``notebooks/inspect_scene.ipynb``): pictures, widgets, text summaries.

The notebook's cells stay thin: they call :mod:`gflab.pipeline` for the work (``run_detect``, ``plan_candidates``,
``replay``) and this module to show it. Every picture is an
H×W×3 uint8 RGB image drawn with OpenCV and shown as PNG bytes in an :class:`ipywidgets.Image` (no matplotlib).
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

import dataclasses
import os

# before rerun / open3d are imported: the embedded viewer's assets come with the rerun-notebook wheel (never from the
# internet), and Open3D stays quiet about its Jupyter web visualiser; a user's own setting wins
os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "inline")
os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from gflab.sim.judge import ReplayConfig
from gflab.results import DetectResult, GraspRun
from gflab.types import Grasp2D, GraspPlan, GraspPose, PlanAttempt, ReplayResult

if TYPE_CHECKING:  # pragma: no cover
    import ipywidgets

    from gflab.grasp.predictor import PredictionResult

WEIGHTS_ENV = "GFLAB_WEIGHTS"
"""Environment variable that overrides the notebook's weights (a gflab checkpoint path)."""

_PACKAGE_ROOT = Path(__file__).resolve().parents[1]
REPO_ROOT = _PACKAGE_ROOT if (_PACKAGE_ROOT / "pyproject.toml").exists() else Path.cwd()
"""The source checkout gflab runs from (where ``samples/`` lives), else the working directory."""

_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX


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
    from gflab.errors import CheckpointError
    from gflab.weights import default_weights

    env = os.environ.get(WEIGHTS_ENV)
    chosen = weights or env
    if chosen:
        p = resolve_path(chosen)
        if not p.exists():
            src = "weights" if weights else f"${WEIGHTS_ENV}"
            raise CheckpointError(f"{p}: checkpoint not found (set by {src})")
        return p
    try:
        return default_weights()
    except CheckpointError as e:
        raise CheckpointError(f"{e} (or set ${WEIGHTS_ENV} to a checkpoint)") from e


# ---------------------------------------------------------------------------------------------------------------
# images

def png_bytes(rgb: np.ndarray) -> bytes:
    """PNG encoding of an H×W×3 uint8 RGB (or H×W grey) image."""
    import cv2

    img = np.ascontiguousarray(rgb)
    if img.dtype != np.uint8:
        raise ValueError(f"png_bytes needs a uint8 image, got {img.dtype}")
    if img.ndim == 3:
        img = img[..., ::-1]
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV failure
        raise ValueError("OpenCV could not encode the image as PNG")
    return buf.tobytes()


def image_widget(rgb: np.ndarray, width: int | None = None) -> "ipywidgets.Image":
    """An :class:`ipywidgets.Image` showing an RGB image (PNG); ``width`` in screen pixels (default: native)."""
    import ipywidgets as w

    kw = {"width": int(width)} if width else {}
    return w.Image(value=png_bytes(rgb), format="png", **kw)


def put_label(img: np.ndarray, text: str, org: tuple[int, int] = (6, 18), scale: float = 0.5,
              color: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """Draw ``text`` in place on a dark box (so it reads on any background); ``org`` is the text's bottom-left.
    Returns ``img``."""
    import cv2

    (tw, th), base = cv2.getTextSize(text, _FONT, scale, 1)
    x, y = org
    cv2.rectangle(img, (x - 3, y - th - 4), (x + tw + 3, y + base), (30, 30, 30), -1)
    cv2.putText(img, text, org, _FONT, scale, color, 1, cv2.LINE_AA)
    return img


def _fit_height(img: np.ndarray, height: int) -> np.ndarray:
    import cv2

    h, wd = img.shape[:2]
    if h == height:
        return img
    interp = cv2.INTER_NEAREST if h < height // 4 else cv2.INTER_AREA
    return cv2.resize(img, (max(1, round(wd * height / h)), height), interpolation=interp)


def tile(images: Sequence[np.ndarray], labels: Sequence[str] | None = None, height: int = 240,
         gap: int = 4) -> np.ndarray:
    """Images resized to a common ``height`` and put side by side (white gaps), each labelled top-left."""
    tiles = []
    for i, im in enumerate(images):
        t = np.ascontiguousarray(_fit_height(np.asarray(im, np.uint8), height).copy())
        if labels and i < len(labels) and labels[i]:
            put_label(t, labels[i])
        tiles.append(t)
        if i < len(images) - 1:
            tiles.append(np.full((height, gap, 3), 255, np.uint8))
    return np.concatenate(tiles, axis=1)


def depth_image(depth: np.ndarray, vmin: float | None = None, vmax: float | None = None) -> np.ndarray:
    """An H×W depth map (metres, 0/NaN invalid) as turbo-coloured RGB; invalid pixels black.

    The range defaults to the 1st–99th percentile of the valid depths (near = blue, far = red).
    """
    from gflab.viz import heatmap

    d = np.asarray(depth, np.float32)
    valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        return np.zeros((*d.shape, 3), np.uint8)
    lo = float(np.percentile(d[valid], 1)) if vmin is None else vmin
    hi = float(np.percentile(d[valid], 99)) if vmax is None else vmax
    img = heatmap(np.where(valid, d, lo), lo, hi)
    img[~valid] = 0
    return img


def capture_panel(capture: Any, height: int = 300) -> np.ndarray:
    """Colour and depth of a :class:`gflab.types.Capture` side by side (depth range in the label)."""
    d = np.asarray(capture.depth, np.float32)
    valid = np.isfinite(d) & (d > 0)
    rng = (f" {np.percentile(d[valid], 1):.2f}-{np.percentile(d[valid], 99):.2f} m, "
           f"{100 * (1 - valid.mean()):.0f}% holes") if valid.any() else " (no valid depth)"
    return tile([capture.color, depth_image(d)], ["colour", "depth" + rng], height=height)


def scatter_view(points: np.ndarray, colors: np.ndarray | None, axes: tuple[int, int], depth_axis: int,
                 size: int = 320, extent: tuple[np.ndarray, np.ndarray] | None = None, point_px: int = 2,
                 markers: Sequence[tuple[np.ndarray, tuple[int, int, int]]] = (), title: str = "",
                 axis_names: tuple[str, str] = ("x", "y")) -> np.ndarray:
    """Orthographic scatter of a point cloud onto two of its axes, as a ``size``×``size`` RGB image.

    Args:
        points: (N, 3) metres, any frame.
        colors: (N, 3) RGB in [0, 1] (None: grey).
        axes: (horizontal, vertical) point axes; the vertical one points up on screen.
        depth_axis: points with a larger value on this axis are drawn on top (nearer the viewer).
        extent: (lo (3,), hi (3,)) box to fit; default the 1st–99th percentiles of the points.
        point_px: square dot side, pixels.
        markers: (point (3,), RGB) drawn as rings on top (e.g. the chosen grasp).
        title, axis_names: labels drawn into the image, plus a 5 cm scale bar.
    """
    import cv2

    img = np.full((size, size, 3), 245, np.uint8)
    pts = np.asarray(points, float).reshape(-1, 3)
    ok = np.all(np.isfinite(pts), axis=1)
    pts = pts[ok]
    col = (np.full((len(pts), 3), 0.5) if colors is None else np.asarray(colors, float).reshape(-1, 3)[ok])
    if len(pts):
        lo, hi = extent if extent is not None else (np.percentile(pts, 1, axis=0), np.percentile(pts, 99, axis=0))
        a, b = axes
        span = max(float(hi[a] - lo[a]), float(hi[b] - lo[b]), 1e-3) * 1.1
        ca, cb = (lo[a] + hi[a]) / 2, (lo[b] + hi[b]) / 2
        s = (size - 20) / span

        def to_px(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return ((size - 1) / 2 + (p[..., a] - ca) * s), ((size - 1) / 2 - (p[..., b] - cb) * s)

        order = np.argsort(pts[:, depth_axis])
        u, v = to_px(pts[order])
        u, v = np.round(u).astype(int), np.round(v).astype(int)
        rgb = np.clip(col[order] * 255, 0, 255).astype(np.uint8)
        for du in range(point_px):
            for dv in range(point_px):
                uu, vv = u + du, v + dv
                m = (uu >= 0) & (uu < size) & (vv >= 0) & (vv < size)
                img[vv[m], uu[m]] = rgb[m]  # later (nearer) points overwrite earlier ones
        for p, c in markers:
            mu, mv = to_px(np.asarray(p, float))
            cv2.circle(img, (int(round(float(mu))), int(round(float(mv)))), 7, tuple(int(x) for x in c), 2,
                       cv2.LINE_AA)
        bar = int(round(0.05 * s))
        cv2.line(img, (10, size - 12), (10 + bar, size - 12), (0, 0, 0), 2)
        cv2.putText(img, "5 cm", (12 + bar, size - 8), _FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.arrowedLine(img, (size - 50, size - 12), (size - 20, size - 12), (200, 0, 0), 1, tipLength=0.3)
    cv2.arrowedLine(img, (size - 50, size - 12), (size - 50, size - 42), (0, 150, 0), 1, tipLength=0.3)
    cv2.putText(img, axis_names[0], (size - 18, size - 8), _FONT, 0.4, (200, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, axis_names[1], (size - 56, size - 46), _FONT, 0.4, (0, 150, 0), 1, cv2.LINE_AA)
    if title:
        cv2.putText(img, title, (8, 18), _FONT, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def cloud_panel(cloud: Any, T_base_camera: np.ndarray | None = None, pose: GraspPose | None = None,
                size: int = 320) -> np.ndarray:
    """Top view and side view of a :class:`gflab.pointcloud.SceneCloud`, with object points highlighted.

    In the robot base frame when ``T_base_camera`` is known (top: x right, y up looking down −z; side: x right,
    z up looking along +y), else in the camera frame (top: x right, −z up; side: −z right, −y up). The table
    points keep their colours, dimmed; object clusters are tinted; ``pose``'s tcp is ringed in blue.
    """
    from gflab.geometry import transform_points

    pts = np.asarray(cloud.points, float)
    cols = np.asarray(cloud.colors, float).copy() * 0.6 + 0.4 * 0.8
    palette = np.array([[0.9, 0.3, 0.2], [0.2, 0.6, 0.9], [0.3, 0.8, 0.3], [0.9, 0.7, 0.1], [0.7, 0.3, 0.8]])
    for c in cloud.clusters:
        idx = np.asarray(c.indices, int)
        cols[idx] = 0.4 * np.asarray(cloud.colors, float)[idx] + 0.6 * palette[c.id % len(palette)]
    tcp = None if pose is None else (pose.T_base_tcp if T_base_camera is not None else pose.T_camera_tcp)[:3, 3]
    if T_base_camera is not None:
        p = transform_points(np.asarray(T_base_camera, float), pts)
        frame, top_axes, side_axes = "base", ((0, 1), 2, ("x", "y")), ((0, 2), 1, ("x", "z"))
        # side view looks along +y: smaller y is nearer the viewer -> draw larger y first
        p_side = p * np.array([1.0, -1.0, 1.0])
        tcp_side = None if tcp is None else tcp * np.array([1.0, -1.0, 1.0])
        p_top, tcp_top = p, tcp
    else:
        frame = "camera"
        # top: look down the camera's -y (up in the image is -y); map so that screen-up = -z (far = up)
        p_top = np.stack([pts[:, 0], -pts[:, 2], -pts[:, 1]], axis=1)
        p_side = np.stack([-pts[:, 2], -pts[:, 1], -pts[:, 0]], axis=1)
        tcp_top = None if tcp is None else np.array([tcp[0], -tcp[2], -tcp[1]])
        tcp_side = None if tcp is None else np.array([-tcp[2], -tcp[1], -tcp[0]])
        top_axes, side_axes = ((0, 1), 2, ("x", "-z")), ((0, 1), 2, ("-z", "-y"))
    obj = np.zeros(len(pts), bool)
    for c in cloud.clusters:
        obj[np.asarray(c.indices, int)] = True
    views = []
    for q, tq, (ax, dax, names), name in ((p_top, tcp_top, top_axes, "top"), (p_side, tcp_side, side_axes, "side")):
        src = q[obj] if obj.sum() >= 20 else q
        lo, hi = np.percentile(src, 0, axis=0), np.percentile(src, 100, axis=0)
        pad = 0.5 * (hi - lo) + 0.03  # show the objects with some table around them
        markers = [] if tq is None else [(tq, (40, 120, 255))]
        views.append(scatter_view(q, cols, ax, dax, size=size, extent=(lo - pad, hi + pad), markers=markers,
                                  title=f"{name} view ({frame} frame)", axis_names=names))
    return tile(views, height=size)


# ---------------------------------------------------------------------------------------------------------------
# candidates, overlay, heat maps

def candidate_indices(det: DetectResult, threshold: float, top_k: int | None = None) -> list[int]:
    """Indices into ``det.poses`` (ranked best first) whose quality is at least ``threshold``, the first ``top_k``."""
    idx = [i for i, p in enumerate(det.poses) if p.quality >= threshold]
    return idx if top_k is None else idx[: max(int(top_k), 0)]


def overlay_image(det: DetectResult, candidates: Sequence[int], selected: int | None = None,
                  zoom: bool = False, out_width: int = 640) -> np.ndarray:
    """The colour image with the candidate grasps (``det.poses`` indices, drawn with their pipeline rank) and the
    selected one on top in blue (thicker), colliding ones red; the detections rejected in 3-D are drawn faint grey.

    Args:
        zoom: show only the network's crop (``prediction.transform.crop_box``, clipped to the image), resized to
            ``out_width`` pixels wide, so that the rectangles and labels are readable.
    """
    import cv2

    from gflab.viz import draw_label, draw_rectangle

    img = det.capture.color
    H, W = img.shape[:2]
    x0, y0, x1, y1 = 0, 0, W, H
    if zoom:
        bx = det.prediction.transform.crop_box
        x0, y0, x1, y1 = max(bx[0], 0), max(bx[1], 0), min(bx[2], W), min(bx[3], H)
        if x1 - x0 < 8 or y1 - y0 < 8:
            x0, y0, x1, y1 = 0, 0, W, H
    f = float(out_width) / (x1 - x0) if zoom else 1.0
    img = np.ascontiguousarray(img[y0:y1, x0:x1])
    if f != 1.0:
        img = cv2.resize(img, (round((x1 - x0) * f), round((y1 - y0) * f)),
                         interpolation=cv2.INTER_CUBIC if f > 1 else cv2.INTER_AREA)
    img = np.ascontiguousarray(img.copy())

    def view(g: "Grasp2D") -> "Grasp2D":  # original pixels -> this picture's pixels (OpenCV pixel centres)
        return g.scaled(f, (f * (0.5 - x0) - 0.5, f * (0.5 - y0) - 0.5))

    th = max(1, int(round(max(img.shape[:2]) / 400)))
    if det.rejected:  # detections that did not become candidates: faint context, the best 15 only
        faint = img.copy()
        for r in det.rejected[:15]:
            draw_rectangle(faint, view(r.grasp2d), (160, 160, 160), thickness=1)
        img = cv2.addWeighted(faint, 0.5, img, 0.5, 0.0)
    def colour(i: int) -> tuple[int, int, int]:
        if i == selected:
            return (40, 120, 255)
        return (255, 160, 0) if det.collision_free[i] else (230, 60, 60)

    others = [i for i in candidates if i != selected]
    for i in reversed(others):
        draw_rectangle(img, view(det.poses[i].grasp2d), colour(i), thickness=th)
    if selected is not None:  # drawn last, on top
        draw_rectangle(img, view(det.poses[selected].grasp2d), colour(selected), thickness=th + 1)
    taken: list[tuple[int, int, int, int]] = []  # labels: the selected one first, then by rank, none over another
    for i in ([selected] if selected is not None else []) + others:
        draw_label(img, view(det.poses[i].grasp2d), f"#{i + 1} {det.poses[i].quality:.2f}", colour(i), taken)
    return img


def heatmap_panel(prediction: "PredictionResult", threshold: float | None = None, capture: Any = None,
                  selected: GraspPose | None = None, height: int = 224) -> np.ndarray:
    """The network's view and outputs at model resolution: input crop (when ``capture`` is given), quality
    (0–1, the ``threshold`` level outlined in white), angle (−90°…90°) and width (px of the original image).

    ``selected``'s grasp is drawn on every panel (model pixels)."""
    import cv2

    from gflab.viz import draw_rectangle, heatmap

    m, tf = prediction.maps, prediction.transform
    h, w = np.asarray(m["quality"]).shape
    tiles, labels = [], []
    if capture is not None:
        tiles.append(cv2.warpAffine(capture.color, tf.matrix, (w, h), flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT))
        labels.append("model input")
    q = np.asarray(m["quality"], np.float32)
    qimg = heatmap(q, 0.0, 1.0)
    if threshold is not None:
        contours, _ = cv2.findContours((q >= threshold).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(qimg, contours, -1, (255, 255, 255), 1)
    tiles.append(qimg)
    labels.append(f"quality (max {float(np.nanmax(q)):.2f})")
    tiles.append(heatmap(np.asarray(m.get("angle", np.zeros_like(q)), np.float32), -np.pi / 2, np.pi / 2))
    labels.append("angle")
    wpx = np.asarray(m.get("width_px", np.zeros_like(q)), np.float32)
    tiles.append(heatmap(wpx, 0.0, max(float(np.nanmax(wpx)), 1.0)))
    labels.append(f"width (max {float(np.nanmax(wpx)):.0f} px)")
    if selected is not None:
        gm = tf.to_model(selected.grasp2d)
        for t in tiles:
            draw_rectangle(t, gm, (255, 255, 255), thickness=1)
    scale = max(1, round(height / h))
    tiles = [cv2.resize(t, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST) if scale > 1 else t
             for t in tiles]
    return tile(tiles, labels, height=height)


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
    """The 6-DoF pose of candidate ``index`` (into ``det.poses``): its 4×4 (base frame when known) and width."""
    if index is None:
        return "no grasp candidate above the threshold"
    p = det.poses[index]
    g = p.grasp2d
    has_base = det.T_base_camera is not None
    T = p.T_base_tcp if has_base else p.T_camera_tcp
    mat = np.array2string(np.asarray(T), precision=4, suppress_small=True, floatmode="fixed")
    return (f"candidate #{index + 1}: quality {p.quality:.3f}, pixel ({g.center[0]:.1f}, {g.center[1]:.1f}), "
            f"angle {np.degrees(g.angle):.1f}°, width {g.width:.1f} px = {1000 * p.width_m:.1f} mm, "
            f"depth {p.depth_m:.3f} m, gripper {'collision-free' if det.collision_free[index] else 'COLLIDES'}\n"
            f"T_{'base' if has_base else 'camera'}_tcp (z = approach, x = closing direction) =\n{mat}\n"
            f"width_m = {p.width_m:.4f}")


@dataclass(frozen=True)
class PlanOutcome:
    """A plan for one chosen candidate (see :func:`plan_candidate`).

    Attributes:
        plan: the plan, or None when no candidate could be planned (or there was none).
        rank: 1-based rank in ``det.poses`` of the candidate that was planned, or None.
        attempts: every tried candidate (ranks in ``det.poses``).
        order: ``det.poses`` indices in the order they were tried.
        seconds: planning wall time.
        det: the detection the plan is expressed in (a virtual mounting is placed per candidate).
    """

    plan: GraspPlan | None
    rank: int | None
    attempts: tuple[PlanAttempt, ...] = ()
    order: tuple[int, ...] = ()
    seconds: float = 0.0
    det: DetectResult | None = None


def plan_candidate(det: DetectResult, selected: int | None, candidates: Sequence[int] | None = None) -> PlanOutcome:
    """Plan the selected candidate with :func:`gflab.pipeline.plan_candidates`, falling back to the other
    ``candidates`` (``det.poses`` indices, default all, in rank order) when it is infeasible.

    Returns a :class:`PlanOutcome` whose ranks refer to ``det.poses`` (1-based); ``plan`` is None with no
    attempts when ``selected`` is None.
    """
    from gflab.pipeline import plan_candidates

    if selected is None or not det.poses:
        return PlanOutcome(None, None)
    rest = [i for i in (range(len(det.poses)) if candidates is None else candidates) if i != selected]
    order = [int(selected)] + [int(i) for i in rest]
    t0 = time.perf_counter()
    plan, rank, attempts, used = plan_candidates(det.reordered(order))
    dt = time.perf_counter() - t0
    attempts = tuple(dataclasses.replace(a, rank=order[a.rank - 1] + 1) for a in attempts)
    det_used = det if used.T_base_camera is det.T_base_camera else det.rebased(used.T_base_camera)
    return PlanOutcome(plan, None if rank is None else order[rank - 1] + 1, attempts, tuple(order), dt, det_used)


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
    """Replay the planned grasp in SAPIEN (:func:`gflab.pipeline.replay`); None when there is no plan. The result's
    ``extra`` also says where the objects came from (``"object_source"``: ``"scene.json"`` or ``"clusters"``) and
    how long the replay took (``"notebook_wall_s"``)."""
    if outcome.plan is None:
        return None
    from gflab.sim.objects import objects_for_replay
    from gflab.sim.replay import replay_plan

    d = outcome.det if outcome.det is not None else det
    scene = objects_for_replay(d.geometry(), d.capture.path, calibrated=d.mounting == "capture")
    if not scene.objects:
        return None
    t0 = time.perf_counter()
    rep = replay_plan(outcome.plan, scene.objects, config=config, table_z=scene.table_z)
    return dataclasses.replace(rep, extra={**rep.extra, "object_source": scene.source,
                                           "notebook_wall_s": time.perf_counter() - t0})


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
            + (f", {ex['notebook_wall_s']:.2f} s wall" if "notebook_wall_s" in ex else ""))


def height_plot(replay: ReplayResult, plan: GraspPlan | None = None, size: tuple[int, int] = (560, 260),
                min_lift_m: float = ReplayConfig().min_lift_m) -> np.ndarray:
    """Object height gain (blue) and finger gap (orange) vs sim time, cm, as an RGB line plot drawn with OpenCV;
    the success height is dashed green, the plan's phase boundaries are grey verticals."""
    import cv2

    W, H = size
    img = np.full((H, W, 3), 255, np.uint8)
    L, R, T, B = 46, 12, 24, 30
    t = np.asarray(replay.t, float)
    hgt = 100 * np.asarray(replay.object_height, float)
    gap = 100 * np.asarray(replay.finger_gap, float)
    if len(t) < 2:
        return put_label(img, "no replay samples", (L, H // 2), color=(0, 0, 0))
    t0, t1 = float(t[0]), float(t[-1])
    finite = np.concatenate([hgt[np.isfinite(hgt)], gap[np.isfinite(gap)], [0.0, 100 * min_lift_m * 1.2]])
    y0, y1 = min(float(finite.min()), 0.0), float(finite.max()) * 1.05

    def px(tt: np.ndarray, yy: np.ndarray) -> np.ndarray:
        u = L + (np.asarray(tt) - t0) / max(t1 - t0, 1e-9) * (W - L - R)
        v = H - B - (np.asarray(yy) - y0) / max(y1 - y0, 1e-9) * (H - T - B)
        return np.stack([u, v], axis=-1)

    cv2.rectangle(img, (L, T), (W - R, H - B), (0, 0, 0), 1)
    for yt in np.arange(np.ceil(y0 / 2) * 2, y1, 2.0 if y1 - y0 < 20 else 5.0):
        u, v = px(t0, yt).astype(int)
        cv2.line(img, (L - 3, int(v)), (L, int(v)), (0, 0, 0), 1)
        cv2.putText(img, f"{yt:.0f}", (4, int(v) + 4), _FONT, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    for tt in np.arange(np.ceil(t0), t1 + 1e-9, 1.0):
        u, _ = px(tt, y0).astype(int)
        cv2.line(img, (int(u), H - B), (int(u), H - B + 3), (0, 0, 0), 1)
        cv2.putText(img, f"{tt:.0f}", (int(u) - 4, H - B + 14), _FONT, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    if plan is not None:
        for name, (a, _b) in plan.trajectory.phases.items():
            if t0 < a < t1:
                u = int(px(a, y0)[0])
                cv2.line(img, (u, T), (u, H - B), (190, 190, 190), 1)
                cv2.putText(img, name, (u + 2, T + 10), _FONT, 0.33, (120, 120, 120), 1, cv2.LINE_AA)
    ys = int(px(t0, 100 * min_lift_m)[1])
    for u in range(L, W - R, 8):
        cv2.line(img, (u, ys), (min(u + 4, W - R), ys), (0, 160, 0), 1)
    for series, col in ((gap, (255, 150, 0)), (hgt, (30, 90, 230))):
        ok = np.isfinite(series)
        if ok.sum() >= 2:
            cv2.polylines(img, [np.round(px(t[ok], series[ok])).astype(np.int32).reshape(-1, 1, 2)], False, col, 2,
                          cv2.LINE_AA)
    cv2.putText(img, "object height (cm)", (L + 4, 16), _FONT, 0.42, (30, 90, 230), 1, cv2.LINE_AA)
    cv2.putText(img, "finger gap (cm)", (L + 170, 16), _FONT, 0.42, (255, 150, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"success >= {100 * min_lift_m:.0f} cm", (L + 310, 16), _FONT, 0.42, (0, 160, 0), 1,
                cv2.LINE_AA)
    cv2.putText(img, "sim time (s)", (W // 2 - 30, H - 4), _FONT, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def make_run(det: DetectResult, outcome: PlanOutcome, replay: ReplayResult | None) -> GraspRun:
    """A :class:`gflab.results.GraspRun` from the notebook's pieces (timings: detection + plan + replay)."""
    timings = dict(det.timings)
    if outcome.attempts:
        timings["plan"] = outcome.seconds
    if replay is not None and "notebook_wall_s" in (replay.extra or {}):
        timings["replay"] = float(replay.extra["notebook_wall_s"])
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
