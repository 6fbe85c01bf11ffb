"""Robust grasp choice (gflab.lift.robustness, gflab.lift.analytic, the ranking of gflab.lift.refine): the centre of
mass of a column model, the perturbation share, analytic candidates and the spread shortlist, with known answers on
ray-cast scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gflab.geometry import inv_T, transform_points
from gflab.lift.analytic import axis_grasps
from gflab.lift.gripper_model import GripperModel
from gflab.lift.refine import RefineSettings, refine_candidates, refine_grasp_lines, spread_order
from gflab.lift.robustness import (COM_PAD_SLACK_M, object_com_foot, pads_factor, perturbation_share,
                                   rank_score)
from gflab.pointcloud import build_scene_cloud
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.types import CameraIntrinsics, Grasp2D, GraspPose

K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
T_VIEW = camera_pose((0.12, -0.32, 0.55), (0.0, 0.0, 0.03))
LONG = BoxSpec((0.18, 0.035, 0.04), (0.0, 0.0), math.radians(20), (200, 60, 40))  # 18 cm long, 3.5 cm across


def _grid(x0: float, x1: float, y0: float, y1: float, z: float, step: float = 0.005) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(x0, x1, step) + step / 2, np.arange(y0, y1, step) + step / 2)
    return np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)], axis=1)


def test_centre_of_mass_of_columns_is_volume_weighted() -> None:
    """Two blocks seen from above (table z = 0, normal +z): 4×4 cm, 4 cm tall at x ∈ [0, 4] cm and 8×4 cm, 1 cm tall
    at x ∈ [4, 12] cm. Volumes 64 and 32 cm³: the centre of mass is at x = (64·2 + 32·8) / 96 = 4 cm, not at the
    middle of the footprint (6 cm) nor at the mean of the points (4.67 cm)."""
    P = np.concatenate([_grid(0.0, 0.04, 0.0, 0.04, 0.04), _grid(0.04, 0.12, 0.0, 0.04, 0.01)])
    com = object_com_foot(P, np.array([0.0, 0.0, 1.0]), 0.0)
    assert com[0] == pytest.approx(0.04, abs=0.002)
    assert com[1] == pytest.approx(0.02, abs=0.001)
    assert com[2] == pytest.approx(0.0, abs=1e-9)  # a foot: on the table plane


def _block_points() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 10 × 3 cm block 3 cm tall (x along its length, closing along y): top and side points, heights, all object."""
    top = _grid(-0.05, 0.05, -0.015, 0.015, 0.03)
    sides = np.concatenate([_grid(-0.05, 0.05, -0.015, -0.0149, z, 0.005) for z in np.arange(0.0025, 0.03, 0.005)]
                           + [_grid(-0.05, 0.05, 0.0146, 0.015, z, 0.005) for z in np.arange(0.0025, 0.03, 0.005)])
    P = np.concatenate([top, sides])
    return P, P[:, 2].copy(), np.ones(len(P), bool)


@pytest.mark.parametrize("along, low, high", [(0.0, 1.0, 1.0), (0.03, 1.0, 1.0), (0.048, 0.0, 0.5), (0.05, 0.0, 0.0)])
def test_perturbation_share(along: float, low: float, high: float) -> None:
    """Closing across a 3 cm block 10 cm long (x = closing direction = the block's y; the pads 18 mm wide, their tips
    5 mm above the table): in the middle part every perturbation holds; with the pads' middle 2 mm inside the block's
    end the shifts and turns towards the end lose the contact patch (at most half hold); with it on the end's edge
    none holds (half a pad on the block is no patch once anything moves, and the nominal is borderline)."""
    P, H, obj = _block_points()
    g, s = GripperModel.default(), RefineSettings()
    n, x = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    share = perturbation_share(P, H, obj, n, x, np.array([along, 0.0, 0.0]), 0.025, g.opening(0.03), g, s)
    assert low <= share <= high, share


def test_rank_score_prefers_the_centre_of_mass() -> None:
    """Equal quality and share: the line through the centre of mass outranks one a third of the extent away, which
    outranks one beyond half of it (scored on quality alone)."""
    a, b, c = rank_score(0.8, 1.0, 0.0), rank_score(0.8, 1.0, 0.33), rank_score(0.8, 1.0, 0.6)
    assert a > b > c == pytest.approx(0.25 * 0.8)
    assert rank_score(float("nan"), 1.0, 0.0) == pytest.approx(0.75)


def test_pads_factor_asks_for_the_centre_of_mass_inside_the_closed_pads() -> None:
    """Pads 18 mm wide (half width 9 mm) closed on a 40 mm object: 1 inside them; across the line it falls linearly
    beyond the half width (half way at 9 mm + slack / 2, 0 at 9 mm + slack); along the line it falls beyond the
    contacts (20 mm from the tcp) the same way; the two multiply."""
    half, w, slack = 0.009, 0.04, COM_PAD_SLACK_M
    assert pads_factor(0.0, 0.0, w, half) == 1.0
    assert pads_factor(half, w / 2, w, half) == 1.0
    assert pads_factor(half + slack / 2, 0.0, w, half) == pytest.approx(0.5)
    assert pads_factor(half + slack, 0.0, w, half) == 0.0 == pads_factor(0.05, 0.0, w, half)
    assert pads_factor(0.0, w / 2 + slack / 2, w, half) == pytest.approx(0.5)
    assert pads_factor(0.0, 0.08, w, half) == 0.0  # a bowl held by its rim: the centre of mass far beyond the pads
    assert pads_factor(half + slack / 2, w / 2 + slack / 2, w, half) == pytest.approx(0.25)
    # the factor scales the centre-of-mass term of the score, not the detector's quality
    assert rank_score(0.8, 1.0, 0.1, 0.0) == pytest.approx(0.25 * 0.8)
    assert rank_score(0.8, 1.0, 0.1, 0.5) == pytest.approx(0.2 + 0.75 * 0.8 * 0.5)


def test_a_wide_object_grasped_off_its_centre_of_mass_ranks_low(long_scene) -> None:
    """The 18 cm block grasped 3 cm from its middle: a share of only 3/18 of its extent (the share term keeps two
    thirds of its weight), but 3 cm is beyond the pads' 9 mm half width by more than the slack, so the centre of
    mass would hang outside the pads and the robustness term is 0; the line through the middle keeps it."""
    cap, cloud = long_scene
    poses, why = refine_grasp_lines(_end_grasp(cap, 0.03), cap, cloud)
    assert poses, why
    off = [p for p in poses if abs(_along(p)) > 0.025]
    mid = [p for p in poses if abs(_along(p)) <= 0.01]
    assert off and mid, [_along(p) for p in poses]
    r = off[0].robustness
    assert r.com_offset_m == pytest.approx(0.03, abs=0.006) and r.com_share < 0.25
    assert r.score == pytest.approx(0.25 * off[0].quality)
    assert r.com_along_m < off[0].width_m / 2  # along the line the closing line is centred on the block
    assert mid[0].robustness.score > r.score + 0.5


@pytest.fixture(scope="module")
def long_scene():
    cap = box_table_capture([LONG], T_VIEW, K, depth_noise=0.001, seed=3)
    return cap, build_scene_cloud(cap)


def _end_grasp(cap, along_m: float) -> Grasp2D:
    """An image grasp across the long block, ``along_m`` from its middle along its length (a detector's peak at
    an end)."""
    T = LONG.T_world_box
    top = T[:3, 3] + np.array([0.0, 0.0, LONG.size[2] / 2]) + T[:3, 0] * along_m
    T_cb = inv_T(cap.T_base_camera)
    ends = K.project(transform_points(T_cb, np.stack([top - T[:3, 1] * 0.025, top + T[:3, 1] * 0.025])))
    c = K.project(transform_points(T_cb, top[None]))[0]
    d = ends[1] - ends[0]
    return Grasp2D(c, math.atan2(d[1], d[0]), float(np.hypot(*d)), 15.0, 0.95)


def _along(pose: GraspPose) -> float:
    T = LONG.T_world_box
    return float((pose.T_base_tcp[:3, 3] - T[:3, 3]) @ T[:3, 0])


def test_grasp_at_an_end_moves_to_the_centre_of_mass(long_scene) -> None:
    """A detector peak 6 cm from the middle of an 18 cm block, beyond the ±2 cm search window: the first refined
    line goes through the centre of mass (within 15 % of the block's 18 cm extent across the closing line, 2.7 cm;
    the cloud's 5 mm voxels allow a few mm), the second stays near the detected line, and the first scores higher."""
    cap, cloud = long_scene
    poses, why = refine_grasp_lines(_end_grasp(cap, 0.06), cap, cloud)
    assert len(poses) == 2, why
    first, second = poses
    assert abs(_along(first)) <= 0.01, _along(first)
    assert abs(_along(second) - 0.06) <= 0.021, _along(second)
    r1, r2 = first.robustness, second.robustness
    assert r1 is not None and r2 is not None
    assert r1.object_extent_m == pytest.approx(0.18, abs=0.02)
    assert r1.com_share <= 0.15 < r2.com_share
    assert r1.score > r2.score
    assert first.object_id == second.object_id == 0 and first.source == "network"


def test_analytic_candidates_close_across_the_axes_through_the_centre_of_mass(long_scene) -> None:
    """Two analytic image grasps for the one block: across its 3.5 cm side first, then along its length; refined,
    the first closes across the narrow side through the middle."""
    cap, cloud = long_scene
    grasps = axis_grasps(cap, cloud)
    assert len(grasps) == 2
    T = LONG.T_world_box
    T_cb = inv_T(cap.T_base_camera)
    middle = K.project(transform_points(T_cb, (T[:3, 3] + np.array([0.0, 0.0, LONG.size[2] / 2]))[None]))[0]
    assert np.hypot(*(np.asarray(grasps[0].center) - middle)) < 12.0  # pixels: about 1 cm at this range
    assert grasps[0].width < grasps[1].width  # the minor axis first
    ranked, _ = refine_candidates([], cap, cloud, analytic=grasps)
    best = ranked[0][0]
    assert best.source == "analytic" and abs(_along(best)) <= 0.01
    assert best.width_m == pytest.approx(0.035, abs=0.007)


def test_the_shortlist_leads_with_the_centre_of_mass_line(long_scene) -> None:
    """The detector's peak at the end is listed first by the detector, but the ranked list leads with the line
    through the centre of mass (the analytic one or the refined peak's first line, whichever was first)."""
    cap, cloud = long_scene
    ranked, _ = refine_candidates([_end_grasp(cap, 0.06)], cap, cloud, analytic=axis_grasps(cap, cloud))
    assert ranked and ranked[0][1]
    assert abs(_along(ranked[0][0])) <= 0.01
    scores = [p.robustness.score for p, free in ranked if free]
    assert scores[0] == max(scores)


def _pose(x: float, obj: int) -> GraspPose:
    T = np.eye(4)
    T[0, 3] = x
    return GraspPose(T, 0.03, 0.5, Grasp2D((0, 0), 0, 1, 1), T, object_id=obj)


def test_spread_order_defers_repeated_places_and_objects() -> None:
    """Best first: #0 and #1 share a place (1 cm apart), #2, #3, #4 are three places of object 1 (two per object
    first), #5 another object: the spread order takes 0, 2, 3, 5 first, then the deferred 1 and 4 in their order."""
    poses = [_pose(0.0, 0), _pose(0.01, 0), _pose(0.10, 1), _pose(0.15, 1), _pose(0.20, 1), _pose(0.30, 2)]
    assert spread_order(poses, range(6)) == [0, 2, 3, 5, 1, 4]


def test_com_rule_says_why_the_centre_of_mass_grasp_was_not_executed() -> None:
    """#1 and #3 lie on the centre of mass, #2 far from it; #1 collided and #2 was executed: the rule is not met, and
    the reason names #1's planning failure and #3's lower score."""
    from gflab.lift.robustness import com_rule
    from gflab.types import PlanAttempt, Robustness

    def pose(share: float, score: float) -> GraspPose:
        return GraspPose(np.eye(4), 0.03, 0.5, Grasp2D((0, 0), 0, 1, 1), np.eye(4),
                         robustness=Robustness(1.0, share * 0.1, 0.1, 0.03, score, 0.0))

    poses = [pose(0.05, 0.9), pose(0.4, 0.6), pose(0.1, 0.5)]
    attempts = (PlanAttempt(1, False, "gripper collides"), PlanAttempt(2, True))
    doc = com_rule(poses, 2, attempts)
    assert doc["met"] is False and doc["share"] == pytest.approx(0.4)
    assert "#1: gripper collides" in doc["reason"] and "#3: ranked lower (score 0.50 against 0.60)" in doc["reason"]
    # #3's gripper boxes collide with the cloud: the planner never reached it, which is the reason, not its score
    doc = com_rule(poses, 2, attempts, (True, True, False))
    assert "#3: the gripper collides with the cloud (not tried)" in doc["reason"]
    assert com_rule(poses, 1, attempts[:1]) == {"share": 0.05, "limit": 0.15, "met": True}
    assert com_rule(poses, None, ()) is None
