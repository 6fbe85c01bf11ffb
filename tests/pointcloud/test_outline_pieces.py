"""Height-map columns follow the outline of what was seen (gflab.pointcloud.reconstruct.heightmap_pieces), and the
simulator takes them as they are (gflab.sim.scene)."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.pointcloud.reconstruct import (MIN_BOX_M, OUTLINE_TOLERANCE_M, box_vertices, heightmap_boxes,
                                          heightmap_pieces, piece_vertices, piece_volume, reconstructed_mass)


def can_points(r: float = 0.026, h: float = 0.12, step: float = 0.004, centre=(0.3, 0.05)) -> np.ndarray:
    """What a camera above and in front sees of a can: its top disc and the front half of its side."""
    g = np.arange(-r, r + 1e-9, step)
    X, Y = np.meshgrid(g, g)
    top = np.c_[X.ravel(), Y.ravel()][np.hypot(X, Y).ravel() <= r]
    top = np.c_[top, np.full(len(top), h)]
    a = np.linspace(np.pi, 2 * np.pi, 40)
    z = np.arange(0.01, h, step)
    A, Z = np.meshgrid(a, z)
    side = np.c_[r * np.cos(A).ravel(), r * np.sin(A).ravel(), Z.ravel()]
    return np.concatenate([top, side]) + np.array([*centre, 0.0])


def test_columns_of_a_can_stay_within_its_outline():
    """A 52 mm can on the 1 cm grid: the boxes' corners stand several millimetres out of the can, the columns'
    outlines at most the tolerance (a column a few millimetres across, too small for an outline, at most 2.5 mm); the
    columns' volume is below the can's by at most 15 % (the boxes' is more)."""
    r, h, c = 0.026, 0.12, np.array([0.3, 0.05])
    P = can_points(r, h, step=0.001, centre=tuple(c))  # dense: rows of points 1 mm apart (no gaps between rows)
    pieces = heightmap_pieces(P)
    boxes = heightmap_boxes(P)
    assert len(pieces) == len(boxes)
    for (cp, hp, _), (cb, hb) in zip(pieces, boxes):
        np.testing.assert_array_equal(cp, cb)
        np.testing.assert_array_equal(hp, hb)
    def out(v: np.ndarray) -> float:
        return float(np.hypot(*(v[:, :2] - c).T).max() - r)

    assert max(out(box_vertices(cb, hb)) for cb, hb in boxes) > 0.004
    wide = [p for p in pieces if min(p[1][:2]) * 2 >= 2 * MIN_BOX_M]  # a smaller one may stay its box (see below)
    assert max(out(piece_vertices(*p)) for p in wide) <= OUTLINE_TOLERANCE_M + 1e-9
    assert max(out(piece_vertices(*p)) for p in pieces) <= 0.0025
    assert sum(o is not None for _, _, o in pieces) >= len(pieces) // 2  # most columns cut at the edge
    true = np.pi * r ** 2 * h
    vol = sum(piece_volume(*p) for p in pieces)
    assert 0.85 * true < vol < true  # rows of points 1 mm apart leave 1 mm between the rows' columns
    assert sum(piece_volume(cb, hb) for cb, hb in boxes) > vol
    assert reconstructed_mass(pieces) <= reconstructed_mass(boxes)


def test_an_aligned_box_is_all_boxes():
    """A box's top square to the grid, seen as a lattice of points to its edges: every column is its box (no
    outline); turned by 30°, the columns at its edges are cut."""
    X, Y = np.meshgrid(np.arange(0.0, 0.0401, 0.002), np.arange(-0.02, 0.0201, 0.002))
    top = np.c_[X.ravel() + 0.10, Y.ravel(), np.full(X.size, 0.05)]
    assert all(o is None for _, _, o in heightmap_pieces(top))
    a = np.radians(30)
    turned = top.copy()
    turned[:, :2] = (top[:, :2] - [0.12, 0.0]) @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) + [0.12, 0]
    assert sum(o is not None for _, _, o in heightmap_pieces(turned)) >= 4


def test_prism_vertices_volume_and_mesh():
    """A hexagonal column: its vertices, its volume (closed form = the hull's), the simulator's mesh of it
    (watertight, the same volume) and its PhysX volume."""
    import trimesh

    from gflab.sim.scene import _is_prism, _piece_volume, pieces_mesh

    t = np.linspace(0.0, 2 * np.pi, 7)[:-1]
    outline = np.c_[np.cos(t), np.sin(t)] * 0.03 + [0.1, 0.2]
    centre, half = np.array([0.1, 0.2, 0.05]), np.array([0.03, 0.03, 0.05])
    v = piece_vertices(centre, half, outline)
    assert v.shape == (12, 3) and _is_prism(v) and not _is_prism(v[::-1])
    hull = trimesh.convex.convex_hull(v).volume
    assert piece_volume(centre, half, outline) == pytest.approx(hull, rel=1e-9)
    assert _piece_volume(v) == pytest.approx(hull, rel=1e-9)
    box = box_vertices(np.array([0.3, 0.0, 0.05]), np.array([0.01, 0.02, 0.05]))
    m = pieces_mesh([v, box])
    assert m.is_watertight and m.volume == pytest.approx(hull + 0.02 * 0.04 * 0.1, rel=1e-9)
