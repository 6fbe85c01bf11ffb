"""Objects rebuilt from one RGB-D view for the replay of a real capture: a height map over the table, extruded down.

A cluster's visible points (base frame, the table plane is ``z = table_z``) are binned into square cells of
``cell_m`` on the table. Each occupied cell becomes a column from the table up to the cell's top (the 90th percentile
of its point heights): what the camera saw is kept, concavities included — a bowl's floor cells stay low while its
rim cells are tall, so the bowl stays open at the top; the unseen part under each visible surface is taken to be
solid down to the table (gravity: what stands on a table is supported from below). Small holes in the footprint
(cells without points surrounded by occupied ones: depth holes, self-occlusion) are closed with the lowest
neighbouring column, so a hole never becomes a tall pillar. Adjacent cells of a row with tops within
``merge_m`` are merged into one box, so a box-shaped object is a handful of PhysX shapes, not hundreds; each box spans
the points it was made from (never the whole cell: the footprint is not inflated by the grid).

Mass: the columns' volume times the nominal density, within the bounds of :mod:`gflab.sim.materials`.
"""

from __future__ import annotations

import numpy as np

from gflab.errors import GflabError

from gflab.sim.materials import MAX_MASS_KG, MIN_MASS_KG, NOMINAL_DENSITY, nominal_mass

MIN_BOX_M = 0.003
"""Thinnest box side, metres (a run of cells seen as one line of points)."""

MIN_OBJECT_HEIGHT_M = 0.005
"""Points lower than this above the table are table noise, not object, in a reconstruction, metres."""


def heightmap_boxes(points: np.ndarray, table_z: float = 0.0, cell_m: float = 0.01, merge_m: float = 0.005,
                    min_height_m: float = 0.004, grid_origin: np.ndarray | None = None,
                    blocked: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes ``(centre (3,), half extents (3,))`` (base frame, axis-aligned, metres) of a cluster's height map.

    Args:
        points: (M, 3) visible points of one object, base frame (z up, the table at ``table_z``).
        cell_m: cell size on the table.
        merge_m: neighbouring cells of a row whose tops differ by less than this become one box.
        min_height_m: columns lower than this above the table are left out (table noise).
        grid_origin: (2,) xy of the corner of cell (0, 0) of a grid shared with other objects (default: a grid of
            this cluster's own); every box then stays inside the cells that hold its points or filled holes (but for
            the thickening of a too thin box towards the object's middle).
        blocked: (X, Y) bool over that shared grid: cells that belong to another object, never filled as holes.
    """
    P = np.asarray(points, float).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    h = P[:, 2] - table_z
    P, h = P[h > min_height_m], h[h > min_height_m]
    if len(P) < 3:
        raise GflabError(f"a cluster needs at least 3 points above the table, got {len(P)}")
    if grid_origin is None:
        lo = P[:, :2].min(axis=0) - cell_m
        off = np.zeros(2, int)
    else:  # a window of the shared grid, one free cell around the points
        off = np.floor((P[:, :2].min(axis=0) - np.asarray(grid_origin, float)) / cell_m).astype(int) - 1
        lo = np.asarray(grid_origin, float) + off * cell_m
    ij = np.floor((P[:, :2] - lo) / cell_m).astype(int)
    shape = ij.max(axis=0) + 2
    taken = np.zeros(shape, bool)  # cells of other objects, in this window
    if blocked is not None:
        gi, gj = np.meshgrid(np.arange(shape[0]) + off[0], np.arange(shape[1]) + off[1], indexing="ij")
        inside = (gi >= 0) & (gj >= 0) & (gi < blocked.shape[0]) & (gj < blocked.shape[1])
        taken[inside] = blocked[gi[inside], gj[inside]]
    top = np.full(shape, np.nan)
    order = np.lexsort((h, ij[:, 1], ij[:, 0]))
    ij_s, h_s = ij[order], h[order]
    keys = ij_s[:, 0] * shape[1] + ij_s[:, 1]
    starts = np.flatnonzero(np.r_[True, np.diff(keys) != 0])
    ends = np.r_[starts[1:], len(keys)]
    xy_s = P[order, :2]
    cell_lo = np.full((*shape, 2), np.nan)
    cell_hi = np.full((*shape, 2), np.nan)
    for a, b in zip(starts, ends):
        ci, cj = ij_s[a, 0], ij_s[a, 1]
        top[ci, cj] = h_s[a + int(0.9 * (b - a - 1))]
        cell_lo[ci, cj] = xy_s[a:b].min(axis=0)
        cell_hi[ci, cj] = xy_s[a:b].max(axis=0)
    for _ in range(2):  # close small holes with the lowest neighbouring column
        hole = np.isnan(top)
        pad = np.pad(top, 1, constant_values=np.nan)
        neigh = np.stack([pad[1 + di:shape[0] + 1 + di, 1 + dj:shape[1] + 1 + dj]
                          for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj])
        count = np.sum(~np.isnan(neigh), axis=0)
        fill = hole & (count >= 5) & ~taken
        if not fill.any():
            break
        top[fill] = np.nanmin(np.where(np.isnan(neigh), np.inf, neigh), axis=0)[fill]
    centroid = P[:, :2].mean(axis=0)
    boxes: list[tuple[np.ndarray, np.ndarray]] = []
    for i in range(shape[0]):
        j = 0
        while j < shape[1]:
            if np.isnan(top[i, j]):
                j += 1
                continue
            k = j + 1
            while k < shape[1] and not np.isnan(top[i, k]) and abs(top[i, k] - top[i, j]) < merge_m:
                k += 1
            hz = float(np.max(top[i, j:k]))
            # the box spans the run's points (tight: never wider than what was seen), or its cells where a hole
            # was filled
            x0, y0 = lo + cell_m * np.array([i, j], float)
            grid_lo, grid_hi = np.array([x0, y0]), np.array([x0 + cell_m, y0 + cell_m * (k - j)])
            seen_lo, seen_hi = cell_lo[i, j:k], cell_hi[i, j:k]
            b_lo = np.where(np.isnan(seen_lo).all(axis=0), grid_lo, np.nanmin(seen_lo, axis=0)) if (
                ~np.isnan(seen_lo)).any() else grid_lo
            b_hi = np.where(np.isnan(seen_hi).all(axis=0), grid_hi, np.nanmax(seen_hi, axis=0)) if (
                ~np.isnan(seen_hi)).any() else grid_hi
            if np.isnan(seen_lo[0]).any():
                b_lo[1] = grid_lo[1]
            if np.isnan(seen_hi[-1]).any():
                b_hi[1] = grid_hi[1]
            need = MIN_BOX_M - (b_hi - b_lo)  # too thin a box: thicken it towards the object's middle
            inward = (b_lo + b_hi) / 2 < centroid
            b_hi = np.where((need > 0) & inward, b_hi + need, b_hi)
            b_lo = np.where((need > 0) & ~inward, b_lo - need, b_lo)
            half_xy = (b_hi - b_lo) / 2
            centre = np.array([*(b_lo + b_hi) / 2, table_z + hz / 2])
            boxes.append((centre, np.array([half_xy[0], half_xy[1], hz / 2])))
            j = k
    return boxes


def _with_hidden(points: np.ndarray, table_z: float, camera: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(visible (N, 3), hidden (K, 3)) finite points of one object; hidden: just behind the visible ones from
    ``camera`` (:func:`gflab.pointcloud.occlusion.hidden_points`), none without a camera."""
    P = np.asarray(points, float).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    if camera is None:
        return P, np.zeros((0, 3))
    from gflab.pointcloud.occlusion import hidden_points

    return P, hidden_points(P, np.array([0.0, 0.0, 1.0]), -table_z, camera=camera)


def object_boxes(points: np.ndarray, table_z: float = 0.0, camera: np.ndarray | None = None,
                 min_height_m: float = MIN_OBJECT_HEIGHT_M) -> list[tuple[np.ndarray, np.ndarray]]:
    """The reconstruction of one object on its own (:func:`heightmap_boxes`) from its visible points (base frame),
    covering also the space just behind them as seen from ``camera`` (3,)
    (:func:`gflab.pointcloud.occlusion.hidden_points`). In a scene of several objects use
    :func:`scene_object_boxes`, which keeps neighbours from overlapping."""
    P, H = _with_hidden(points, table_z, camera)
    return heightmap_boxes(np.concatenate([P, H]), table_z=table_z, min_height_m=min_height_m)


def scene_object_boxes(clusters: list[np.ndarray], table_z: float = 0.0, camera: np.ndarray | None = None,
                       min_height_m: float = MIN_OBJECT_HEIGHT_M, cell_m: float = 0.01,
                       names: list[str] | None = None) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """The reconstructions of all the objects of a scene, one list of boxes per cluster (same order) — the one model
    the replay of a real capture simulates and the planner checks the fingers against.

    Each object is :func:`object_boxes` (its visible points and the space just behind them), but all are built on one
    grid of ``cell_m`` cells on the table and every cell belongs to one object only: the one with most visible points
    in it, or, where no object was seen, the one whose hidden space reaches it with most points. An object keeps only
    its points in its own cells, so no two reconstructions overlap. (Where they did, PhysX pushed them apart from the
    first step and a still scene started to slide: touching objects and the hidden space behind one object reaching
    into its neighbour.) A cluster left with fewer than 3 points above the table in its own cells is built from all
    its visible points (logged).

    Raises:
        GflabError: a cluster without 3 finite points above the table (named by ``names`` when given).
    """
    import logging

    parts = [_with_hidden(c, table_z, camera) for c in clusters]
    above = [[X[np.asarray(X[:, 2] - table_z > min_height_m)] for X in vh] for vh in parts]
    for k, (v, _) in enumerate(above):
        if len(v) < 3:
            who = f"cluster {names[k]!r}" if names is not None else f"object {k}"
            raise GflabError(f"{who}: a cluster needs at least 3 points above the table, got {len(v)}")
    if not above:
        return []
    allxy = np.concatenate([X[:, :2] for vh in above for X in vh])
    origin = allxy.min(axis=0) - cell_m
    shape = tuple(np.floor((allxy.max(axis=0) - origin) / cell_m).astype(int) + 2)

    def cells(X: np.ndarray) -> np.ndarray:
        return np.floor((X[:, :2] - origin) / cell_m).astype(int)

    def counts(X: np.ndarray) -> np.ndarray:
        c = np.zeros(shape)
        if len(X):
            ij = cells(X)
            np.add.at(c, (ij[:, 0], ij[:, 1]), 1.0)
        return c

    seen = np.stack([counts(v) for v, _ in above])
    behind = np.stack([counts(h) for _, h in above])
    owner = np.where(seen.max(axis=0) > 0, seen.argmax(axis=0), np.where(behind.max(axis=0) > 0,
                                                                         behind.argmax(axis=0), -1))
    out = []
    for k, (v, h) in enumerate(above):
        X = np.concatenate([v, h])
        ij = cells(X)
        mine = X[owner[ij[:, 0], ij[:, 1]] == k]
        if len(mine) < 3:
            logging.getLogger(__name__).info("object %d: %d points in cells of its own; built from all its visible "
                                             "points", k, len(mine))
            out.append(heightmap_boxes(parts[k][0], table_z, cell_m, min_height_m=min_height_m))
            continue
        out.append(heightmap_boxes(mine, table_z, cell_m, min_height_m=min_height_m, grid_origin=origin,
                                   blocked=(owner >= 0) & (owner != k)))
    return out


def box_vertices(centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(8, 3) corners of an axis-aligned box."""
    s = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return np.asarray(centre, float) + s * np.asarray(half, float)


def reconstructed_mass(boxes: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Mass (kg) of a height-map reconstruction (:func:`gflab.sim.materials.nominal_mass` of its volume)."""
    return nominal_mass(float(sum(np.prod(2 * h) for _, h in boxes)))


__all__ = ["heightmap_boxes", "object_boxes", "scene_object_boxes", "MIN_OBJECT_HEIGHT_M", "box_vertices",
           "reconstructed_mass", "NOMINAL_DENSITY", "MIN_MASS_KG", "MAX_MASS_KG"]
