"""How robust a refined grasp is, from the cloud alone: the object's centre of mass, the perturbations a real arm
makes, and the rank score that orders the candidates.

All geometry is in the camera frame (metres) relative to the table plane ``n·p + d = 0`` (``n`` towards the camera;
heights ``h = n·p + d``). An object is taken to be solid from each visible point down to the table (the same column
model as the replay's rebuilt objects, :mod:`gflab.pointcloud.reconstruct`), so:

- **Centre of mass** (:func:`object_com_foot`): the object's feet (its points projected onto the table) are binned
  into ``cell_m`` cells; each cell is a column as tall as its highest point; the centre of mass in the table plane is
  the columns' volume-weighted mean foot. A grasp on the tip of a handle or the end of a block lies far from it: the
  object turns about the pads when it is lifted, or is held by an edge.
- **Perturbations** (:func:`perturbation_share`): the grasp is moved by each of ``±across_m`` across the closing line,
  ``±along_m`` along it, ``±yaw_deg`` about the table normal and ``±depth_m`` along the approach, one at a time
  (8 perturbations). One *holds* when the object's points under the moved pads (the pad width across the line, at
  or above the pad tips: a column touches the pads when its top is above their tips) number at least
  ``min_points`` and span half the pad width, both outermost contacts lie inside the open jaw, the contact width
  fits the stroke, both contact surfaces face the closing line within the friction cone of the refinement, and the
  pad tips stay above the table.
- **Score** (:func:`rank_score`): ``0.25·quality + 0.75·share·max(0, 1 − com_share / 0.5)·pads``, where
  ``com_share`` is the distance from the closing line to the centre of mass across the line as a share of the
  object's extent there (the gate ``benchmarks/gates/robust-ranking.json``), and ``pads`` (:func:`pads_factor`)
  asks, as the judge of the replay does, that the centre of mass lie inside the closed pads: within the pad's half
  width across the line and between the two contacts along it, the factor falling from 1 to 0 over
  :data:`COM_PAD_SLACK_M` beyond either (the gate ``benchmarks/gates/com-in-pads-standard.json``). A large object
  grasped 2 cm off its centre has a small ``com_share`` but swings out of the pads when lifted, and a bowl held by
  its rim has its centre of mass far beyond the contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from gflab.types import GraspPose, PlanAttempt

COM_CELL_M = 0.01
"""Cell of the column model of :func:`object_com_foot`, metres (the replay's rebuilt objects use 1 cm cells)."""

COM_SHARE_ZERO = 0.5
"""A closing line this far from the centre of mass (share of the object's extent across the line) scores 0."""

COM_RULE_SHARE = 0.15
"""The executed grasp should lie this close to its object's estimated centre of mass (share of the object's extent
across the closing line); ``grasp.json`` says why when it does not (:func:`com_rule`)."""

COM_PAD_SLACK_M = 0.015
"""How far beyond the closed pads (across the line, beyond the pad's half width; along it, beyond the contacts) the
estimated centre of mass may lie before :func:`pads_factor` reaches 0, metres: the judge allows 1 cm beyond the pads'
half width, and the column model's estimate is uncertain by about a voxel (5 mm)."""

QUALITY_WEIGHT = 0.25
"""Weight of the detector's quality in :func:`rank_score`; the rest is the geometric robustness."""


@dataclass(frozen=True)
class Perturbations:
    """The small errors of a real execution that a robust grasp tolerates (metres, degrees)."""

    across_m: float = 0.003
    along_m: float = 0.003
    yaw_deg: float = 5.0
    depth_m: float = 0.005


def contact_slope(A: np.ndarray, B: np.ndarray, on: np.ndarray, off: float, delta: float,
                  strip: float = 0.003) -> float:
    """Largest in-plane slope |Δa / Δb| of the object's two outermost boundaries between the strip on the closing
    line (``b = off``) and the strips ``delta`` to either side (strips ``±strip`` thick; a side strip without object
    points is where the object ends and does not count)."""
    mid = on & (np.abs(B - off) < strip)
    if mid.sum() < 2:
        mid = on & (np.abs(B - off) < 2 * strip)
        if mid.sum() < 2:
            return math.inf
    lo, hi = float(A[mid].min()), float(A[mid].max())
    worst = 0.0
    for side in (off - delta, off + delta):
        nb = on & (np.abs(B - side) < strip)
        if nb.sum() >= 2:
            worst = max(worst, abs(float(A[nb].min()) - lo) / delta, abs(float(A[nb].max()) - hi) / delta)
    return worst


def heights_and_feet(points: np.ndarray, normal: np.ndarray, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Heights (M,) above the plane ``n·p + d = 0`` and feet (M, 3), the points projected onto it."""
    P = np.asarray(points, float).reshape(-1, 3)
    n = np.asarray(normal, float)
    H = P @ n + float(offset)
    return H, P - H[:, None] * n[None, :]


def object_com_foot(points: np.ndarray, normal: np.ndarray, offset: float, cell_m: float = COM_CELL_M,
                    min_height_m: float = 0.005) -> np.ndarray:
    """The foot (3,) on the table plane below an object's estimated centre of mass (camera frame, m), from its
    visible ``points`` (M, 3): the height-weighted mean of its columns' feet (see the module docstring). Points
    lower than ``min_height_m`` are table noise; with none above it, the mean foot of all points."""
    H, F = heights_and_feet(points, normal, offset)
    keep = H > min_height_m
    if not keep.any():
        return F.mean(axis=0)
    H, F = H[keep], F[keep]
    n = np.asarray(normal, float)
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    ij = np.floor(np.stack([F @ u, F @ v], axis=1) / cell_m).astype(np.int64)
    _, cell, counts = np.unique(ij, axis=0, return_inverse=True, return_counts=True)
    cell = cell.reshape(-1)
    top = np.zeros(len(counts))
    np.maximum.at(top, cell, H)
    foot = np.zeros((len(counts), 3))
    np.add.at(foot, cell, F)
    foot /= counts[:, None]
    return (foot * top[:, None]).sum(axis=0) / top.sum()


def cluster_com_feet(cloud) -> list[np.ndarray]:
    """:func:`object_com_foot` of every cluster of a :class:`~gflab.pointcloud.scene.SceneCloud` (index = cluster
    id; camera frame, m); empty without a table plane. Computed once per capture and shared by the analytic
    candidates and the refinement."""
    if cloud.plane is None:
        return []
    return [object_com_foot(c.points, cloud.plane.normal, cloud.plane.offset) for c in cloud.clusters]


def _contacts_hold(A: np.ndarray, B: np.ndarray, H: np.ndarray, obj: np.ndarray, a_t: float, b_t: float,
                   h_tcp: float, opening: float, gripper, settings) -> bool:
    """Whether pads centred at ``(a_t, b_t)`` (along, across the closing line) with the tcp ``h_tcp`` above the
    table, opened to ``opening``, close on the object: ``A``, ``B``, ``H`` (M,) the points' coordinates along and
    across the line and their heights, ``obj`` (M,) which are the object's. See the module docstring."""

    pad_y, pad_len = gripper.pad_size[1], gripper.pad_size[2]
    tips = h_tcp - pad_len / 2
    if tips < -1e-9:
        return False  # the pad tips would go into the table
    touch = obj & (np.abs(B - b_t) < pad_y / 2) & (H > tips)
    if touch.sum() < settings.min_points or float(np.ptp(B[touch])) < pad_y / 2:
        return False
    a_lo, a_hi = float(A[touch].min()), float(A[touch].max())
    if a_hi - a_lo > gripper.stroke - 2 * settings.min_clearance_m:
        return False
    if a_hi - a_t > opening / 2 or a_t - a_lo > opening / 2:
        return False  # a contact outside the open jaw: the pad lands on the object
    slope = contact_slope(A, B, touch, b_t, pad_y / 2)
    return slope <= math.tan(math.radians(settings.max_contact_angle_deg))


def perturbation_share(D: np.ndarray, H: np.ndarray, obj: np.ndarray, n: np.ndarray, x: np.ndarray,
                       tcp_rel: np.ndarray, h_tcp: float, opening: float, gripper, settings,
                       perturbations: Perturbations = Perturbations()) -> float:
    """Share (0–1) of the 8 one-at-a-time perturbations of a grasp that still hold (module docstring).

    Args:
        D: (M, 3) the neighbourhood's points relative to a point on the table (camera frame, m).
        H: (M,) their heights above the table; obj: (M,) bool, the object's points.
        n: (3,) table normal; x: (3,) the closing direction (in the table plane).
        tcp_rel: (3,) the tcp's foot on the table relative to the same point.
        h_tcp: tcp height above the table, m. opening: the jaw opening on the approach, m.
        gripper: :class:`~gflab.lift.gripper_model.GripperModel`; settings:
            :class:`~gflab.lift.refine.RefineSettings` (contact points, clearance, friction cone).
    """
    from gflab.geometry import rotate_about

    p = perturbations
    held = 0
    trials = [(0.0, p.across_m, 0.0, 0.0), (0.0, -p.across_m, 0.0, 0.0), (p.along_m, 0.0, 0.0, 0.0),
              (-p.along_m, 0.0, 0.0, 0.0), (0.0, 0.0, p.yaw_deg, 0.0), (0.0, 0.0, -p.yaw_deg, 0.0),
              (0.0, 0.0, 0.0, p.depth_m), (0.0, 0.0, 0.0, -p.depth_m)]
    for da, db, dyaw, dh in trials:
        xx = rotate_about(x, n, math.radians(dyaw)) if dyaw else x
        yy = np.cross(-n, xx)
        A, B = D @ xx, D @ yy
        a_t, b_t = float(tcp_rel @ xx) + da, float(tcp_rel @ yy) + db
        held += _contacts_hold(A, B, H, obj, a_t, b_t, h_tcp - dh, opening, gripper, settings)
    return held / len(trials)


def com_rule(poses: Sequence[GraspPose], chosen_rank: int | None, attempts: Sequence[PlanAttempt],
             collision_free: Sequence[bool] | None = None) -> dict | None:
    """The ``chosen.com_rule`` block of ``grasp.json``: whether the executed candidate (1-based ``chosen_rank`` in
    ``poses``) lies within :data:`COM_RULE_SHARE` of its object's centre of mass; when not, why the candidates that
    do were not executed (their planning ``attempts``' reasons; the gripper's boxes colliding with the cloud when
    ``collision_free``, one flag per pose, says so and the planner did not reach them; or their lower rank score).
    None without a choice or without robustness."""
    if chosen_rank is None or poses[chosen_rank - 1].robustness is None:
        return None
    share = poses[chosen_rank - 1].robustness.com_share
    doc = {"share": round(float(share), 4), "limit": COM_RULE_SHARE, "met": bool(share <= COM_RULE_SHARE)}
    if not doc["met"]:
        why = {a.rank: a.reason for a in attempts}
        near = [i + 1 for i, p in enumerate(poses) if p.robustness is not None
                and p.robustness.com_share <= COM_RULE_SHARE]
        chosen = poses[chosen_rank - 1].robustness.score

        def because(r: int) -> str:
            if r in why:
                return why[r]
            if collision_free is not None and not collision_free[r - 1]:
                return "the gripper collides with the cloud (not tried)"
            return f"ranked lower (score {poses[r - 1].robustness.score:.2f} against {chosen:.2f})"

        doc["reason"] = ("no candidate lies within the limit of its object's centre of mass" if not near else
                         "; ".join(f"#{r}: {because(r)}" for r in near))
    return doc


def pads_factor(com_offset_m: float, com_along_m: float, width_m: float, pad_half_width_m: float) -> float:
    """How far inside the closed pads the estimated centre of mass lies (0–1): 1 while it is within
    ``pad_half_width_m`` of the closing line (``com_offset_m``, across it) and within ``width_m / 2`` of the tcp
    along it (``com_along_m``: between the two contacts, which lie ``width_m / 2`` to either side), falling linearly
    to 0 at :data:`COM_PAD_SLACK_M` beyond either; the product of the two (metres)."""

    def inside(excess: float) -> float:
        return min(1.0, max(0.0, 1.0 - max(0.0, float(excess)) / COM_PAD_SLACK_M))

    return inside(com_offset_m - pad_half_width_m) * inside(com_along_m - width_m / 2)


def rank_score(quality: float, share: float, com_share: float, pads: float = 1.0) -> float:
    """The candidates' rank score (higher first): ``0.25·quality + 0.75·share·max(0, 1 − com_share / 0.5)·pads``
    (``pads``: :func:`pads_factor`)."""
    q = float(quality) if math.isfinite(quality) else 0.0
    com_term = max(0.0, 1.0 - float(com_share) / COM_SHARE_ZERO) * float(pads)
    return QUALITY_WEIGHT * q + (1.0 - QUALITY_WEIGHT) * float(share) * com_term
