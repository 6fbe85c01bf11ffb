"""Panels of the inspection notebook and of reports, each an H×W×3 uint8 RGB image drawn with OpenCV (no
matplotlib): the capture, the point cloud from three sides, the candidates over the colour image, the quality map,
the replay's height and jaw-gap plot, and the PNG bytes to show them.

cv2 is imported inside the functions (``import gflab.viz`` stays light).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from gflab.geometry import transform_points
from gflab.results import DetectResult
from gflab.sim.judge import ReplayConfig
from gflab.types import Grasp2D, GraspPlan, GraspPose, ReplayResult
from gflab.viz.overlay import GRASP_COLOURS, draw_label, draw_rectangle, heatmap

if TYPE_CHECKING:  # pragma: no cover
    from gflab.grasp.predictor import PredictionResult

_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX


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
        markers = [] if tq is None else [(tq, GRASP_COLOURS["executed"])]
        views.append(scatter_view(q, cols, ax, dax, size=size, extent=(lo - pad, hi + pad), markers=markers,
                                  title=f"{name} view ({frame} frame)", axis_names=names))
    return tile(views, height=size)


def overlay_image(det: DetectResult, candidates: Sequence[int], selected: int | None = None,
                  zoom: bool = False, out_width: int = 640) -> np.ndarray:
    """The colour image with the candidate grasps (``det.poses`` indices, drawn with their pipeline rank) and the
    selected one on top in blue (thicker), colliding ones red, the others orange; the detections rejected in 3-D
    are drawn faint grey (the colours of :data:`gflab.viz.overlay.GRASP_COLOURS`).

    Args:
        zoom: show only the network's crop (``prediction.transform.crop_box``, clipped to the image), resized to
            ``out_width`` pixels wide, so that the rectangles and labels are readable.
    """
    import cv2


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
            draw_rectangle(faint, view(r.grasp2d), GRASP_COLOURS["rejected"], thickness=1)
        img = cv2.addWeighted(faint, 0.5, img, 0.5, 0.0)
    def colour(i: int) -> tuple[int, int, int]:  # the roles of overlay.png and the recording (GRASP_COLOURS)
        if i == selected:
            return GRASP_COLOURS["executed"]
        return GRASP_COLOURS["candidate" if det.collision_free[i] else "colliding"]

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
