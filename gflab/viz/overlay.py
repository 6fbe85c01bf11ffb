"""Pictures: grasp rectangles drawn on images, heat maps (OpenCV; RGB in, RGB out).

The colours of grasps are declared once (:data:`GRASP_COLOURS`): ``overlay.png`` here and the recording's camera
panel and 3-D view (:mod:`gflab.record`) read the same table. The words of a run's picture (one label per place,
the legend) are built by plain functions (:func:`place_labels`, :func:`legend_lines`), so they can be tested without
pixels.
"""

from __future__ import annotations

from collections import Counter
from typing import Iterable, Sequence

import numpy as np

from gflab.types import Grasp2D

#: The colours (RGB) of the grasps and marks of a run's pictures: ``overlay.png`` (:func:`draw_grasps`) and the
#: recording's camera panel and 3-D view (:mod:`gflab.record`).
GRASP_COLOURS: dict[str, tuple[int, int, int]] = {
    "executed": (40, 120, 255),  # the grasp the robot executes (where nothing is planned: the best one)
    "candidate": (255, 160, 0),  # the other ranked candidates
    "colliding": (230, 60, 60),  # a candidate whose gripper collides (the notebook's pictures)
    "rejected": (160, 160, 160),  # image grasps that did not become candidates (drawn faint)
    "correct": (0, 200, 0),  # a prediction judged against ground truth: a hit ...
    "wrong": (230, 30, 30),  # ... or a miss
    "truth": (80, 200, 80),  # ground-truth rectangles
    "base": (255, 0, 255),  # the robot base marker
}

#: The colour of each role in words, for a legend without colour (the recording's markdown). Words only: the Rerun
#: viewer's fonts have no emoji, and its headless renderer stops on a glyph it lacks.
COLOUR_WORDS: dict[str, str] = {
    "executed": "blue", "candidate": "orange", "colliding": "red", "rejected": "grey", "correct": "green",
    "wrong": "red", "truth": "green", "base": "magenta",
}

#: Candidates whose centres lie within this many pixels of a better-ranked one share its label.
PLACE_RADIUS_PX = 15.0

_FONT_SCALE = 0.42
_PLATE = (20, 20, 20)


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


def _free_y(y: int, box, taken: Sequence[tuple[int, int, int, int]], img_h: int, th: int, base: int) -> int:
    """The first baseline from ``y`` down (then, where the image ends first, from ``y`` up) whose ``box(y)`` covers
    none of ``taken``; ``y`` itself when there is none."""
    for yy in range(y, img_h - base):
        if not any(_overlap(box(yy), t) for t in taken):
            return yy
    for yy in range(y - 1, th + 1, -1):
        if not any(_overlap(box(yy), t) for t in taken):
            return yy
    return y


def draw_label(img: np.ndarray, g: Grasp2D, label: str, color: tuple[int, int, int],
               taken: list[tuple[int, int, int, int]] | None = None) -> None:
    """Draw ``label`` in place beside grasp ``g``'s rectangle (not over it: right of it, or left where the image ends),
    on a dark plate so any colour reads on any background. ``taken`` (x0, y0, x1, y1 pixel boxes of labels already
    drawn) moves it down until it covers none of them (up, where the image ends first), and receives its own box."""
    import cv2

    k = np.round(g.corners()).astype(np.int32)
    (tw, th), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, _FONT_SCALE, 1)
    x = _beside(int(k[:, 0].min()), int(k[:, 0].max()), tw, img.shape[1], gap=4, margin=3)
    y = int(max(k[:, 1].min() + th, th + 3))

    def box(yy: int) -> tuple[int, int, int, int]:
        return (x - 2, yy - th - 2, x + tw + 2, yy + base)

    if taken is not None:
        y = _free_y(y, box, taken, img.shape[0], th, base)
        taken.append(box(y))
    cv2.rectangle(img, (x - 2, y - th - 2), (x + tw + 2, y + base), _PLATE, -1)
    cv2.putText(img, label, (x, y), cv2.FONT_HERSHEY_SIMPLEX, _FONT_SCALE, color, 1, cv2.LINE_AA)


# --------------------------------------------------------------------------------------------------------------
# the words of a run's picture: one label per place, the legend
# --------------------------------------------------------------------------------------------------------------
def place_groups(centres: Sequence[tuple[float, float]], radius_px: float = PLACE_RADIUS_PX) -> list[list[int]]:
    """Indices of ``centres`` (best first) grouped by place: each joins the group of the first better-ranked centre
    within ``radius_px`` pixels of it, or starts one; groups in the order of their best member."""
    groups: list[list[int]] = []
    for i, c in enumerate(centres):
        for grp in groups:
            lead = centres[grp[0]]
            if float(np.hypot(c[0] - lead[0], c[1] - lead[1])) <= radius_px:
                grp.append(i)
                break
        else:
            groups.append([i])
    return groups


def rank_list(ranks: Iterable[int]) -> str:
    """``"#2,#5"``; three or more consecutive ranks as a span: ``"#1-#3,#7"``."""
    rs = sorted({int(r) for r in ranks})
    parts: list[str] = []
    i = 0
    while i < len(rs):
        j = i
        while j + 1 < len(rs) and rs[j + 1] == rs[j] + 1:
            j += 1
        if j - i >= 2:
            parts.append(f"#{rs[i]}-#{rs[j]}")
        else:
            parts.extend(f"#{r}" for r in rs[i:j + 1])
        i = j + 1
    return ",".join(parts)


def place_labels(grasps: Sequence[Grasp2D], executed: int | None = 0, radius_px: float = PLACE_RADIUS_PX,
                 quality_format: str = "{:.2f}") -> list[tuple[int, str, str]]:
    """One label per place of the ranked ``grasps`` (best first): ``(index of the grasp it is drawn beside, text,
    colour role)``, e.g. ``(1, "#2,#5 0.81", "candidate")``: the ranks that share the place and the best one's
    quality. The group that holds ``executed`` (an index, None: none) has the ``"executed"`` role."""
    out = []
    for grp in place_groups([g.center for g in grasps], radius_px):
        text = f"{rank_list(i + 1 for i in grp)} {quality_format.format(grasps[grp[0]].quality)}"
        out.append((grp[0], text, "executed" if executed is not None and executed in grp else "candidate"))
    return out


#: Short names of rejection and planning reasons, for the legend (first match of a phrase in the reason).
_SHORT_REASONS: tuple[tuple[str, str], ...] = (
    ("wider than the stroke", "wider than stroke"), ("duplicate", "duplicate"), ("colli", "collide"),
    ("not on an object", "off the objects"), ("outside the detected table", "off the table"),
    ("too few object points", "too few points"), ("no antipodal", "no closing line"), ("no table plane", "no table"),
    ("reach", "out of reach"), ("ik", "no IK solution"), ("no valid depth", "no depth"))


def short_reason(reason: str | None) -> str:
    """A rejection's or a planner refusal's reason in a few words (``"object wider than the stroke: ..."`` ->
    ``"wider than stroke"``, ``"gripper collides"`` -> ``"collide"``)."""
    import re

    text = (reason or "unknown").strip()
    low = text.lower()
    for phrase, short in _SHORT_REASONS:
        if re.search(r"\b" + re.escape(phrase), low):
            return short
    return text.split(":")[0][:28]


def counted_reasons(reasons: Iterable[str | None]) -> str:
    """``"4 collide, 2 wider than stroke"`` (most frequent first)."""
    c = Counter(short_reason(r) for r in reasons)
    return ", ".join(f"{n} {why}" for why, n in sorted(c.items(), key=lambda kv: (-kv[1], kv[0])))


def width_words(object_width_m: float, opening_m: float | None = None) -> str:
    """``"object width 32.6 mm, jaw opening 52.6 mm"`` (the widths of a grasp named as the console and the notebook
    name them)."""
    text = f"object width {1000 * float(object_width_m):.1f} mm"
    return text if opening_m is None else f"{text}, jaw opening {1000 * float(opening_m):.1f} mm"


def legend_lines(n_candidates: int, executed: int | None, object_width_m: float | None = None,
                 opening_m: float | None = None, rejected: Sequence[str | None] = (),
                 refused: Sequence[str | None] = (), executed_word: str = "executed") -> list[tuple[str, str]]:
    """The legend of a run's picture: ``(text, colour role)`` lines.

    Args:
        n_candidates: the ranked candidates drawn.
        executed: the index of the executed candidate (None: no plan).
        object_width_m, opening_m: the executed grasp's object width and jaw opening (metres).
        rejected: the reasons of the image grasps that did not become candidates (drawn faint).
        refused: the reasons the planner gave for the candidates it tried before the executed one.
        executed_word: ``"executed"``, or ``"planned"`` for a run without a replay.
    """
    lines: list[tuple[str, str]] = []
    if executed is not None:
        words = f"{executed_word} #{executed + 1}"
        if object_width_m is not None:
            words += ": " + width_words(object_width_m, opening_m)
        lines.append((words, "executed"))
    elif n_candidates:
        lines.append(("no feasible plan: nothing executed", "executed"))
    others = n_candidates - (executed is not None)
    if others > 0:
        text = f"other candidates: {others}"
        if refused:
            text += f" ({len(refused)} refused by the planner: {counted_reasons(refused)})"
        lines.append((text, "candidate"))
    elif not n_candidates:
        lines.append(("no candidate", "candidate"))
    if rejected:
        lines.append((f"rejected: {counted_reasons(rejected)}", "rejected"))
    return lines


def legend_markdown(lines: Sequence[tuple[str, str]], title: str = "Legend") -> str:
    """The legend ``lines`` (:func:`legend_lines`) as markdown: one item per line, its colour in words
    (:data:`COLOUR_WORDS`), e.g. ``- **blue**: executed #1: object width 52.0 mm, jaw opening 72.0 mm``."""
    items = [f"- **{COLOUR_WORDS[role]}**: {text}" for text, role in lines]
    return "\n".join([f"# {title}", "", *items]) + "\n"


def _legend_size(lines: Sequence[tuple[str, str]]) -> tuple[int, int, int]:
    """(width, height, line height) in pixels of the legend box of ``lines``."""
    import cv2

    sizes = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, _FONT_SCALE, 1) for t, _ in lines]
    lh = max(h + b for (_, h), b in sizes) + 4
    return max(w for (w, _), _ in sizes) + 26, lh * len(lines) + 6, lh


def legend_box(img_shape: tuple[int, ...], lines: Sequence[tuple[str, str]],
               avoid: Sequence[tuple[int, int, int, int]] = (), objects: np.ndarray | None = None
               ) -> tuple[int, int, int, int]:
    """The box (x0, y0, x1, y1) of the legend: the image corner where it covers the fewest object pixels
    (``objects``, H×W bool) and grasp boxes (``avoid``), top left first on a tie."""
    h, w = img_shape[:2]
    bw, bh, _ = _legend_size(lines)
    m = 4
    corners = [(m, m), (w - bw - m, m), (m, h - bh - m), (w - bw - m, h - bh - m)]

    def cost(x0: int, y0: int) -> float:
        b = (x0, y0, x0 + bw, y0 + bh)
        hit = sum(_overlap(b, a) for a in avoid) * 1e6
        if objects is not None:
            hit += float(np.count_nonzero(objects[max(y0, 0):max(y0 + bh, 0), max(x0, 0):max(x0 + bw, 0)]))
        return hit

    x0, y0 = min(corners, key=lambda c: cost(*c))
    x0, y0 = max(x0, 0), max(y0, 0)
    return (x0, y0, x0 + bw, y0 + bh)


def draw_legend(img: np.ndarray, lines: Sequence[tuple[str, str]], box: tuple[int, int, int, int]) -> None:
    """Draw the legend ``lines`` (text, colour role of :data:`GRASP_COLOURS`) in ``box`` in place: a dark plate, a
    colour swatch and the text of each line."""
    import cv2

    if not lines:
        return
    x0, y0, x1, y1 = box
    _, _, lh = _legend_size(lines)
    roi = img[y0:y1 + 1, x0:x1 + 1]
    roi[:] = (0.15 * roi + 0.85 * np.asarray(_PLATE, float)).astype(np.uint8)
    cv2.rectangle(img, (x0, y0), (x1, y1), (90, 90, 90), 1)
    for i, (text, role) in enumerate(lines):
        col = GRASP_COLOURS[role]
        yb = y0 + 3 + (i + 1) * lh - 5
        cv2.rectangle(img, (x0 + 6, yb - 9), (x0 + 18, yb), col, -1 if role != "rejected" else 1)
        cv2.putText(img, text, (x0 + 22, yb), cv2.FONT_HERSHEY_SIMPLEX, _FONT_SCALE, col, 1, cv2.LINE_AA)


def draw_grasps(rgb: np.ndarray, pred: list[Grasp2D] | None = None, gt: list[Grasp2D] | None = None,
                correct: bool | None = None, max_gt: int = 30, labels: bool = True,
                rejected: list[Grasp2D] | None = None, executed: int | None = 0,
                legend: Sequence[tuple[str, str]] | None = None, objects: np.ndarray | None = None,
                taken: list[tuple[int, int, int, int]] | None = None) -> np.ndarray:
    """A copy of ``rgb`` with ground truth (thin green; of more than ``max_gt``, an evenly spaced ``max_gt`` of the
    list, so that a scene whose labels are listed object by object shows every object's), rejected detections
    (thin grey, no label) and predictions (ranked, coloured; :data:`GRASP_COLOURS`).

    The executed prediction (index ``executed``, the best by default; None: none) is drawn in blue, or green/red
    when ``correct`` is given, over a white halo; the others in orange. Labels: one per place
    (:func:`place_labels`: candidates within :data:`PLACE_RADIUS_PX` of a better one share its label), none over
    another. ``legend`` (:func:`legend_lines`) goes in the image corner that covers the fewest grasps and object
    pixels (``objects``, H×W bool); ``taken`` receives the boxes of the labels and the legend (so later marks, e.g.
    :func:`draw_robot_base`, can keep off them).
    """
    import cv2

    img = np.ascontiguousarray(rgb.copy())
    scale = max(1, int(round(max(img.shape[:2]) / 400)))
    if rejected:  # faint: they are context, not candidates
        faint = img.copy()
        for g in rejected:
            draw_rectangle(faint, g, GRASP_COLOURS["rejected"], thickness=1)
        img = cv2.addWeighted(faint, 0.55, img, 0.45, 0.0)
    gt = list(gt or [])
    if len(gt) > max_gt:
        keep = np.unique(np.linspace(0, len(gt) - 1, max_gt).round().astype(int)) if max_gt > 0 else []
        gt = [gt[i] for i in keep]
    for g in gt:
        draw_rectangle(img, g, GRASP_COLOURS["truth"], thickness=scale)
    pred = list(pred or [])
    if executed is not None and not 0 <= executed < len(pred):
        executed = None

    def colour(role: str) -> tuple[int, int, int]:
        if role == "executed" and correct is not None:
            return GRASP_COLOURS["correct" if correct else "wrong"]
        return GRASP_COLOURS[role]

    order = [i for i in reversed(range(len(pred))) if i != executed] + ([executed] if executed is not None else [])
    for i in order:  # the executed one drawn last, on top
        if i == executed:  # a white halo under it: it reads on any object (a blue one on a blue bottle)
            draw_rectangle(img, pred[i], (255, 255, 255), thickness=scale + 3)
        draw_rectangle(img, pred[i], colour("executed" if i == executed else "candidate"),
                       thickness=scale + (1 if i == executed else 0))
    boxes: list[tuple[int, int, int, int]] = [] if taken is None else taken
    if legend:
        rects = [tuple(int(v) for v in (*g.corners().min(axis=0), *g.corners().max(axis=0))) for g in pred]
        box = legend_box(img.shape, legend, rects, objects)
        draw_legend(img, legend, box)
        boxes.append(box)
    if labels:  # then the labels, the executed one's first, each moved off the ones before it
        items = place_labels(pred, executed)
        items.sort(key=lambda it: it[2] != "executed")
        for i, text, role in items:
            draw_label(img, pred[i], text, colour(role), boxes)
    return img


def heatmap(m: np.ndarray, vmin: float | None = None, vmax: float | None = None) -> np.ndarray:
    """An H×W map as an H×W×3 uint8 RGB image with the 'turbo' colormap."""
    import cv2

    m = np.asarray(m, np.float32)
    lo = float(np.nanmin(m)) if vmin is None else vmin
    hi = float(np.nanmax(m)) if vmax is None else vmax
    u8 = np.clip((m - lo) / max(hi - lo, 1e-9) * 255, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(u8, cv2.COLORMAP_TURBO)[..., ::-1].copy()


# --------------------------------------------------------------------------------------------------------------
# the robot base
# --------------------------------------------------------------------------------------------------------------
def _covers(mask: np.ndarray | None, pts: np.ndarray) -> bool:
    """Whether any of the pixels ``pts`` (N, 2; x, y; those outside the image ignored) is set in ``mask``."""
    if mask is None or not len(pts):
        return False
    h, w = mask.shape[:2]
    xy = np.round(np.asarray(pts, float)).astype(int)
    ok = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
    return bool(mask[xy[ok, 1], xy[ok, 0]].any())


def _segment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels along the segment a-b (N, 2)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(max(np.abs(b - a).max(), 1))
    return np.linspace(a, b, n + 1)


def _text_box(text: str, org: tuple[int, int], scale: float) -> tuple[int, int, int, int]:
    """The pixel box (x0, y0, x1, y1) of ``text`` drawn at baseline ``org``."""
    import cv2

    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    return (org[0] - 1, org[1] - th - 1, org[0] + tw + 1, org[1] + base + 1)


def _box_pixels(b: tuple[int, int, int, int]) -> np.ndarray:
    """Every second pixel of box ``b`` (N, 2; x, y)."""
    xs, ys = np.arange(b[0], b[2] + 1, 2), np.arange(b[1], b[3] + 1, 2)
    return np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)


def base_marker(shape: tuple[int, ...], T_base_camera: np.ndarray, K, label: str = "robot base",
                objects: np.ndarray | None = None, taken: Sequence[tuple[int, int, int, int]] = ()
                ) -> dict | None:
    """Where :func:`draw_robot_base` draws the base on an image of ``shape``; None when the base is behind the camera.

    A dict: ``kind`` "mark" (the origin ring and the x axis, 10 cm, where the base is seen and neither the mark nor
    its label covers an object pixel of ``objects``, H×W bool, within 2 px) or "edge" (an arrow at the image edge,
    at the free place nearest the base's pixel, pointing at a base out of view, or in at one behind the objects);
    the arrow's ``tail`` and ``head`` pixels; ``text`` and its baseline ``org``. An edge label keeps off ``taken``.
    """
    import cv2

    h, w = shape[:2]
    T_cb = np.linalg.inv(np.asarray(T_base_camera, float))
    o, x = T_cb[:3, 3], T_cb[:3, 3] + 0.10 * T_cb[:3, 0]
    if o[2] <= 0.05 or x[2] <= 0.05:
        return None
    uv = K.project(np.stack([o, x]))
    mask = None
    if objects is not None and np.asarray(objects).any():
        mask = cv2.dilate(np.asarray(objects, np.uint8), np.ones((5, 5), np.uint8)) > 0
    scale = 0.45
    inside = bool(0 <= uv[0, 0] < w and 0 <= uv[0, 1] < h)
    if inside:
        c, tip = np.round(uv[0]).astype(int), np.round(uv[1]).astype(int)
        (tw, _), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        org = (_beside(int(c[0]), int(c[0]), tw, w, gap=9, margin=2), int(np.clip(c[1] + 4, 12, h - 4)))
        a = np.linspace(0, 2 * np.pi, 24)
        ring = c + 7 * np.stack([np.cos(a), np.sin(a)], -1)
        pts = np.vstack([ring, [c], _segment(c, tip), _box_pixels(_text_box(label, org, scale))])
        if not _covers(mask, pts):
            return {"kind": "mark", "tail": (int(c[0]), int(c[1])), "head": (int(tip[0]), int(tip[1])),
                    "text": label, "org": org}
    text = f"{label}: {'behind the objects' if inside else 'out of view'}"
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    m, length = 6, 28
    p = np.asarray(uv[0], float)
    t = np.linspace(0.0, 1.0, 97)
    ys, xs = m + t * (h - 1 - 2 * m), m + t * (w - 1 - 2 * m)
    border = np.vstack([np.stack([np.full_like(ys, m), ys], -1), np.stack([np.full_like(ys, w - 1 - m), ys], -1),
                        np.stack([xs, np.full_like(xs, m)], -1), np.stack([xs, np.full_like(xs, h - 1 - m)], -1)])
    border = border[np.argsort(np.hypot(*(border - p).T), kind="stable")]
    first = None
    for q in border:
        d = p - q
        n = float(np.hypot(*d))
        u = d / n if n > 1e-9 else np.array([0.0, -1.0])
        tail, head = (q, q + u * length) if inside else (q - u * length, q)
        tail, head = (np.clip(v, m, [w - 1 - m, h - 1 - m]) for v in (tail, head))
        right = max(tail[0], head[0]) + 6
        lx = int(right) if right + tw + 2 <= w else int(min(tail[0], head[0]) - tw - 6)
        org = (int(np.clip(lx, 2, max(w - tw - 2, 2))), int(np.clip((tail[1] + head[1]) / 2 + 4, th + 3, h - 4)))
        spec = {"kind": "edge", "tail": (int(round(tail[0])), int(round(tail[1]))),
                "head": (int(round(head[0])), int(round(head[1]))), "text": text, "org": org}
        first = first or spec
        tb = _text_box(text, org, scale)
        if not _covers(mask, np.vstack([_segment(tail, head), _box_pixels(tb)])) and \
                not any(_overlap(tb, b) for b in taken):
            return spec
    return first


def draw_robot_base(img: np.ndarray, T_base_camera: np.ndarray, K, label: str = "robot base",
                    objects: np.ndarray | None = None, taken: list[tuple[int, int, int, int]] | None = None) -> None:
    """Mark the robot base in place on an image of the camera ``K`` (see :func:`base_marker`): its origin and x axis
    (10 cm) where it is seen and the mark covers no object pixel (``objects``, H×W bool), else an arrow at the
    image edge pointing at it; the label goes right of the mark, or left of it where it would leave the image.
    ``taken``: label boxes to keep the label off, and receives its box."""
    import cv2

    spec = base_marker(img.shape, T_base_camera, K, label, objects, taken or ())
    if spec is None:
        return
    col = GRASP_COLOURS["base"]
    if spec["kind"] == "mark":
        cv2.arrowedLine(img, spec["tail"], spec["head"], col, 2, cv2.LINE_AA, tipLength=0.2)
        cv2.circle(img, spec["tail"], 7, col, 2, cv2.LINE_AA)
    else:
        cv2.arrowedLine(img, spec["tail"], spec["head"], col, 2, cv2.LINE_AA, tipLength=0.35)
    outlined_text(img, spec["text"], spec["org"], 0.45, col)
    if taken is not None:
        taken.append(_text_box(spec["text"], spec["org"], 0.45))
