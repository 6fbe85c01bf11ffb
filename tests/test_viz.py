"""Overlay pictures (gflab.viz): one label per place, none over another; the legend's words; the robot base off the
objects; ground truth of every object shows."""

from __future__ import annotations

import numpy as np

from gflab.types import CameraIntrinsics, Grasp2D
from gflab.viz import _overlap, draw_grasps, draw_label, draw_robot_base


def test_labels_of_coincident_grasps_do_not_overlap() -> None:
    """Two lines of one detected grasp (the refinement's pair) a few pixels apart: the second label moves off the
    first instead of hiding it; a lone grasp's label stays where it would be without the others."""
    img = np.full((480, 640, 3), 200, np.uint8)
    a = Grasp2D((300.0, 200.0), 0.3, 40.0, 15.0, 0.91)
    b = Grasp2D((302.0, 203.0), 0.35, 42.0, 15.0, 0.91)
    lone = Grasp2D((100.0, 100.0), 0.0, 30.0, 15.0, 0.5)
    taken: list[tuple[int, int, int, int]] = []
    for g, text in ((a, "#1 0.91"), (b, "#2 0.91"), (lone, "#3 0.50")):
        draw_label(img, g, text, (255, 160, 0), taken)
    assert len(taken) == 3
    assert not _overlap(taken[0], taken[1]), taken
    alone: list[tuple[int, int, int, int]] = []
    draw_label(img.copy(), lone, "#3 0.50", (255, 160, 0), alone)
    assert alone[0] == taken[2]
    assert _overlap(taken[0], (taken[1][0], taken[0][1], taken[1][2], taken[0][3]))  # they would have overlapped


def test_draw_grasps_draws_one_label_per_place() -> None:
    """The overlay holds one dark label plate per place: two grasps 4 px apart share one ("#1,#2"), one 100 px away
    has its own; the input is left untouched."""
    rgb = np.full((480, 640, 3), 200, np.uint8)
    grasps = [Grasp2D((300.0, 200.0), 0.3, 40.0, 15.0, 0.91), Grasp2D((302.0, 203.0), 0.35, 42.0, 15.0, 0.91)]
    plates = []
    for pred in (grasps, grasps + [Grasp2D((300.0, 300.0), 0.3, 40.0, 15.0, 0.5)]):
        taken: list[tuple[int, int, int, int]] = []
        draw_grasps(rgb, pred=pred, taken=taken)
        assert (rgb == 200).all()
        plates.append(taken)
    assert len(plates[0]) == 1 and len(plates[1]) == 2, plates
    assert not _overlap(*plates[1])


def test_one_label_per_place_and_the_executed_one() -> None:
    """Candidates within 15 px of a better-ranked one share its label, listed by rank; the group of the executed
    candidate has the executed colour; runs of three or more ranks are spans."""
    from gflab.viz.overlay import GRASP_COLOURS, place_labels, rank_list

    g = [Grasp2D((100.0, 100.0), 0.0, 30.0, 10.0, 0.9), Grasp2D((300.0, 100.0), 0.0, 30.0, 10.0, 0.8),
         Grasp2D((110.0, 108.0), 0.0, 30.0, 10.0, 0.7), Grasp2D((303.0, 95.0), 0.0, 30.0, 10.0, 0.6),
         Grasp2D((500.0, 100.0), 0.0, 30.0, 10.0, 0.5)]
    assert place_labels(g, executed=3) == [(0, "#1,#3 0.90", "candidate"), (1, "#2,#4 0.80", "executed"),
                                           (4, "#5 0.50", "candidate")]
    assert [t for _, t, _ in place_labels(g, executed=None, radius_px=1000)] == ["#1-#5 0.90"]
    assert rank_list([7, 1, 2, 3, 5, 6, 9, 10]) == "#1-#3,#5-#7,#9,#10" and rank_list([2, 5]) == "#2,#5"
    assert set(GRASP_COLOURS) >= {"executed", "candidate", "rejected"}


def test_legend_names_the_widths_and_counts_the_rejected() -> None:
    from gflab.viz.overlay import legend_lines, short_reason

    lines = legend_lines(5, 1, 0.0222, 0.0422, rejected=[
        "object wider than the stroke: the narrowest closing line near (368, 297) needs 91 mm, the gripper opens 66 mm",
        "duplicate of a better-ranked candidate", "object wider than the stroke: ...", "gripper collides",
        "grasp at (3, 4) is not on an object above the table"], refused=["collision"])
    assert lines == [("executed #2: object width 22.2 mm, jaw opening 42.2 mm", "executed"),
                     ("other candidates: 4 (1 refused by the planner: 1 collide)", "candidate"),
                     ("rejected: 2 wider than stroke, 1 collide, 1 duplicate, 1 off the objects", "rejected")]
    assert legend_lines(2, None) == [("no feasible plan: nothing executed", "executed"),
                                     ("other candidates: 2", "candidate")]
    assert legend_lines(0, None) == [("no candidate", "candidate")]
    assert [short_reason(r) for r in ("reach", "ik", "gripper collides", None, "something new: details")] == [
        "out of reach", "no IK solution", "collide", "unknown", "something new"]


def test_robot_base_is_never_drawn_over_an_object() -> None:
    """A base whose mark would land on an object pixel goes to the image edge with an arrow pointing in at it, off
    the objects; one out of view gets an arrow at the edge pointing out; a free one keeps its mark."""
    from gflab.viz.overlay import base_marker

    K = CameraIntrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)
    objects = np.zeros((480, 640), bool)
    objects[200:300, 250:400] = True

    def at(u: float, v: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = -np.array([(u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0])  # base origin 1 m ahead, at pixel (u, v)
        return T

    over = base_marker((480, 640), at(300, 250), K, "robot base", objects)
    assert over["kind"] == "edge" and "behind the objects" in over["text"]
    assert min(over["tail"][0], 639 - over["tail"][0], over["tail"][1], 479 - over["tail"][1]) <= 8  # at the edge
    img = np.zeros((480, 640, 3), np.uint8)
    draw_robot_base(img, at(300, 250), K, "robot base", objects=objects)
    assert not np.all(img == (255, 0, 255), axis=-1)[objects].any()
    assert base_marker((480, 640), at(300, 250), K, "robot base")["kind"] == "mark"  # no objects given
    out = base_marker((480, 640), at(900, 250), K, "robot base", objects)
    assert out["kind"] == "edge" and "out of view" in out["text"] and out["head"][0] > out["tail"][0]
    assert base_marker((480, 640), at(100, 400), K, "robot base", objects)["kind"] == "mark"


def test_ground_truth_of_every_object_is_drawn() -> None:
    """Labels listed object by object (as the synthetic scenes write them): 40 on a left object, then 40 on a right
    one. With ``max_gt=30`` both objects get green rectangles (the first 30 alone would all be on the left one); with
    ``max_gt=1`` only the first is drawn."""
    rgb = np.full((200, 400, 3), 200, np.uint8)
    left = [Grasp2D((60.0 + i % 5, 100.0), 0.1 * i, 30.0, 10.0) for i in range(40)]
    right = [Grasp2D((340.0 - i % 5, 100.0), 0.1 * i, 30.0, 10.0) for i in range(40)]
    out = draw_grasps(rgb, gt=left + right, max_gt=30)
    green = np.all(out == (80, 200, 80), axis=-1)
    assert green[:, :200].any() and green[:, 200:].any()
    one_each = draw_grasps(rgb, gt=left[:1] + right[:1], max_gt=30)
    assert np.all(one_each == (80, 200, 80), axis=-1)[:, 200:].any()
    few = np.all(draw_grasps(rgb, gt=left + right, max_gt=1) == (80, 200, 80), axis=-1)
    assert few[:, :200].any() and not few[:, 200:].any()  # one rectangle: the first


def test_robot_base_label_stays_in_the_image() -> None:
    """A base seen 12 px from the right edge (as virtual mountings often are): its label goes left of the mark, whole,
    instead of running off the image; a base in the middle keeps it on the right."""
    import cv2

    K = CameraIntrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)
    label = "robot base (virtual)"
    (tw, _), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)

    def magenta_columns(u: float) -> np.ndarray:
        T_base_camera = np.eye(4)
        T_base_camera[:3, 3] = -np.array([(u - K.cx) * 1.0 / K.fx, 0.0, 1.0])  # base origin 1 m ahead, at column u
        img = np.zeros((480, 640, 3), np.uint8)
        draw_robot_base(img, T_base_camera, K, label)
        return np.nonzero(np.all(img == (255, 0, 255), axis=-1).any(axis=0))[0]

    edge = magenta_columns(640 - 12)
    left_of_mark = edge[edge < 640 - 12 - 9]
    assert len(left_of_mark) and np.ptp(left_of_mark) >= 0.9 * tw, (tw, edge.min(), edge.max())
    middle = magenta_columns(320)
    assert middle.max() >= 320 + 9 + 0.9 * tw


def test_label_of_a_grasp_at_the_right_edge_does_not_cover_it() -> None:
    """A grasp 12 px from the right edge: no room for its label on the right, so it goes left of the rectangle,
    whole and inside the image, instead of being pushed back over the grasp."""
    img = np.full((480, 640, 3), 200, np.uint8)
    g = Grasp2D((628.0, 200.0), 0.0, 16.0, 8.0, 0.96)
    taken: list[tuple[int, int, int, int]] = []
    draw_label(img, g, "#1 0.96", (40, 120, 255), taken)
    (x0, y0, x1, y1), = taken
    k = g.corners()
    assert x1 <= k[:, 0].min() and x0 >= 0, (taken, k)


def test_best_grasp_shows_on_an_object_of_its_own_colour() -> None:
    """The best grasp is blue; on a blue object it still shows, through its white halo."""
    blue = np.zeros((200, 200, 3), np.uint8)
    blue[:] = (40, 120, 255)
    out = draw_grasps(blue, pred=[Grasp2D((100.0, 100.0), 0.2, 40.0, 15.0, 0.9)], labels=False)
    white = np.all(out == 255, axis=-1)
    assert white.sum() > 100 and not white[:60].any()  # around the rectangle only


def test_legend_markdown_names_every_colour_in_words() -> None:
    """The recording's legend (markdown, no colour) says each line's colour in words; every colour role has words."""
    from gflab.viz.overlay import COLOUR_WORDS, GRASP_COLOURS, legend_lines, legend_markdown

    assert set(COLOUR_WORDS) == set(GRASP_COLOURS)
    lines = legend_lines(3, 0, 0.05, 0.07, rejected=["gripper collides"])
    md = legend_markdown(lines).splitlines()
    assert md[0] == "# Legend" and len(md) == 2 + len(lines)
    assert md[2] == "- **blue**: executed #1: object width 50.0 mm, jaw opening 70.0 mm", md[2]
    assert md[3].startswith("- **orange**: other candidates: 2") and md[4].startswith("- **grey**: rejected")
    assert md == [ln for ln in md if ln.isascii()]  # the viewer's fonts have no emoji (its headless renderer stops)
