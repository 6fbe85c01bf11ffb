"""Overlay pictures (gflab.viz): rank labels of nearby grasps stay readable; ground truth of every object shows."""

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


def test_draw_grasps_draws_every_label() -> None:
    """The overlay holds a dark label plate for each of the ranked grasps and leaves the input untouched."""
    rgb = np.full((480, 640, 3), 200, np.uint8)
    grasps = [Grasp2D((300.0, 200.0), 0.3, 40.0, 15.0, 0.91), Grasp2D((302.0, 203.0), 0.35, 42.0, 15.0, 0.91)]
    out = draw_grasps(rgb, pred=grasps)
    assert (rgb == 200).all()
    plate = np.all(out == 20, axis=-1)
    rows = np.nonzero(plate.any(axis=1))[0]
    assert len(rows) and np.ptp(rows) >= 2 * 12, "two plates stacked, not one"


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
