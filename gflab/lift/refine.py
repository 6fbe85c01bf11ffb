"""Grasp candidates chosen and checked in 3-D: every image grasp re-centred on its object's cross-section in the
point cloud, sized by the measured extent, checked against the gripper's boxes, or rejected with a reason.

For an image grasp lifted by :func:`gflab.lift.candidates.try_lift_grasp` (top-down approach ``-n``, n = table normal):

1. **On an object over the table**: the grasp centre must fall on an object cluster (the label image of the
   :class:`~gflab.pointcloud.scene.SceneCloud`) whose foot lies inside the table's inlier hull — else rejected
   ("not on an object above the table", "outside the table region").
2. **Search window**: closing lines through the window ``±search_m`` across the closing axis and ``±search_deg``
   around the detected angle (``step_m``, ``step_deg``). For each line the object's points in the pad's slab (the
   pad width across the line) give the two outermost contacts: their distance is the **width**, their midpoint the
   **centre** along the line (so the grasp is re-centred on the cross-section), the 95th percentile of their heights
   the local **top**. Lines with fewer than ``min_points`` object points, or whose object points span less than half
   the pad's width across the line (no contact patch), miss the object.
3. **Antipodal**: the object's outline across the pad (its outermost points on the closing line and half a pad width
   to either side) gives the in-plane slope of each contact surface; both contact normals must lie within
   ``max_contact_angle_deg`` of the closing line (the friction cone, widened for the cloud's 5 mm voxels) — this is
   what rejects a short chord near the edge of a plate, a can or a cup rim, and centres a cylinder's grasp.
4. **Fit**: ``width ≤ stroke − 2·min_clearance_m`` (the declared stroke of :mod:`gflab.robot.spec`) — if no line in
   the window fits, the candidate is rejected ("wider than the stroke").
5. **Depth**: the tcp (the pads' middle) goes ``min(top / 2, pad / 2)`` below the top, but the pad tips stay
   ``table_clearance_m`` above the table (as :mod:`gflab.lift.candidates`).
6. **Free fingers**: the gripper's boxes (:class:`~gflab.lift.gripper_model.GripperModel`, opened as the planner
   opens: ``width + open_margin``) must hold at most ``max_points`` cloud points, each point standing for the column
   below it down to the table — the same check as
   :func:`~gflab.lift.gripper_model.check_collision`, which gives the final flag.
7. **Choice**: two lines per image grasp, each the fitting line of least
   ``0.1·width + 0.5·|b − b₀| + 0.002·|Δyaw| + 0.02·slope`` (metres, rad; ``b`` the line's offset across the
   closing axis; collision-free lines first), with contact
   faces square to the closing line (a narrow part is not preferred for being narrow: a thin arm of a cross is a
   worse grasp than its middle). For the **first**, ``b₀`` is the object's estimated centre of mass across the line
   (:func:`gflab.lift.robustness.object_com_foot`; the offsets searched include it and one step to either side,
   beyond the window: the lift pulls through the centre of mass, and an object held at an end turns about the pads);
   for the **second**, the detected line (``b₀ = 0``). The second is kept when it is another line: the planner
   tries it when the first collides.
8. **Robustness**: each line gets its :class:`~gflab.types.Robustness` (perturbation share, distance to the centre
   of mass, the object's extent across the line, stroke margin, rank score; :mod:`gflab.lift.robustness`).

Duplicates (tcp within ``dedupe_m`` and closing axes within ``dedupe_deg``) are dropped after the first. The
candidates are ranked collision-free first, then by rank score, spread over places and objects
(:func:`refine_candidates`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from gflab.geometry import make_T, rotate_about
from gflab.lift.robustness import (QUALITY_WEIGHT, cluster_com_feet, contact_slope, heights_and_feet,
                                   object_com_foot, pads_factor, perturbation_share, rank_score)
from gflab.types import Capture, Grasp2D, GraspPose, RejectedGrasp, Robustness

if TYPE_CHECKING:  # pragma: no cover
    from gflab.lift.gripper_model import GripperModel
    from gflab.pointcloud.scene import SceneCloud


@dataclass(frozen=True)
class RefineSettings:
    """Numbers of the 3-D refinement (metres, degrees); see the module docstring."""

    search_m: float = 0.02
    step_m: float = 0.005
    search_deg: float = 20.0
    step_deg: float = 5.0
    min_points: int = 5
    max_contact_angle_deg: float = 35.0
    min_object_height: float = 0.005
    min_clearance_m: float = 0.002
    table_clearance_m: float = 0.005
    min_tcp_height_m: float = 0.01
    max_points: int = 3
    neighbourhood_m: float = 0.10
    dedupe_m: float = 0.01
    dedupe_deg: float = 10.0


def _image_grasp(K, T_camera_tcp: np.ndarray, width_m: float, top_cam: np.ndarray, g0: Grasp2D) -> Grasp2D:
    """The refined grasp drawn back in the image: centre at the projection of the top point, jaws at ± width/2."""
    x = T_camera_tcp[:3, 0]
    ends = K.project(np.stack([top_cam - x * width_m / 2, top_cam + x * width_m / 2]))
    d = ends[1] - ends[0]
    c = K.project(top_cam)
    return Grasp2D((float(c[0]), float(c[1])), math.atan2(d[1], d[0]), float(np.hypot(*d)), g0.jaw, g0.quality)


def refine_grasp(grasp: Grasp2D, capture: Capture, cloud: "SceneCloud", gripper: "GripperModel | None" = None,
                 settings: RefineSettings = RefineSettings(), behind: np.ndarray | None = None
                 ) -> tuple[GraspPose | None, str]:
    """One image grasp → a refined 6-DoF pose (camera frame; ``T_base_tcp`` from the capture's mounting when it
    has one, else equal to ``T_camera_tcp``), or (None, reason): the first of :func:`refine_grasp_lines`."""
    poses, why = refine_grasp_lines(grasp, capture, cloud, gripper, settings, behind)
    return (poses[0] if poses else None), why


def refine_grasp_lines(grasp: Grasp2D, capture: Capture, cloud: "SceneCloud", gripper: "GripperModel | None" = None,
                       settings: RefineSettings = RefineSettings(), behind: np.ndarray | None = None,
                       source: str = "network", coms: Sequence[np.ndarray] | None = None
                       ) -> tuple[list[GraspPose], str]:
    """One image grasp → its refined 6-DoF poses, best first, or ([], reason). See the module docstring: the line
    through the object's estimated centre of mass, then (when it is another line) the line nearest the detected
    one; each pose carries its :class:`~gflab.types.Robustness`, its cluster id and ``source``. ``behind``: the
    :func:`occupied_behind` points of ``cloud`` when already computed (one call per capture); ``coms``: its clusters'
    :func:`~gflab.lift.robustness.cluster_com_feet`, likewise."""
    from gflab.lift.gripper_model import GripperModel
    from gflab.lift.candidates import _object_pixels, try_lift_grasp

    g = gripper or GripperModel.default()
    s = settings
    if cloud.plane is None:
        return [], "no table plane: grasps cannot be checked in 3-D"
    pose0, why = try_lift_grasp(grasp, capture, cloud, stroke=float("inf"))
    if pose0 is None:
        return [], why
    u, v = grasp.center
    _, _, label = _object_pixels(capture, cloud, int(round(u)), int(round(v)), 5)
    if label < 0 or label >= len(cloud.clusters):
        return [], f"grasp at ({u:.0f}, {v:.0f}) is not on an object above the table"
    plane = cloud.plane
    n = np.asarray(plane.normal, float)
    d0 = float(plane.offset)
    p0 = pose0.T_camera_tcp[:3, 3]
    foot0 = p0 - (float(p0 @ n) + d0) * n
    if not bool(plane.contains(foot0[None])[0]):
        return [], f"grasp at ({u:.0f}, {v:.0f}) lies outside the detected table region"

    P = np.asarray(cloud.points, float)
    H = P @ n + d0
    F = P - H[:, None] * n[None, :]
    near = np.linalg.norm(F - foot0[None], axis=1) < (g.stroke / 2 + s.neighbourhood_m)
    is_obj = np.zeros(len(P), bool)
    is_obj[np.asarray(cloud.clusters[label].indices, int)] = True
    Pn, Hn, On = P[near], H[near], is_obj[near] & (H[near] > s.min_object_height)
    Hid = occupied_behind(cloud) if behind is None else behind  # the space just behind objects counts too
    hid_near = np.linalg.norm((Hid - ((Hid @ n) + d0)[:, None] * n[None, :]) - foot0[None], axis=1) < (
        g.stroke / 2 + s.neighbourhood_m)
    Pobst = np.concatenate([Pn, Hid[hid_near]])
    if On.sum() < s.min_points:
        return [], f"grasp at ({u:.0f}, {v:.0f}): too few object points under it"
    _, feet = heights_and_feet(cloud.clusters[label].points, n, d0)
    com_rel = (coms[label] if coms is not None else _com_foot(cloud, label)) - foot0
    best, narrowest = _best_lines(Pn - foot0[None], Hn, On, Pobst, foot0, n, pose0.T_camera_tcp[:3, 0], g, s,
                                  com_rel)
    if best[0] is None:
        if math.isfinite(narrowest):
            return [], (f"object wider than the stroke: the narrowest closing line near ({u:.0f}, {v:.0f}) needs "
                        f"{narrowest * 1000:.0f} mm, the gripper opens {g.stroke * 1000:.0f} mm")
        return [], f"grasp at ({u:.0f}, {v:.0f}): no antipodal closing line on the object"
    poses = []
    for k, b in enumerate(best):
        if b is None or (k > 0 and b[1] is best[0][1]):
            continue  # the same line won both rules
        _, T_ct, width, top_pt = b
        g2 = _image_grasp(capture.intrinsics, T_ct, width, top_pt, grasp)
        T_bt = (np.asarray(capture.T_base_camera, float) @ T_ct if capture.T_base_camera is not None
                else T_ct.copy())
        rob = _robustness(T_ct, width, float(grasp.quality), Pn - foot0[None], Hn, On, foot0, n, feet, com_rel, g, s)
        poses.append(GraspPose(T_bt, float(width), float(grasp.quality), g2, T_ct, float(top_pt[2]), label, rob,
                               source))
    return poses, "ok"


def _com_foot(cloud: "SceneCloud", label: int) -> np.ndarray:
    """The foot (3,) below cluster ``label``'s estimated centre of mass (camera frame, m)."""
    return object_com_foot(cloud.clusters[label].points, cloud.plane.normal, cloud.plane.offset)


def _robustness(T_ct: np.ndarray, width: float, quality: float, Dn: np.ndarray, Hn: np.ndarray, On: np.ndarray,
                foot0: np.ndarray, n: np.ndarray, feet: np.ndarray, com_rel: np.ndarray, g: "GripperModel",
                s: RefineSettings) -> Robustness:
    """The :class:`~gflab.types.Robustness` of the line ``T_ct`` (camera frame) of contact width ``width``: its
    perturbation share, its distance to the centre of mass across the line and the object's extent there (all
    of the cluster's feet ``feet``), its distance along the line, the stroke margin and the rank score."""
    p = T_ct[:3, 3] - foot0
    h_tcp = float(p @ n)
    tcp_rel = p - h_tcp * n
    x, y = T_ct[:3, 0], T_ct[:3, 1]
    share = perturbation_share(Dn, Hn, On, n, x, tcp_rel, h_tcp, g.opening(width), g, s)
    com_off = abs(float((com_rel - tcp_rel) @ y))
    com_along = abs(float((com_rel - tcp_rel) @ x))
    By = (feet - foot0[None]) @ y
    extent = float(np.ptp(By)) if len(By) else 0.0
    com_share = com_off / max(extent, 1e-6)
    pads = pads_factor(com_off, com_along, width, g.pad_size[1] / 2)
    return Robustness(share, com_off, extent, float(g.stroke - width), rank_score(quality, share, com_share, pads),
                      com_along_m=com_along)


_Line = tuple[float, np.ndarray, float, np.ndarray]


def _best_lines(Dn: np.ndarray, Hn: np.ndarray, On: np.ndarray, Pobst: np.ndarray, foot0: np.ndarray,
                n: np.ndarray, x0: np.ndarray, g: "GripperModel", s: RefineSettings, com_rel: np.ndarray
                ) -> tuple[list[_Line | None], float]:
    """Search closing lines over yaws about the table normal ``n`` and offsets across the line, around the detected
    line (closing direction ``x0``, foot ``foot0`` on the table; camera frame, m). ``Dn`` (M, 3) the neighbourhood's
    points relative to the foot, ``Hn`` (M,) their heights, ``On`` (M,) which are the object's; ``Pobst`` the
    obstacle points; ``com_rel`` the foot of the object's estimated centre of mass relative to ``foot0``. Offsets
    are searched within ``±search_m`` of the detected line and within one step of the centre of mass. Returns the
    best line by each rule ([through the centre of mass, nearest the detected line], each (cost, T_camera_tcp,
    contact width m, top point) or None) and the narrowest width met."""
    from gflab.lift.gripper_model import points_in_boxes

    z = -n
    pad_y, pad_len = g.pad_size[1], g.pad_size[2]
    limit = g.stroke - 2 * s.min_clearance_m
    max_slope = math.tan(math.radians(s.max_contact_angle_deg))
    best: list[_Line | None] = [None, None]
    narrowest = math.inf
    yaws = np.radians(np.arange(-s.search_deg, s.search_deg + 1e-9, s.step_deg))
    offsets = np.arange(-s.search_m, s.search_m + 1e-9, s.step_m)
    for yaw in yaws:
        x = rotate_about(x0, n, float(yaw))
        y = np.cross(z, x)
        A, B = Dn @ x, Dn @ y
        b_com = float(com_rel @ y)  # the centre of mass across the line
        for off in np.concatenate([offsets, b_com + s.step_m * np.array([-1.0, 0.0, 1.0])]):
            slab = On & (np.abs(B - off) < pad_y / 2)
            if slab.sum() < s.min_points or float(np.ptp(B[slab])) < pad_y / 2:
                continue  # too little of the object under the pads for a contact patch
            a_lo, a_hi = float(A[slab].min()), float(A[slab].max())
            width = a_hi - a_lo
            slope = contact_slope(A, B, On, off, pad_y / 2)
            if slope > max_slope:
                continue  # a contact surface turned away from the closing line: not antipodal
            narrowest = min(narrowest, width)
            if width > limit:
                continue
            top = float(np.percentile(Hn[slab], 95))
            h_tcp = max(top - min(top / 2, pad_len / 2), s.min_tcp_height_m, pad_len / 2 + s.table_clearance_m)
            p_tcp = foot0 + x * (a_lo + a_hi) / 2 + y * off + n * h_tcp
            R = np.stack([x, y, z], axis=1)
            P_tcp = (Pobst - p_tcp[None]) @ R
            hits = sum(points_in_boxes(P_tcp, g.boxes(g.opening(width)), columns=True).values())
            common = 0.1 * width + 0.002 * abs(yaw) + 0.02 * slope + (1.0 if hits > s.max_points else 0.0)
            line = None
            for k, cost in enumerate((common + 0.5 * abs(off - b_com), common + 0.5 * abs(off))):
                cur = best[k]
                if cur is None or cost < cur[0]:
                    line = line or (make_T(R, p_tcp), width, foot0 + x * (a_lo + a_hi) / 2 + y * off + n * top)
                    best[k] = (cost, *line)
    return best, narrowest


def occupied_behind(cloud: "SceneCloud") -> np.ndarray:
    """(K, 3) camera-frame points just behind the visible objects (:func:`gflab.pointcloud.occlusion.hidden_points`)."""
    from gflab.pointcloud.occlusion import hidden_points

    if cloud.plane is None or not cloud.clusters:
        return np.zeros((0, 3))
    pts = np.concatenate([np.asarray(c.points, float) for c in cloud.clusters])
    return hidden_points(pts, cloud.plane.normal, cloud.plane.offset)


def _duplicate(p: GraspPose, kept: Sequence[GraspPose], s: RefineSettings) -> bool:
    for q in kept:
        if np.linalg.norm(p.T_camera_tcp[:3, 3] - q.T_camera_tcp[:3, 3]) < s.dedupe_m:
            c = abs(float(p.T_camera_tcp[:3, 0] @ q.T_camera_tcp[:3, 0]))
            if math.degrees(math.acos(min(c, 1.0))) < s.dedupe_deg:
                return True
    return False


def rank_key(pose: GraspPose, free: bool) -> tuple[bool, float]:
    """Sort key of a refined candidate (smallest first): collision-free first, then by descending rank score
    (:func:`gflab.lift.robustness.rank_score`; the detector's quality for a pose without robustness)."""
    score = pose.robustness.score if pose.robustness is not None else QUALITY_WEIGHT * float(pose.quality)
    return (not free, -score)


def spread_order(poses: Sequence[GraspPose], order: Sequence[int], place_m: float = 0.02,
                 per_object: int = 2) -> list[int]:
    """``order`` (indices into ``poses``, best first) re-ordered so that the first ones cover different places and
    objects: a candidate whose tcp lies within ``place_m`` of one already taken, or whose object already has
    ``per_object`` taken, is deferred behind the others (in its order); the deferred follow in their order."""
    first: list[int] = []
    later: list[int] = []
    taken: dict[int, int] = {}
    for i in order:
        p = poses[i]
        near = any(np.linalg.norm(p.T_camera_tcp[:3, 3] - poses[j].T_camera_tcp[:3, 3]) < place_m for j in first)
        if near or (p.object_id >= 0 and taken.get(p.object_id, 0) >= per_object):
            later.append(i)
            continue
        first.append(i)
        taken[p.object_id] = taken.get(p.object_id, 0) + 1
    return first + later


def refine_all(items: Sequence[tuple[Grasp2D, str]], capture: Capture, cloud: "SceneCloud",
               gripper: "GripperModel", settings: RefineSettings, behind: np.ndarray,
               coms: Sequence[np.ndarray]) -> list[tuple[list[GraspPose], str]]:
    """:func:`refine_grasp_lines` of each ``(image grasp, source)`` of ``items``, in order (each on its own: no
    grasp's refinement depends on another's)."""
    return [refine_grasp_lines(gr, capture, cloud, gripper, settings, behind, source, coms) for gr, source in items]


def refine_items(grasps: Sequence[Grasp2D], analytic: Sequence[Grasp2D], capture: Capture, cloud: "SceneCloud",
                 coms: Sequence[np.ndarray] | None = None, gripper: "GripperModel | None" = None,
                 settings: RefineSettings = RefineSettings(), behind: np.ndarray | None = None
                 ) -> list[tuple[list[GraspPose], str]]:
    """What :func:`refine_candidates` refines: :func:`refine_all` of the detector's ``grasps`` in order, then the
    ``analytic`` ones (defaults: the default gripper, the objects' centres of mass, the space behind them); a process
    that has the capture and the cloud can do it for another (``refine_candidates(refined=...)``)."""
    from gflab.lift.gripper_model import GripperModel

    coms = cluster_com_feet(cloud) if coms is None else coms
    behind = occupied_behind(cloud) if behind is None else behind
    items = [(gr, "network") for gr in grasps] + [(gr, "analytic") for gr in analytic]
    return refine_all(items, capture, cloud, gripper or GripperModel.default(), settings, behind, coms)


def refine_candidates(grasps: Sequence[Grasp2D], capture: Capture, cloud: "SceneCloud",
                      gripper: "GripperModel | None" = None, settings: RefineSettings = RefineSettings(),
                      analytic: Sequence[Grasp2D] = (), coms: Sequence[np.ndarray] | None = None,
                      refined: Sequence[tuple[list[GraspPose], str]] | None = None
                      ) -> tuple[list[tuple[GraspPose, bool]], list[RejectedGrasp]]:
    """Refine every image grasp (the detector's ``grasps`` in order, then the ``analytic`` ones of
    :func:`gflab.lift.analytic.axis_grasps`); returns ([(pose, collision_free)], rejected), ranked: collision-free
    first, then by descending robustness score (:func:`rank_key`), spread over places and objects
    (:func:`spread_order`); duplicates of an earlier refined pose are dropped. The flag is
    :func:`~gflab.lift.gripper_model.check_collision` on the whole cloud. ``refined``: the refinement of those grasps
    done already (:func:`refine_items`, with the default gripper and settings; ``gflab grasp``'s detector process
    does it)."""
    from gflab.lift.gripper_model import GripperModel, check_collision

    g = gripper or GripperModel.default()
    kept: list[GraspPose] = []
    rejected: list[RejectedGrasp] = []
    behind = occupied_behind(cloud)
    items = list(grasps) + list(analytic)
    if refined is None:
        refined = refine_items(grasps, analytic, capture, cloud, coms, g, settings, behind)
    elif len(refined) != len(items):
        raise ValueError(f"{len(refined)} refined grasps for {len(items)} image grasps")
    for gr, (poses, why) in zip(items, refined):
        if not poses:
            rejected.append(RejectedGrasp(gr, why))
            continue
        fresh = []
        for pose in poses:
            if not _duplicate(pose, kept + fresh, settings):
                fresh.append(pose)
        if not fresh:
            rejected.append(RejectedGrasp(gr, "duplicate of a better-ranked candidate"))
        kept.extend(fresh)
    scene_points = np.concatenate([np.asarray(cloud.points, float), behind])
    flags = [check_collision(p, scene_points, cloud.plane, g, settings.max_points).free for p in kept]
    order = sorted(range(len(kept)), key=lambda i: (*rank_key(kept[i], flags[i]), i))
    free = [i for i in order if flags[i]]
    order = spread_order(kept, free) + spread_order(kept, [i for i in order if not flags[i]])
    return [(kept[i], flags[i]) for i in order], rejected
