"""Pictures: grasp rectangles drawn on images, heat maps (OpenCV; RGB in, RGB out)."""

from __future__ import annotations

import numpy as np

from gflab.types import Grasp2D


def outlined_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float,
                  color: tuple[int, int, int]) -> None:
    """Draw ``text`` at ``org`` (pixels, baseline left) in ``color`` with a 1-pixel black outline, in place.

    The outline is the same 1-pixel-thick text drawn around the origin: OpenCV advances each character by the
    stroke thickness, so a thick black copy under a thin coloured one drifts apart along the string."""
    import cv2

    x, y = org
    for dx, dy in ((-1, -1), (-1, 1), (1, -1), (1, 1), (0, -1), (0, 1), (-1, 0), (1, 0)):
        cv2.putText(img, text, (x + dx, y + dy), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)


def draw_rectangle(img: np.ndarray, g: Grasp2D, color: tuple[int, int, int], thickness: int = 2) -> None:
    """Draw one grasp rectangle in place on an H×W×3 uint8 RGB image: jaw sides thick, opening sides thin (its label:
    :func:`draw_label`)."""
    import cv2

    k = np.round(g.corners()).astype(np.int32)
    # corners 0-1 and 2-3 run along the opening axis; 1-2 and 3-0 are the jaws (where the fingers are)
    cv2.line(img, tuple(map(int, k[0])), tuple(map(int, k[1])), color, max(thickness - 1, 1), cv2.LINE_AA)
    cv2.line(img, tuple(map(int, k[2])), tuple(map(int, k[3])), color, max(thickness - 1, 1), cv2.LINE_AA)
    cv2.line(img, tuple(map(int, k[1])), tuple(map(int, k[2])), color, thickness + 1, cv2.LINE_AA)
    cv2.line(img, tuple(map(int, k[3])), tuple(map(int, k[0])), color, thickness + 1, cv2.LINE_AA)
    c = tuple(int(round(v)) for v in g.center)
    cv2.circle(img, c, max(thickness, 2), color, -1, cv2.LINE_AA)


def _beside(left: int, right: int, text_w: int, img_w: int, gap: int, margin: int) -> int:
    """The x (pixels) of a text ``text_w`` wide beside something spanning columns ``left``..``right``: ``gap`` right
    of it, or, where that would leave an image ``img_w`` wide (within ``margin``), ``gap`` left of it."""
    x = right + gap
    return x if x + text_w + margin <= img_w else max(left - gap - text_w, margin)


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    """Whether pixel boxes (x0, y0, x1, y1) ``a`` and ``b`` overlap."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def draw_label(img: np.ndarray, g: Grasp2D, label: str, color: tuple[int, int, int],
               taken: list[tuple[int, int, int, int]] | None = None) -> None:
    """Draw ``label`` in place beside grasp ``g``'s rectangle (not over it: right of it, or left where the image ends),
    on a dark plate so any colour reads on any background. ``taken`` (x0, y0, x1, y1 pixel boxes of labels already
    drawn) moves it down until it covers none of them, and receives its own box."""
    import cv2

    k = np.round(g.corners()).astype(np.int32)
    (tw, th), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.42, 1)
    x = _beside(int(k[:, 0].min()), int(k[:, 0].max()), tw, img.shape[1], gap=4, margin=3)
    y = int(max(k[:, 1].min() + th, th + 3))

    def box(yy: int) -> tuple[int, int, int, int]:
        return (x - 2, yy - th - 2, x + tw + 2, yy + base)

    if taken is not None:
        while any(_overlap(box(y), t) for t in taken) and y + base + 1 < img.shape[0]:
            y += 1
        taken.append(box(y))
    cv2.rectangle(img, (x - 2, y - th - 2), (x + tw + 2, y + base), (20, 20, 20), -1)
    cv2.putText(img, label, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.42, color, 1, cv2.LINE_AA)


def draw_grasps(rgb: np.ndarray, pred: list[Grasp2D] | None = None, gt: list[Grasp2D] | None = None,
                correct: bool | None = None, max_gt: int = 30, labels: bool = True,
                rejected: list[Grasp2D] | None = None) -> np.ndarray:
    """A copy of ``rgb`` with ground truth (thin green; of more than ``max_gt``, an evenly spaced ``max_gt`` of the
    list, so that a scene whose labels are listed object by object shows every object's), rejected detections
    (thin grey, no label) and predictions (ranked, coloured).

    The best prediction is drawn in blue, or green/red when ``correct`` is given, over a white halo; others in orange
    with rank labels.
    """
    import cv2

    img = np.ascontiguousarray(rgb.copy())
    scale = max(1, int(round(max(img.shape[:2]) / 400)))
    if rejected:  # faint: they are context, not candidates
        faint = img.copy()
        for g in rejected:
            draw_rectangle(faint, g, (160, 160, 160), thickness=1)
        img = cv2.addWeighted(faint, 0.55, img, 0.45, 0.0)
    gt = list(gt or [])
    if len(gt) > max_gt:
        keep = np.unique(np.linspace(0, len(gt) - 1, max_gt).round().astype(int)) if max_gt > 0 else []
        gt = [gt[i] for i in keep]
    for g in gt:
        draw_rectangle(img, g, (80, 200, 80), thickness=scale)
    pred = list(pred or [])

    def colour(rank: int) -> tuple[int, int, int]:
        if rank == 1:
            return (40, 120, 255) if correct is None else ((0, 200, 0) if correct else (230, 30, 30))
        return (255, 160, 0)

    for i, g in enumerate(reversed(pred)):  # the best drawn last, on top
        rank = len(pred) - i
        if rank == 1:  # a white halo under it: the best grasp reads on any object (a blue one on a blue bottle)
            draw_rectangle(img, g, (255, 255, 255), thickness=scale + 3)
        draw_rectangle(img, g, colour(rank), thickness=scale + (1 if rank == 1 else 0))
    if labels:  # then the labels, best first, each moved off the ones before it
        taken: list[tuple[int, int, int, int]] = []
        for rank, g in enumerate(pred, start=1):
            draw_label(img, g, f"#{rank} {g.quality:.2f}", colour(rank), taken)
    return img


def heatmap(m: np.ndarray, vmin: float | None = None, vmax: float | None = None) -> np.ndarray:
    """An H×W map as an H×W×3 uint8 RGB image with the 'turbo' colormap."""
    import cv2

    m = np.asarray(m, np.float32)
    lo = float(np.nanmin(m)) if vmin is None else vmin
    hi = float(np.nanmax(m)) if vmax is None else vmax
    u8 = np.clip((m - lo) / max(hi - lo, 1e-9) * 255, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(u8, cv2.COLORMAP_TURBO)[..., ::-1].copy()


def draw_robot_base(img: np.ndarray, T_base_camera: np.ndarray, K, label: str = "robot base") -> None:
    """Mark the robot base (its origin and x axis, 10 cm) in place on an image of the camera ``K`` (when in view);
    the label goes right of the mark, or left of it where it would leave the image."""
    import cv2

    T_cb = np.linalg.inv(np.asarray(T_base_camera, float))
    o, x = T_cb[:3, 3], T_cb[:3, 3] + 0.10 * T_cb[:3, 0]
    if o[2] <= 0.05 or x[2] <= 0.05:
        return
    uv = np.round(K.project(np.stack([o, x]))).astype(int)
    h, w = img.shape[:2]
    if not (0 <= uv[0, 0] < w and 0 <= uv[0, 1] < h):
        cv2.putText(img, f"{label}: out of view", (8, h - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 2,
                    cv2.LINE_AA)
        return
    cv2.arrowedLine(img, tuple(uv[0]), tuple(uv[1]), (255, 0, 255), 2, cv2.LINE_AA, tipLength=0.2)
    cv2.circle(img, tuple(uv[0]), 7, (255, 0, 255), 2, cv2.LINE_AA)
    (tw, _), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    tx = _beside(int(uv[0, 0]), int(uv[0, 0]), tw, w, gap=9, margin=2)
    outlined_text(img, label, (tx, int(np.clip(uv[0, 1] + 4, 12, h - 4))), 0.45, (255, 0, 255))
