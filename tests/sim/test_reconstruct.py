"""Objects rebuilt from one view (gflab.sim.reconstruct): concavities kept, footprint not inflated, masses bounded."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.sim.objects import objects_from_clusters, table_height
from gflab.sim.reconstruct import MAX_MASS_KG, MIN_MASS_KG, heightmap_boxes
from gflab.sim.scene import convex_pieces
from gflab.types import SceneGeometry


def bowl_points(r_out: float = 0.07, wall: float = 0.006, depth: float = 0.05, floor: float = 0.008,
                step: float = 0.004) -> np.ndarray:
    """The surface a camera above sees of a cylindrical bowl: the rim ring at ``depth`` and the floor inside."""
    g = np.arange(-r_out, r_out + 1e-9, step)
    X, Y = np.meshgrid(g, g)
    R = np.hypot(X, Y)
    rim = (R <= r_out) & (R >= r_out - wall)
    inner = R < r_out - wall
    Z = np.where(rim, depth, floor)
    keep = rim | inner
    return np.stack([X[keep], Y[keep], Z[keep]], axis=1) + np.array([0.3, 0.0, 0.0])


def _inside_any(p: np.ndarray, pieces: list[np.ndarray]) -> bool:
    from scipy.spatial import Delaunay

    return any(Delaunay(v).find_simplex(p[None])[0] >= 0 for v in pieces)


def test_bowl_keeps_its_cavity():
    (bowl,) = objects_from_clusters([bowl_points()], names=["bowl"])
    pieces = [v + bowl.T_base_object[:3, 3] for v in convex_pieces(bowl)]
    assert not _inside_any(np.array([0.3, 0.0, 0.03]), pieces)  # inside the cavity: free space
    assert _inside_any(np.array([0.3 + 0.065, 0.0, 0.03]), pieces)  # inside the wall: solid
    assert _inside_any(np.array([0.3, 0.0, 0.004]), pieces)  # the floor
    assert MIN_MASS_KG <= bowl.mass <= MAX_MASS_KG


def test_box_footprint_is_not_inflated():
    rng = np.random.default_rng(0)
    top = np.c_[rng.uniform(0.10, 0.14, 400), rng.uniform(-0.02, 0.02, 400), np.full(400, 0.05)]
    boxes = heightmap_boxes(top)
    lo = np.min([c - h for c, h in boxes], axis=0)
    hi = np.max([c + h for c, h in boxes], axis=0)
    np.testing.assert_allclose(lo[:2], top[:, :2].min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hi[:2], top[:, :2].max(axis=0), atol=1e-9)
    assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(0.05)
    assert len(boxes) <= 6  # rows of equal height merge into a few boxes


def test_table_at_the_planes_height():
    g = SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3)), np.array([0.0, 0.0, 1.0]), np.array([0.3, 0.0, 0.12]))
    assert table_height(g) == pytest.approx(0.12)
    tilted = SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3)), np.array([0.3, 0.0, 0.95]), np.array([0, 0, 0.1]))
    assert table_height(tilted) == 0.0
    (obj,) = objects_from_clusters([bowl_points() + [0, 0, 0.12]], table_z=0.12)
    assert min(float((v + obj.T_base_object[:3, 3])[:, 2].min()) for v in convex_pieces(obj)) == pytest.approx(0.12)
