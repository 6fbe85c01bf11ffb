"""Overlay pictures (gflab.viz): rank labels of nearby grasps stay readable; ground truth of every object shows."""

from __future__ import annotations

import numpy as np

from gflab.types import Grasp2D
from gflab.viz import _overlap, draw_grasps, draw_label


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
    one. With ``max_gt=30`` both objects get green rectangles (the first 30 alone would all be on the left one), and
    exactly ``max_gt`` of them are drawn."""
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
