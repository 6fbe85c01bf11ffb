"""The rectangle metric on hand-computed cases."""

import math

import pytest

from gflab.grasp.metric import angle_difference, grasp_iou, grasp_matches
from gflab.types import Grasp2D


def test_identical_match():
    g = Grasp2D((100, 100), 0.3, 40, 20)
    assert grasp_iou(g, g) == pytest.approx(1.0)
    assert grasp_matches(g, [g])


@pytest.mark.parametrize("mode", ["polygon", "raster"])
def test_angle_threshold_29_vs_31(mode):
    gt = Grasp2D((100, 100), 0.0, 40, 40)  # a square: IoU stays high under rotation
    assert grasp_matches(Grasp2D((100, 100), math.radians(29), 40, 40), [gt], mode=mode)
    assert not grasp_matches(Grasp2D((100, 100), math.radians(31), 40, 40), [gt], mode=mode)


def test_theta_and_theta_plus_pi_equal():
    a = Grasp2D((50, 50), math.radians(80), 40, 20)
    b = Grasp2D((50, 50), math.radians(80) - math.pi, 40, 20)
    assert angle_difference(math.radians(89), math.radians(-89)) == pytest.approx(math.radians(2))
    assert grasp_iou(a, b) == pytest.approx(1.0)
    assert grasp_matches(a, [b])


@pytest.mark.parametrize("mode,tol", [("polygon", 1e-9), ("raster", 0.03)])
def test_half_overlap_known_iou(mode, tol):
    a = Grasp2D((100, 100), 0.0, 40, 20)
    b = Grasp2D((120, 100), 0.0, 40, 20)  # shifted by half the width: intersection 20x20, union 1200
    assert grasp_iou(a, b, mode) == pytest.approx(400 / 1200, abs=tol)
    c = Grasp2D((130, 100), 0.0, 40, 20)  # intersection 10x20 = 200, union 1400 -> 0.143 < 0.25
    assert not grasp_matches(c, [a], mode=mode)
    assert grasp_matches(b, [a], mode=mode)


def test_matches_any_of_several():
    gts = [Grasp2D((10, 10), 0.0, 20, 10), Grasp2D((200, 200), 1.0, 30, 15)]
    assert grasp_matches(Grasp2D((201, 199), 1.1, 30, 15), gts)
    assert not grasp_matches(Grasp2D((100, 100), 1.0, 30, 15), gts)
    assert not grasp_matches(Grasp2D((100, 100), 1.0, 30, 15), [])


def test_jacquard_and_cornell_round_trips():
    g = Grasp2D.from_jacquard_row("484.93844;447.51258;-4.74;54.0;28.2975")
    assert g.center == pytest.approx((484.93844, 447.51258))
    assert math.degrees(g.angle) == pytest.approx(-4.74)
    g2 = Grasp2D.from_jacquard_row(g.to_jacquard_row())
    assert g2.center == pytest.approx(g.center, abs=0.01) and g2.angle == pytest.approx(g.angle, abs=1e-3)
    c = Grasp2D((30, 40), 0.7, 50, 12)
    c2 = Grasp2D.from_cornell_corners(c.to_cornell_corners())
    assert c2.center == pytest.approx(c.center) and c2.width == pytest.approx(50)
    assert c2.jaw == pytest.approx(12) and angle_difference(c2.angle, c.angle) < 1e-9
    # corners: the opening edge has length w, the jaw edge length h
    k = c.corners()
    assert math.dist(k[0], k[1]) == pytest.approx(50) and math.dist(k[1], k[2]) == pytest.approx(12)
    with pytest.raises(ValueError):
        Grasp2D.from_jacquard_row("1;2;3")
