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

Stacks: an object standing on another (:func:`stack_supports`) is extruded down to the top of the one below, not to
the table, and the one below reaches up under it (:func:`scene_object_pieces`), so a tower is several bodies and the
top one can be lifted off.

Walls: the container walls the wall filter keeps out of the objects (:func:`gflab.pointcloud.clusters.find_walls`)
are static boxes, one per straight piece (:func:`scene_walls`, :class:`WallBox`): obstacles of the planning scene
and heavy bodies of the replay, never graspable.

Mass: the columns' volume times the nominal density, within the bounds of :mod:`gflab.materials`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gflab.caching import content_cached, content_key
from gflab.errors import GflabError

from gflab.materials import MAX_MASS_KG, MIN_MASS_KG, NOMINAL_DENSITY, nominal_mass

if TYPE_CHECKING:  # pragma: no cover
    from gflab.pointcloud.plane import TablePlane
    from gflab.types import SceneGeometry

MIN_BOX_M = 0.003
"""Thinnest box side, metres (a run of cells seen as one line of points)."""

OUTLINE_TOLERANCE_M = 0.001
"""A column's outline is simplified to within this of the hull of its points, and left out (the column is its box)
where no corner of the box stands out of it by more, metres: PhysX and coal work per vertex."""

MIN_OBJECT_HEIGHT_M = 0.005
"""Points lower than this above the table are table noise, not object, in a reconstruction, metres."""


Box = tuple[np.ndarray, np.ndarray]
"""An axis-aligned box: ``(centre (3,), half extents (3,))``, base frame, metres."""

Piece = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]
"""A column of a height map: its bounding box ``(centre (3,), half extents (3,))`` and its outline on the table,
``(K, 2)`` xy (base frame, metres, counter-clockwise) or None where the column is the whole box: a vertical prism
from the box's bottom to its top (:func:`piece_vertices`)."""


def heightmap_boxes(points: np.ndarray, table_z: float = 0.0, cell_m: float = 0.01, merge_m: float = 0.005,
                    min_height_m: float = 0.004, grid_origin: np.ndarray | None = None,
                    blocked: np.ndarray | None = None, carries: np.ndarray | None = None,
                    reach_m: float = 0.10) -> list[Box]:
    """The bounding boxes of :func:`heightmap_pieces` (same arguments)."""
    return [(c, h) for c, h, _ in heightmap_pieces(points, table_z, cell_m, merge_m, min_height_m, grid_origin,
                                                   blocked, carries, reach_m)]


def heightmap_pieces(points: np.ndarray, table_z: float = 0.0, cell_m: float = 0.01, merge_m: float = 0.005,
                     min_height_m: float = 0.004, grid_origin: np.ndarray | None = None,
                     blocked: np.ndarray | None = None, carries: np.ndarray | None = None,
                     reach_m: float = 0.10) -> list[Piece]:
    """The columns (:data:`Piece`: bounding box and outline, base frame, metres) of a cluster's height map.

    Each column is a run of cells of one row with similar tops. Its bounding box spans the run's points (or its cells
    where a hole was filled); its outline is that box cut to the convex hull, in xy, of the object's points (and
    filled cells) in and around the run (the rows to either side, a cell beyond either end): where the object's edge
    runs askew to the grid (a can, a turned box) the box's corners stand out of what was seen by up to several
    millimetres, the outline does not; inside the object nothing is cut. The outline is simplified to within
    :data:`OUTLINE_TOLERANCE_M` and left out (None: the column is its box) where it would cut less; a thickened
    (too thin) box keeps its box.

    Args:
        points: (M, 3) visible points of one object, base frame (z up, the table at ``table_z``).
        cell_m: cell size on the table.
        merge_m: neighbouring cells of a row whose tops differ by less than this become one box.
        min_height_m: columns lower than this above the table are left out (table noise).
        grid_origin: (2,) xy of the corner of cell (0, 0) of a grid shared with other objects (default: a grid of
            this cluster's own); every box then stays inside the cells that hold its points or filled holes (but for
            the thickening of a too thin box towards the object's middle).
        blocked: (X, Y) bool over that shared grid: cells that belong to another object, never filled as holes.
        carries: (X, Y) float over that shared grid, NaN but under an object standing on this one: there the base
            height (above ``table_z``) of that object. No box of this object rises above it there; such cells
            this object has no points in (the object on top hides them) inside its own footprint (the hull of its
            cells) are filled from the neighbouring columns (the lowest, at most that height) however far in they
            lie, and its columns there that end less than ``reach_m`` below that height (their top hidden under an
            overhang) are raised to it, so the object below reaches up under the one it carries.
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
    ci, cj = ij_s[starts, 0], ij_s[starts, 1]  # per occupied cell: its 90th-percentile height, its points' xy box
    top[ci, cj] = h_s[starts + np.floor(0.9 * (ends - starts - 1)).astype(int)]
    cell_lo[ci, cj] = np.minimum.reduceat(xy_s, starts, axis=0)
    cell_hi[ci, cj] = np.maximum.reduceat(xy_s, starts, axis=0)
    cap = np.full(shape, np.nan)  # under an object this one carries: its base height
    if carries is not None and grid_origin is not None:
        gi, gj = np.meshgrid(np.arange(shape[0]) + off[0], np.arange(shape[1]) + off[1], indexing="ij")
        inside = (gi >= 0) & (gj >= 0) & (gi < carries.shape[0]) & (gj < carries.shape[1])
        cap[inside] = carries[gi[inside], gj[inside]]
    under = ~np.isnan(cap) & ~taken
    if under.any():  # fill only inside this object's own footprint (its occupied cells' hull), never its overhang
        from scipy.spatial import Delaunay, QhullError

        occ = np.argwhere(~np.isnan(top)).astype(float)
        try:
            tri = Delaunay(np.concatenate([occ + d for d in ((0, 0), (0, 1), (1, 0), (1, 1))]))
            cu = np.argwhere(under)
            under[cu[:, 0], cu[:, 1]] = tri.find_simplex(cu + 0.5) >= 0
        except QhullError:
            under[:] = False
    top = np.where(np.isnan(cap), top, np.minimum(top, cap))  # never above the base of what it carries (NaN stays)

    def neighbours(a: np.ndarray) -> np.ndarray:
        pad = np.pad(a, 1, constant_values=np.nan)
        return np.stack([pad[1 + di:shape[0] + 1 + di, 1 + dj:shape[1] + 1 + dj]
                         for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj])

    for _ in range(2):  # close small holes with the lowest neighbouring column
        neigh = neighbours(top)
        count = np.sum(~np.isnan(neigh), axis=0)
        fill = np.isnan(top) & (count >= 5) & ~taken & ~under
        if not fill.any():
            break
        top[fill] = np.nanmin(np.where(np.isnan(neigh), np.inf, neigh), axis=0)[fill]
    while True:  # under a carried object: fill inwards from the edge, never above its base
        neigh = neighbours(top)
        fill = np.isnan(top) & under & (np.sum(~np.isnan(neigh), axis=0) >= 1)
        if not fill.any():
            break
        top[fill] = np.minimum(np.nanmin(np.where(np.isnan(neigh), np.inf, neigh), axis=0), cap)[fill]
    # and up to its base where the top was hidden under it (an overhanging object hides the top of the one below)
    lift = ~np.isnan(top) & ~np.isnan(cap) & (top < cap) & (cap - top <= reach_m)
    top[lift] = cap[lift]
    centroid = P[:, :2].mean(axis=0)
    cell_pts = {(int(a), int(b)): (s0, e0) for a, b, s0, e0 in zip(ci, cj, starts, ends)}
    boxes: list[Box] = []
    runs: list[np.ndarray | None] = []
    rects: list[tuple[float, float, float, float]] = []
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
            if not np.isnan(cap[i, j:k]).all():  # a run under a carried object stays below its base
                hz = min(hz, float(np.nanmin(cap[i, j:k])))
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
            runs.append(None if (need > 0).any() else _run_points(i, j, k, cell_pts, top, xy_s, lo, cell_m))
            rects.append((*b_lo, *b_hi))
            boxes.append((centre, np.array([half_xy[0], half_xy[1], hz / 2])))
            j = k
    return [(c, h, o) for (c, h), o in zip(boxes, _run_outlines(runs, np.array(rects, float).reshape(-1, 4)))]


def _run_points(i: int, j: int, k: int, cell_pts: dict[tuple[int, int], tuple[int, int]], top: np.ndarray,
                xy: np.ndarray, lo: np.ndarray, cell_m: float) -> np.ndarray:
    """(M, 2) what the object covers around the run of cells ``(i, j..k-1)``: the points (``xy``, by the cell spans
    ``cell_pts``) of the run's cells and of the cells around it, and the squares of the filled ones among them
    (``top`` set, no points). The run's box cut to their hull loses only what stands out of the object at its edge,
    never the space between two rows of points inside it."""
    parts = []
    for ii in (i - 1, i, i + 1):
        if not 0 <= ii < top.shape[0]:
            continue
        for c in range(max(j - 1, 0), min(k + 1, top.shape[1])):
            span = cell_pts.get((ii, c))
            if span is not None:
                parts.append(xy[span[0]:span[1]])
            elif not np.isnan(top[ii, c]):
                x0, y0 = lo + cell_m * np.array([ii, c], float)
                parts.append(np.array([[x0, y0], [x0 + cell_m, y0], [x0, y0 + cell_m], [x0 + cell_m, y0 + cell_m]]))
    return np.concatenate(parts)


def _run_outlines(runs: list[np.ndarray | None], rects: np.ndarray) -> list[np.ndarray | None]:
    """The outline of each run (:data:`Piece`): its box (``rects`` (R, 4): x0, y0, x1, y1) cut to the convex hull of
    the points around it (``runs``, :func:`_run_points`; None: keep the box), simplified to within
    :data:`OUTLINE_TOLERANCE_M`; None where that is no polygon with an area, or where no corner of the box stands out
    of it by more than the tolerance. All runs at once (shapely's array functions)."""
    import shapely

    out: list[np.ndarray | None] = [None] * len(runs)
    use = [r for r, pts in enumerate(runs) if pts is not None and len(pts) >= 3]
    if not use:
        return out
    counts = [len(runs[r]) for r in use]
    hulls = shapely.convex_hull(shapely.multipoints(np.concatenate([runs[r] for r in use]),
                                                    indices=np.repeat(np.arange(len(use)), counts)))
    boxes = shapely.box(*rects[use].T)
    polys = shapely.simplify(shapely.intersection(hulls, boxes), OUTLINE_TOLERANCE_M)
    keep = ((shapely.get_type_id(polys) == 3) & (shapely.area(polys) >= MIN_BOX_M ** 2)
            & (shapely.hausdorff_distance(boxes, polys) > OUTLINE_TOLERANCE_M))
    for r, poly in zip(np.asarray(use)[keep], polys[keep]):
        ring = shapely.get_exterior_ring(poly)
        xy = shapely.get_coordinates(ring)[:-1]
        out[int(r)] = xy if shapely.is_ccw(ring) else xy[::-1]
    return out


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
    :func:`scene_object_pieces`, which keeps neighbours from overlapping."""
    P, H = _with_hidden(points, table_z, camera)
    return heightmap_boxes(np.concatenate([P, H]), table_z=table_z, min_height_m=min_height_m)


STACK_MIN_BASE_M = 0.02
"""An object whose lowest visible point is at least this high above the table may stand on another, metres."""


@content_cached()
def stack_supports(clusters: list[np.ndarray], table_z: float = 0.0, min_base_m: float = STACK_MIN_BASE_M,
                   overlap: float = 0.5, reach_m: float = 0.01, tol_m: float = 0.01
                   ) -> list[tuple[float, int | None]]:
    """What each object stands on: ``(base z, index of the cluster it stands on or None)`` per cluster (base frame,
    metres; ``base z = table_z`` and None for an object on the table).

    Object A (visible points, base frame) stands on object B when A's lowest visible point (2nd percentile of its
    heights) is at least ``min_base_m`` above the table, their footprints (convex hulls of the points in xy) overlap
    by at least ``overlap`` of the smaller one, and B has points within ``reach_m`` of A's footprint no higher than
    A's bottom + ``tol_m`` but next to none higher inside it (B is under A, not beside it rising past A's bottom).
    A's base is then where its sides end (its bottom) when they were seen (its points span at least ``tol_m`` in
    height; the top of B under an overhanging A may be hidden, and B is built up to it), or else the top of B there
    (90th percentile of those points' heights; seen from straight above only A's top shows). Of several candidates
    the highest is taken. An object whose lower part is only hidden (behind a taller one) has no such support and
    stands on the table, as before.
    """
    from scipy.spatial import ConvexHull, QhullError
    from shapely.geometry import MultiPoint, Polygon
    from shapely.prepared import prep

    P = [np.asarray(c, float).reshape(-1, 3) for c in clusters]
    P = [p[np.all(np.isfinite(p), axis=1)] for p in P]

    def footprint(p: np.ndarray):
        try:
            return Polygon(p[ConvexHull(p[:, :2]).vertices, :2]) if len(p) >= 3 else None
        except QhullError:
            return None

    feet = [footprint(p) for p in P]
    out: list[tuple[float, int | None]] = []
    for a, pa in enumerate(P):
        if len(pa) < 3 or feet[a] is None:
            out.append((table_z, None))
            continue
        bottom = float(np.percentile(pa[:, 2], 2)) - table_z
        sides_seen = float(np.percentile(pa[:, 2], 98)) - table_z - bottom >= tol_m
        best: tuple[float, int | None] = (table_z, None)
        if bottom >= min_base_m:
            near = prep(feet[a].buffer(reach_m))
            inner = prep(feet[a].buffer(-reach_m / 2)) if feet[a].buffer(-reach_m / 2).area > 0 else None
            for b, pb in enumerate(P):
                if b == a or feet[b] is None or len(pb) < 3:
                    continue
                small = min(feet[a].area, feet[b].area)
                if small <= 0 or feet[a].intersection(feet[b]).area < overlap * small:
                    continue
                hb = pb[:, 2] - table_z
                low = hb <= bottom + tol_m
                if low.sum() < 5:
                    continue
                cand = np.flatnonzero(low)
                at = cand[[near.contains(q) for q in MultiPoint(pb[cand, :2]).geoms]] if len(cand) else cand
                if len(at) < 5:
                    continue
                if inner is not None:
                    high = np.flatnonzero(hb > bottom + 1.5 * tol_m)
                    n_in = sum(inner.contains(q) for q in MultiPoint(pb[high, :2]).geoms) if len(high) else 0
                    if n_in > 0.1 * len(at):
                        continue  # B rises past A's bottom under A: beside or behind A, not under it
                top_b = float(np.percentile(hb[at], 90))
                if sides_seen:  # A's sides end where it stands: its own bottom (B's top may be hidden under it)
                    top_b = bottom
                top_b = min(top_b, bottom)
                if best[1] is None or top_b > best[0] - table_z:
                    best = (table_z + top_b, b)
        out.append(best)
    for a in range(len(out)):  # no cycles: follow each chain, cut it where it comes back
        seen, k = {a}, out[a][1]
        while k is not None:
            if k in seen:
                out[a] = (table_z, None)
                break
            seen.add(k)
            k = out[k][1]
    return out


def _levels(supports: list[tuple[float, int | None]]) -> list[int]:
    """How many objects stand under each one (0: on the table)."""
    lv = []
    for a in range(len(supports)):
        n, k = 0, supports[a][1]
        while k is not None:
            n, k = n + 1, supports[k][1]
        lv.append(n)
    return lv


@content_cached(ignore=("names",))
def scene_object_pieces(clusters: list[np.ndarray], table_z: float = 0.0, camera: np.ndarray | None = None,
                        min_height_m: float = MIN_OBJECT_HEIGHT_M, cell_m: float = 0.01,
                        names: list[str] | None = None,
                        supports: list[tuple[float, int | None]] | None = None) -> list[list[Piece]]:
    """The reconstructions of all the objects of a scene, one list of :data:`Piece` columns (a box and its outline,
    :func:`heightmap_pieces`) per cluster (same order) — the one model the replay of a real capture simulates and the
    planner checks the fingers against.

    Each object is :func:`object_boxes` (its visible points and the space just behind them), but all are built on one
    grid of ``cell_m`` cells on the table and every cell belongs to one object only: the one with most visible points
    in it, or, where no object was seen, the one whose hidden space reaches it with most points. An object keeps only
    its points in its own cells, so no two reconstructions overlap. (Where they did, PhysX pushed them apart from the
    first step and a still scene started to slide: touching objects and the hidden space behind one object reaching
    into its neighbour.) A cluster left with fewer than 3 points above the table in its own cells is built from all
    its visible points (logged).

    Stacks (``supports``, default :func:`stack_supports`): an object standing on another is built down to its base,
    the top of the one below, not to the table; the one below fills the cells under it that it has no points in
    (hidden by the one on top, inside its own footprint) up to that base. Cells are shared out among the objects
    of one storey (the same number of objects under them) only, so a tower is several bodies, one on the other; an
    upper object still keeps off the cells of a lower neighbour that is not under it and rises above its base.

    Raises:
        GflabError: a cluster without 3 finite points above the table (named by ``names`` when given).
    """
    import logging

    if supports is None:
        supports = stack_supports(clusters, table_z)
    base = [float(z) for z, _ in supports]
    level = _levels(supports)
    parts = [_with_hidden(c, table_z, camera) for c in clusters]
    above = [[X[np.asarray(X[:, 2] - base[k] > min_height_m)] for X in vh] for k, vh in enumerate(parts)]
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

    def top_grid(X: np.ndarray) -> np.ndarray:
        t = np.full(shape, -np.inf)
        if len(X):
            ij = cells(X)
            np.maximum.at(t, (ij[:, 0], ij[:, 1]), X[:, 2])
        return t

    seen = np.stack([counts(v) for v, _ in above])
    behind = np.stack([counts(h) for _, h in above])
    owners = {}  # per storey: the owner of each cell among the objects of that storey
    for lv in sorted(set(level)):
        ks = np.array([k for k in range(len(above)) if level[k] == lv])
        s_, b_ = seen[ks], behind[ks]
        owners[lv] = np.where(s_.max(axis=0) > 0, ks[s_.argmax(axis=0)],
                              np.where(b_.max(axis=0) > 0, ks[b_.argmax(axis=0)], -1))
    # the cells an upper object stands over, and its base, for the object under it
    carries = [np.full(shape, np.nan) for _ in above]
    for a, (_, b) in enumerate(supports):
        if b is not None:
            mine = owners[level[a]] == a
            carries[b][mine] = np.fmin(carries[b][mine], base[a] - table_z)
    tops = [top_grid(v) for v, _ in above]
    out = []
    for k, (v, h) in enumerate(above):
        X = np.concatenate([v, h])
        ij = cells(X)
        own = owners[level[k]]
        blocked = (own >= 0) & (own != k)
        if level[k] > 0:  # keep off lower neighbours (not under it) that rise above its base
            chain, j = set(), supports[k][1]
            while j is not None:
                chain.add(j)
                j = supports[j][1]
            for j in range(len(above)):
                if level[j] < level[k] and j not in chain:
                    blocked |= (owners[level[j]] == j) & (tops[j] > base[k] + min_height_m)
        mine = X[own[ij[:, 0], ij[:, 1]] == k]
        if len(mine) < 3:
            logging.getLogger(__name__).info("object %d: %d points in cells of its own; built from all its visible "
                                             "points", k, len(mine))
            out.append(heightmap_pieces(parts[k][0], base[k], cell_m, min_height_m=min_height_m))
            continue
        out.append(heightmap_pieces(mine, base[k], cell_m, min_height_m=min_height_m, grid_origin=origin,
                                    blocked=blocked, carries=carries[k] - (base[k] - table_z)))
    return out


WALL_MIN_THICKNESS_M = 0.02
"""Thinnest wall body, metres: a wall seen from inside is one face; its body is thickened outwards (away from the
table region) to this, so that it stands (and the fingers cannot pass behind a face of no thickness)."""

WALL_PIECE_M = 0.10
"""Longest wall body along the table's edge, metres: a tote's side is several bodies, each turned only a little by
the replay's pose perturbation (which moves every body, the walls too)."""

WALL_FACE_DEG = 20.0
"""A wall's face: its points' normals (in the table plane) within this angle of the face's mean normal, degrees."""

WALL_GAP_M = 0.03
"""A gap this wide across or along a wall's face separates two wall bodies, metres (two parallel walls, a door)."""

WALL_MASS_KG = 100.0
"""Mass of one wall body in the replay, kg: the replay knows only dynamic bodies, and a finger or an object pushing a
100 kg body does not move it."""


@dataclass(frozen=True, eq=False)
class WallBox:
    """One straight piece of a container wall, a static obstacle (base frame, metres): an oriented box of centre
    ``centre`` (3,), rotation ``R`` (3×3, columns: along the wall's face, the face's normal in the table plane
    (towards the side the camera saw), the table's normal; the first column's sign makes the frame right-handed)
    and half extents ``half`` (3,), from the table plane up to the wall's top."""

    name: str
    centre: np.ndarray
    R: np.ndarray
    half: np.ndarray

    def vertices(self) -> np.ndarray:
        """(8, 3) corners, base frame."""
        return box_vertices(np.zeros(3), self.half) @ self.R.T + self.centre


def wall_boxes(walls: list[np.ndarray], plane: "TablePlane", normals: list[np.ndarray],
               min_thickness_m: float = WALL_MIN_THICKNESS_M, piece_m: float = WALL_PIECE_M,
               face_deg: float = WALL_FACE_DEG, gap_m: float = WALL_GAP_M, min_points: int = 10) -> list[WallBox]:
    """Static boxes of the walls :func:`gflab.pointcloud.clusters.find_walls` found, each framed by a face of its own.

    Per wall (points (N, 3) and their normals (N, 3), oriented towards the camera, in the frame of ``plane``): the
    points whose normal leans less than 60° from the plane (a wall's faces, not its rim) are grouped by the direction
    of their normal in the plane, within ``face_deg`` of the most common one, then of the most common of the rest,
    and so on (:func:`_wall_faces`). A face's points are cut where they leave a gap of ``gap_m`` across or along it,
    and into pieces at most ``piece_m`` long; each piece is the box of its points in the face's frame (along it,
    across it, up), from the plane up to its highest point, at least ``min_thickness_m`` thick, grown behind the face
    the camera saw (a tote's wall seen from inside grows outwards, away from the tote). Names ``wall_0``,
    ``wall_1``, ... in order.

    A wall's own faces, not the sides of the support plane's hull: the hull's sides need not run along the walls (a
    tote standing on a larger table, a table seen at its corner), and a box framed by a side at 30-45° to the wall
    reached 4-10 cm into the tote."""
    n = np.asarray(plane.normal, float)
    axes = np.asarray(plane.axes, float)
    out: list[WallBox] = []
    for W, N in zip(walls, normals):
        W = np.asarray(W, float).reshape(-1, 3)
        N = np.asarray(N, float).reshape(-1, 3)
        uv, h = plane.to_plane_coords(W), plane.height(W)
        for m2, sel in _wall_faces(N @ axes.T, face_deg, min_points):
            e2 = np.array([-m2[1], m2[0]])
            along, across, up = uv[sel] @ e2, uv[sel] @ m2, h[sel]
            for part in _runs(across, along, gap_m, piece_m, min_points):
                top = float(up[part].max())
                if top <= 0:
                    continue
                c_hi = float(across[part].max())  # the seen face; the wall's body is behind it (-m2)
                c_lo = min(float(across[part].min()), c_hi - min_thickness_m)
                a_lo, a_hi = float(along[part].min()), float(along[part].max())
                e3, m3 = e2 @ axes, m2 @ axes
                R = np.stack([e3, m3, n], axis=1)
                if np.linalg.det(R) < 0:
                    R[:, 0] = -R[:, 0]
                mid_uv = e2 * (a_lo + a_hi) / 2 + m2 * (c_lo + c_hi) / 2
                centre = plane.origin + mid_uv @ axes + n * top / 2
                half = np.array([(a_hi - a_lo) / 2, (c_hi - c_lo) / 2, top / 2])
                out.append(WallBox(f"wall_{len(out)}", centre, R, half))
    return out


def _wall_faces(normals_uv: np.ndarray, face_deg: float, min_points: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The faces of one wall: ``[(m (2,) unit in-plane normal, selection (N,) bool)]``, largest first, from its points'
    normals in the plane's (u, v) (``normals_uv`` (N, 2)); a point whose normal leans 60° or more from the plane
    belongs to none."""
    length = np.linalg.norm(normals_uv, axis=1)
    free = length > np.sin(np.radians(30.0))
    ang = np.arctan2(normals_uv[:, 1], normals_uv[:, 0])
    faces = []
    while free.sum() >= min_points:
        bins = np.floor((ang[free] + np.pi) / np.radians(face_deg / 2)).astype(int)
        peak = np.bincount(bins).argmax()
        a0 = (peak + 0.5) * np.radians(face_deg / 2) - np.pi
        near = free & (np.abs(np.angle(np.exp(1j * (ang - a0)))) < np.radians(face_deg))
        mean = normals_uv[near].sum(axis=0)
        m2 = mean / max(float(np.linalg.norm(mean)), 1e-12)
        near = free & (normals_uv @ m2 > np.cos(np.radians(face_deg)) * length)
        if near.sum() < min_points:
            break
        faces.append((m2, near))
        free &= ~near
    return faces


def _runs(across: np.ndarray, along: np.ndarray, gap_m: float, piece_m: float, min_points: int) -> list[np.ndarray]:
    """Index arrays of one face's pieces: its points split where a gap of ``gap_m`` opens across the face (two
    parallel walls) or along it, each run cut into equal pieces at most ``piece_m`` long; pieces of fewer than
    ``min_points`` points are dropped."""
    out = []
    for layer in _split_at_gaps(np.arange(len(across)), across, gap_m):
        for run in _split_at_gaps(layer, along, gap_m):
            lo, hi = float(along[run].min()), float(along[run].max())
            cuts = np.linspace(lo, hi, max(1, int(np.ceil((hi - lo) / piece_m))) + 1)
            for j in range(len(cuts) - 1):
                part = run[(along[run] >= cuts[j]) & (along[run] <= cuts[j + 1])]
                if len(part) >= min_points:
                    out.append(part)
    return out


def _split_at_gaps(idx: np.ndarray, x: np.ndarray, gap: float) -> list[np.ndarray]:
    """``idx`` split into runs of ``x[idx]`` (sorted) wherever two neighbours are more than ``gap`` apart."""
    order = idx[np.argsort(x[idx], kind="stable")]
    breaks = np.flatnonzero(np.diff(x[order]) > gap) + 1
    return np.split(order, breaks)


_WALL_CACHE: dict[str, list[WallBox]] = {}


def scene_walls(geometry: "SceneGeometry") -> list[WallBox]:
    """The container walls of a captured scene as static boxes (base frame): what the wall filter of
    :func:`gflab.pointcloud.clusters.cluster_objects` left out of the objects, found again from the scene's cloud
    (``geometry.points``; its table plane; the scene cloud's normals, ``geometry.normals``, or without them normals
    estimated as the scene cloud does, towards ``geometry.camera_position``) by
    :func:`gflab.pointcloud.clusters.find_walls` — or the walls the scene cloud's clustering left out,
    ``geometry.walls``, when the geometry carries them —, less any point of an object, and boxed by
    :func:`wall_boxes`. Empty without a table. The same geometry gives the same walls (cached: the planner asks once
    per candidate)."""
    from gflab.pointcloud.clusters import find_walls
    from gflab.pointcloud.convert import estimate_normals, to_open3d
    from gflab.pointcloud.plane import plane_of

    P = np.asarray(geometry.points, np.float64).reshape(-1, 3)
    if geometry.table_normal is None or geometry.table_origin is None or len(P) < 3:
        return []
    n = np.asarray(geometry.table_normal, float)
    cam = None if geometry.camera_position is None else np.asarray(geometry.camera_position, float).reshape(3)
    objs = [np.asarray(o, float).reshape(-1, 3) for o in geometry.object_points]
    carried = None if geometry.walls is None else [np.asarray(w, np.int64).reshape(-1) for w in geometry.walls]
    key = content_key(P, n, np.asarray(geometry.table_origin, float), cam, objs, geometry.normals, carried)
    if key in _WALL_CACHE:
        return _WALL_CACHE[key]
    plane = plane_of(P, n, -float(n @ np.asarray(geometry.table_origin, float)),
                     camera_location=cam if cam is not None else P.mean(axis=0) + n)
    if geometry.normals is not None:
        normals = np.asarray(geometry.normals, np.float64).reshape(-1, 3)
    else:
        normals = np.asarray(estimate_normals(to_open3d(P), camera_location=cam if cam is not None
                                              else P.mean(axis=0) + n).normals)
    walls = find_walls(P, plane, normals=normals) if carried is None else carried
    if objs and walls:
        from scipy.spatial import cKDTree

        tree = cKDTree(np.concatenate(objs))
        walls = [w[tree.query(P[w], distance_upper_bound=1e-6)[0] > 1e-6] for w in walls]
    kept = [w for w in walls if len(w) >= 10]
    boxes = wall_boxes([P[w] for w in kept], plane, [normals[w] for w in kept])
    if len(_WALL_CACHE) > 8:
        _WALL_CACHE.clear()
    _WALL_CACHE[key] = boxes
    return boxes


def box_vertices(centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(8, 3) corners of an axis-aligned box."""
    s = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return np.asarray(centre, float) + s * np.asarray(half, float)


def piece_vertices(centre: np.ndarray, half: np.ndarray, outline: np.ndarray | None = None) -> np.ndarray:
    """Corners of a height-map column (:data:`Piece`): the outline (K, 2) at the box's bottom and top, (2K, 3); the
    box's 8 corners (:func:`box_vertices`) without an outline."""
    if outline is None:
        return box_vertices(centre, half)
    o = np.asarray(outline, float).reshape(-1, 2)
    z0, z1 = float(centre[2] - half[2]), float(centre[2] + half[2])
    return np.concatenate([np.column_stack([o, np.full(len(o), z0)]), np.column_stack([o, np.full(len(o), z1)])])


def outline_area(outline: np.ndarray) -> float:
    """Area (m²) of a polygon (K, 2), either orientation (the shoelace formula)."""
    x, y = np.asarray(outline, float).reshape(-1, 2).T
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def piece_volume(centre: np.ndarray, half: np.ndarray, outline: np.ndarray | None = None) -> float:
    """Volume of a height-map column (:data:`Piece`), m³: its outline's area (the box's without one) × its height."""
    if outline is None:
        return float(np.prod(2 * np.asarray(half, float)))
    return outline_area(outline) * 2 * float(half[2])


def reconstructed_mass(pieces: list[Box] | list[Piece]) -> float:
    """Mass (kg) of a height-map reconstruction (:func:`gflab.materials.nominal_mass` of its volume): boxes
    ``(centre, half)`` or columns ``(centre, half, outline)``."""
    return nominal_mass(float(sum(piece_volume(*p) for p in pieces)))


__all__ = ["heightmap_boxes", "heightmap_pieces", "object_boxes", "scene_object_pieces",
           "Box", "Piece", "piece_vertices", "piece_volume", "outline_area", "stack_supports", "MIN_OBJECT_HEIGHT_M",
           "STACK_MIN_BASE_M", "box_vertices", "WallBox", "wall_boxes", "scene_walls", "WALL_MASS_KG",
           "WALL_MIN_THICKNESS_M", "WALL_PIECE_M", "WALL_FACE_DEG", "WALL_GAP_M",
           "reconstructed_mass", "NOMINAL_DENSITY", "MIN_MASS_KG", "MAX_MASS_KG"]
