"""Synthetic RGB-D capture folders (gflab's capture format) with full ground truth.

The world frame of a capture scene *is* the robot base frame: z up, the table top is z = 0 and the RM65-B
base stands on the table at the origin, x pointing towards the objects. Objects rest in stable poses
0.25–0.38 m from the base axis (|y| ≤ 0.12 m), inside the arm's top-down reach band (0.20–0.42 m), and an
oblique RealSense D435i-like camera (640×480, fx≈fy≈615) looks at them from 0.5–0.7 m, from the side
opposite or beside the robot.

Two kinds of scene (:data:`CAPTURE_KINDS`): ``standard`` (1–8 objects apart from one another on the table, the count
chosen by the caller) and ``dense`` (8–20 objects drawn by the seed, touching allowed, lying and standing, one to three
small objects resting on bigger ones, on the table, inside a walled tote or on a small table with the floor 70 cm
below it: :func:`dense_layout`, :class:`gflab.data.synth.scene.Support`).

Folder written by :func:`make_capture_scene`::

    color.png      8-bit RGB 640×480
    depth.png      uint16, depth_scale 1000 (mm), 0 = invalid; D435i-like noise and holes unless noise=False
    camera.json    {width, height, fx, fy, cx, cy, depth_scale, T_base_camera (4×4), device}
    scene.json     ground truth: objects (id, source, mesh file, scale, T_base_object, mass), table plane,
                   reference antipodal grasps per object (base frame), how it was made; dense scenes also
                   ``scene_kind``, each object's ``rests_on`` (the index of the object it stands on, or null) and
                   ``support`` (kind, region, ground height, the static boxes of a tote or a small table)
    mask.png       uint8 instance map: 0 = table, k = scene.json objects[k-1]
    meshes/<id>.obj  each object's mesh in its own frame, metres (already scaled: apply T_base_object only)
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from gflab.errors import DatasetError
from gflab.materials import nominal_mass

REACH_BAND = (0.20, 0.42)
PLACE_BAND = (0.25, 0.38)

CaptureKind = Literal["standard", "dense"]
#: The kinds of capture scene: ``standard`` (1–8 objects, the caller's count) and ``dense`` (see the module docstring).
CAPTURE_KINDS: tuple[str, ...] = get_args(CaptureKind)
#: Objects in a dense scene (both ends included), stacks of two in it, and the share of each support.
DENSE_OBJECTS = (8, 20)
DENSE_STACKS = (1, 3)
DENSE_SUPPORTS = {"table": 0.4, "tote": 0.3, "small table": 0.3}
#: Largest extents (m) of a dense scene's objects: those meant to carry another, the others on the support (the
#: largest shrinking from 7.5 cm with 8 objects to 5.5 cm with 20, so that they fit the standard scenes' area), the
#: small ones resting on a bigger one.
DENSE_SCALES = {"base": (0.06, 0.09), "floor": (0.035, 0.075), "top": (0.025, 0.045)}


def make_capture_scene(out_dir: Path, seed: int, split: str = "test", n_objects: int | None = None,
                       noise: bool = True, min_grasps: int = 5, pool: list[str] | None = None,
                       kind: str = "standard") -> Path:
    """Write a synthetic capture folder ``out_dir`` (replaced if it exists) and return its path.

    Args:
        out_dir: the capture folder to create.
        seed: everything (objects, poses, looks, camera, noise) follows from it.
        split: object split the objects come from (``test`` = objects unseen in training).
        n_objects: objects on the table of a ``standard`` scene (1..8, default 3); a ``dense`` scene draws its own
            count and refuses one.
        noise: D435i-like depth noise/holes and RGB sensor noise (False: perfect depth).
        min_grasps: objects with fewer reference antipodal grasps are swapped for others (standard); a dense layout
            needs three objects with that many (its other objects may be hemmed in).
        pool: the object ids to draw from instead of the split's (e.g. :func:`gflab.data.synth.objects.user_objects`
            of a folder of meshes; ``split`` is then only a label, "user").
        kind: ``standard`` or ``dense`` (:data:`CAPTURE_KINDS`); a seed's dense scene has its own random stream.

    Raises:
        DatasetError: bad split/count/kind, or no valid layout was found.
    """
    from . import labels as Lb
    from .objects import list_objects

    if split not in SPLIT_CODES:
        raise DatasetError(f"capture split {split!r}: use {', '.join(SPLIT_CODES)}")
    if kind not in CAPTURE_KINDS:
        raise DatasetError(f"capture kind {kind!r}: use {' or '.join(CAPTURE_KINDS)}")
    if kind == "dense":
        if n_objects is not None:
            raise DatasetError(f"n_objects={n_objects}: a dense scene draws its own count "
                               f"({DENSE_OBJECTS[0]}-{DENSE_OBJECTS[1]} objects)")
        return _make_dense_capture(Path(out_dir), int(seed), split, noise, min_grasps, pool)
    n_objects = 3 if n_objects is None else n_objects
    if not 1 <= n_objects <= 8:
        raise DatasetError(f"n_objects={n_objects}: use 1..8")
    out_dir = Path(out_dir)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xCA97, SPLIT_CODES[split]]))
    pool = list(pool) if pool is not None else list_objects(split)
    if len(pool) < n_objects:
        raise DatasetError(f"n_objects={n_objects}: the object set has only {len(pool)} objects")
    spec = Lb.LabelGripper.for_robot()  # reference grasps for the robot's own gripper
    layout = _layout(rng, pool, n_objects, spec, min_grasps)
    if layout is None:
        raise DatasetError(f"{out_dir}: no valid capture layout for seed {seed}")
    scene, rs, grasps = layout
    view = _camera_view(rng, scene, rs, noise)
    if view is None:
        raise DatasetError(f"{out_dir}: no camera pose sees every object (seed {seed})")
    made_by = (f"gflab.data.synth.captures.make_capture_scene(out_dir, seed={int(seed)}, split={split!r}, "
               f"n_objects={n_objects}, noise={bool(noise)})")
    header = {"kind": "gflab synthetic capture", "seed": int(seed), "split": split, "noise": bool(noise)}
    return _swap_in(out_dir, lambda tmp: _write_capture_folder(tmp, rng, scene, grasps, view, noise, spec, header,
                                                               made_by))


def _swap_in(out_dir: Path, write) -> Path:
    """Write a capture folder with ``write(tmp)`` into a temporary sibling and rename it to ``out_dir`` (replaced)."""
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    write(tmp)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    os.replace(tmp, out_dir)
    return out_dir


#: The object sets a capture scene draws from, each with its own random stream (a scene of one set and seed never
#: repeats another set's scene).
SPLIT_CODES = {"train": 1, "test": 2, "all": 3, "user": 4, "test-dev": 5, "test-report": 6}


def _placement(n_objects: int) -> tuple[tuple[float, float], tuple[float, float], float]:
    """(half extent of the placement area in x and y, object size range, largest |y| of a centre), metres. Up to 5
    objects: a 14 × 24 cm area and 4.5–11 cm objects; more: the area spans ±20 cm across the reach band and the
    objects are 4–7.5 cm, so that 6–8 objects with 2 cm gaps fit (at most a few layout tries)."""
    if n_objects <= 5:
        return (0.07, 0.12), (0.045, 0.11), 0.12
    return (0.07, 0.20), (0.04, 0.075), 0.20


def _in_band(o: Any, max_abs_y: float = 0.12) -> bool:
    """Whether a placed object lies where the robot standing at the base origin reaches it top-down."""
    v = o.world_vertices()[:, :2]
    r = np.hypot(v[:, 0], v[:, 1])
    c = o.T_world_object[:2, 3]
    return bool(PLACE_BAND[0] <= math.hypot(*c) <= PLACE_BAND[1] and abs(c[1]) <= max_abs_y
                and r.min() >= REACH_BAND[0] - 0.02 and r.max() <= REACH_BAND[1] + 0.03 and c[0] > 0)


def _layout(rng: np.random.Generator, pool: list[str], n_objects: int, spec: Any,
            min_grasps: int) -> tuple[Any, Any, list[Any]] | None:
    """(scene, ray scene, reference grasps per object) of a layout of ``n_objects`` objects of ``pool`` in the
    reach band, each with at least ``min_grasps`` reference grasps (ungraspable ones swapped for others); None when
    30 tries found none (a set with no spare object keeps its last layout)."""
    from . import labels as Lb
    from . import render as R
    from . import scene as S

    half_extent, scales, max_abs_y = _placement(n_objects)
    chosen = [str(x) for x in rng.choice(pool, size=n_objects, replace=False)]
    last = None  # a small object set's last layout, kept although an object has too few grasps
    for _ in range(30):
        placed = S.arrange_objects(rng, chosen, center=(0.315, 0.0), half_extent=half_extent, gap=0.02,
                                   scale_range=scales, accept=lambda o: _in_band(o, max_abs_y))
        if len(placed) < n_objects:
            chosen = [str(x) for x in rng.choice(pool, size=n_objects, replace=False)]
            continue
        scene = S.make_table_scene(rng, placed)
        rs = R.build_raycasting_scene(scene)
        grasps = [Lb.antipodal_grasps(scene, k, rng, spec, rs_world=rs) for k in range(n_objects)]
        bad = [k for k, g in enumerate(grasps) if len(g) < min_grasps]
        if not bad:
            return scene, rs, grasps
        spare = [p for p in pool if p not in chosen]
        if not spare:  # a small object set: try another layout of the same objects
            last = (scene, rs, grasps)
            continue
        last = None
        for k in bad:  # swap ungraspable objects for other ones, never one already in the scene
            pick = str(rng.choice(spare))
            if pick in chosen:  # drawn for an earlier swap: another spare (the scenes without such a draw unchanged)
                rest = [p for p in spare if p not in chosen]
                if not rest:  # no spare left: keep this object (the next layout tries again), never a second copy
                    continue
                pick = str(rng.choice(rest))
            chosen[k] = pick
    return last


def _camera_view(rng: np.random.Generator, scene: Any, rs: Any, noise: bool) -> tuple[Any, Any] | None:
    """(camera, render) of an oblique camera that sees every object's centre unoccluded (with more than 5 objects:
    its centre or 400 of its pixels); None after 50 tries."""
    from . import render as R
    from . import scene as S

    centroid = np.mean([o.T_world_object[:3, 3] for o in scene.objects], axis=0)
    target = np.array([centroid[0], centroid[1], 0.02])
    for _ in range(50):
        cam = S.oblique_camera(rng, target, azimuth_deg=(-80.0, 80.0))
        ids = object_ids(scene, cam, rs)  # the instance map the render would give, without shading it
        uv, z = cam.project_world(np.array([o.T_world_object[:3, 3] for o in scene.objects]))
        k = cam.intrinsics
        ok = True
        for i, (p, zi) in enumerate(zip(uv, z)):
            u, v = int(round(p[0])), int(round(p[1]))
            if not (zi > 0 and 0 <= u < k.width and 0 <= v < k.height and ids[v, u] == i + 1):
                # more than 5 objects: one hiding another's centre is fine while 400 of its pixels show
                ok = ok and len(scene.objects) > 5 and int((ids == i + 1).sum()) >= 400
        if ok:
            return cam, R.render_open3d(scene, cam, rng, noise=noise, rs=rs)
        skip_render(rng, cam, noise)
    return None


def object_ids(scene: Any, cam: Any, rs: Any) -> np.ndarray:
    """(H, W) int32 instance map of ``scene`` seen by ``cam`` (0 = no object, k = ``scene.objects[k-1]``), ray cast
    as :func:`gflab.data.synth.render.render_open3d` casts it (the same rays, the same ids), without shading."""
    from . import render as R

    k = cam.intrinsics
    origin, dirs = R.camera_rays(cam)
    h = rs.cast(origin, dirs, nthreads=1)
    n_obj = len(scene.objects)
    return np.where(np.isfinite(h["t"]) & (h["gid"] < n_obj), h["gid"] + 1, 0).astype(np.int32).reshape(
        k.height, k.width)


def skip_render(rng: np.random.Generator, cam: Any, noise: bool) -> None:
    """Draw from ``rng`` what a render of ``cam`` draws (:func:`gflab.data.synth.render.finish_rgb`'s exposure,
    blur and sensor noise), so a camera rejected without rendering leaves the stream where a render would (the
    scenes stay those made when every try was rendered)."""
    k = cam.intrinsics
    rng.uniform(0.9, 1.15)
    rng.uniform(0.3, 0.7)
    if noise:
        rng.normal(0, rng.uniform(0.004, 0.015), (k.height, k.width, 3))


# --- dense scenes -----------------------------------------------------------------------------------------

@dataclass
class DenseLayout:
    """A dense scene ready to be seen.

    Attributes:
        scene: the :class:`~gflab.data.synth.scene.TableScene`, its support in ``scene.extra["support"]``.
        rs: its ray scene (:func:`build_ray_scene`: the objects, then the support's surfaces).
        grasps: per object, its reference grasps (:class:`~gflab.data.synth.labels.Grasps3D`, world frame).
        rests_on: per object, the index of the object it stands on, or None (it stands on the support).
    """

    scene: Any
    rs: Any
    grasps: list[Any]
    rests_on: list[int | None]


def dense_layout(rng: np.random.Generator, pool: list[str], spec: Any, min_grasps: int = 5, min_graspable: int = 3,
                 center: tuple[float, float] = (0.315, 0.0)) -> DenseLayout | None:
    """A dense scene of ``pool``'s objects around ``center`` (world = base xy, metres), drawn from ``rng``.

    The seed draws the support (:data:`DENSE_SUPPORTS`: the table, a tote, a small table;
    :func:`gflab.data.synth.scene.make_support`), the count (:data:`DENSE_OBJECTS`) and the stacks of two
    (:data:`DENSE_STACKS`). Objects are laid as the standard scenes of more than 5 objects are (centres within ±7 cm
    × ±20 cm of ``center`` in the reach band) but with gaps of 0–1 cm (touching allowed), in stable poses (lying and
    standing as they fall), footprints inside the support's region; then each small object is put on the flat top of
    one of the biggest (:func:`gflab.data.synth.scene.stack_object`, exactly on top: the generator does not settle
    scenes). At most 4 draws, each a few seconds: one is kept when ``min_graspable`` objects (or all) have
    ``min_grasps`` reference grasps (``spec``'s gripper), else the one with the most such objects; a stack that finds
    no flat top and objects that do not fit are left out, down to 8 objects.

    Returns:
        the layout, or None when no draw had 8 objects with one graspable.
    """
    from . import labels as Lb
    from . import scene as S

    support_kind = str(rng.choice(list(DENSE_SUPPORTS), p=list(DENSE_SUPPORTS.values())))
    n_total = int(rng.integers(DENSE_OBJECTS[0], DENSE_OBJECTS[1] + 1))
    n_stacks = int(rng.integers(DENSE_STACKS[0], DENSE_STACKS[1] + 1))
    best, best_ok = None, 0
    for _ in range(4):
        support = S.make_support(rng, support_kind, center)
        objects_, rests_on = _dense_objects(rng, pool, n_total, n_stacks, support, center)
        if len(objects_) < DENSE_OBJECTS[0]:
            continue
        scene = S.make_table_scene(rng, objects_)
        scene.extra["support"] = support
        rs = build_ray_scene(scene)
        grasps = [Lb.antipodal_grasps(scene, k, rng, spec, rs_world=rs) for k in range(len(objects_))]
        n_ok = sum(len(g) >= min_grasps for g in grasps)
        if n_ok >= min(min_graspable, len(objects_)):
            return DenseLayout(scene, rs, grasps, rests_on)
        if n_ok > best_ok:
            best, best_ok = DenseLayout(scene, rs, grasps, rests_on), n_ok
    return best


def _dense_objects(rng: np.random.Generator, pool: list[str], n_total: int, n_stacks: int, support: Any,
                   center: tuple[float, float]) -> tuple[list[Any], list[int | None]]:
    """(objects, rests_on) of one draw of :func:`dense_layout`: ``n_total - n_stacks`` objects on the support (the
    first ``n_stacks`` of them bigger), then ``n_stacks`` small ones, each on the flat top of one of the biggest."""
    from . import scene as S

    n_floor = n_total - n_stacks
    ids = [str(x) for x in rng.choice(pool, size=n_total, replace=len(pool) < n_total)]
    half_extent, _, max_abs_y = _placement(DENSE_OBJECTS[0])
    lo, hi = DENSE_SCALES["floor"]
    floor = (lo, hi - (hi - 0.055) * (n_total - DENSE_OBJECTS[0]) / (DENSE_OBJECTS[1] - DENSE_OBJECTS[0]))
    ranges = [DENSE_SCALES["base"]] * n_stacks + [floor] * (n_floor - n_stacks)
    gap = float(rng.uniform(0.0, 0.01))  # 0: footprints may touch
    placed = S.arrange_objects(rng, ids[:n_floor], center, half_extent, gap=gap, scale_ranges=ranges, tries=80,
                               accept=lambda o: _in_band(o, max_abs_y) and support.holds(o))
    rests_on: list[int | None] = [None] * len(placed)
    tops: list[Any] = []
    flats = [S.flat_top(o) for o in placed]
    lowers = sorted(range(len(placed)), key=lambda k: -int(flats[k][2].sum()))  # the largest flat top first
    for oid in ids[n_floor:]:
        scale = S.sample_scale(rng, *DENSE_SCALES["top"], obj_id=oid)
        for k in lowers:
            if k in rests_on:
                continue  # one object on each
            o = S.stack_object(rng, placed[k], oid, scale, top=flats[k])
            if o is not None:
                tops.append(o)
                rests_on.append(k)
                break
    return placed + tops, rests_on


def _visible(scene: Any, cam: Any, rs: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per object (N,) bool twice: seen as a capture scene must be seen (its centre projects into the image and is
    unoccluded, or 400 of its pixels show), and the weaker rule of a dense scene's last resort (its centre projects
    into the image and is seen, or 150 of its pixels show)."""
    ids = object_ids(scene, cam, rs)
    n = len(scene.objects)
    k = cam.intrinsics
    counts = np.bincount(ids.ravel(), minlength=n + 1)[1:n + 1]
    uv, z = cam.project_world(np.array([o.T_world_object[:3, 3] for o in scene.objects]))
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inside = (z > 0) & (u >= 0) & (u < k.width) & (v >= 0) & (v < k.height)
    seen = inside & (ids[np.clip(v, 0, k.height - 1), np.clip(u, 0, k.width - 1)] == np.arange(1, n + 1))
    return inside & (seen | (counts >= 400)), inside & (seen | (counts >= 150))


def _dense_camera_view(rng: np.random.Generator, layout: DenseLayout, noise: bool, spec: Any, tries: int = 30
                       ) -> tuple[tuple[Any, Any] | None, DenseLayout | None]:
    """((camera, render), layout) of an oblique camera over a dense layout (steeper, 50–75°, over a tote, whose
    walls would hide its near side; else 40–65°): the first of ``tries`` that sees every object as
    :func:`_camera_view` requires (centre or 400 pixels), else the one that sees the most by the weaker rule of
    :func:`_visible`, without the objects it does not see (and those resting on them; the reference grasps made
    again). (None, None) when fewer than 8 objects would be left."""
    from . import scene as S

    scene = layout.scene
    elevation = (50.0, 75.0) if scene.extra["support"].kind == "tote" else (40.0, 65.0)
    centroid = np.mean([o.T_world_object[:3, 3] for o in scene.objects], axis=0)
    target = np.array([centroid[0], centroid[1], 0.02])
    best: tuple[tuple[int, int], Any, np.ndarray] | None = None
    for _ in range(tries):
        cam = S.oblique_camera(rng, target, elevation_deg=elevation, azimuth_deg=(-80.0, 80.0))
        strict, weak = _visible(scene, cam, layout.rs)
        if strict.all():
            return (cam, render_scene(scene, cam, rng, noise=noise, rs=layout.rs)), layout
        if best is None or (int(weak.sum()), int(strict.sum())) > best[0]:
            best = ((int(weak.sum()), int(strict.sum())), cam, weak)
    assert best is not None
    _, cam, weak = best
    if not weak.all():
        layout = _without(rng, layout, set(np.flatnonzero(~weak).tolist()), spec)
        if layout is None:
            return None, None
    return (cam, render_scene(layout.scene, cam, rng, noise=noise, rs=layout.rs)), layout


def _without(rng: np.random.Generator, layout: DenseLayout, drop: set[int], spec: Any) -> DenseLayout | None:
    """``layout`` without the objects ``drop`` and those resting on them (indices and reference grasps made again);
    None when fewer than 8 would be left."""
    from . import labels as Lb

    while True:
        more = {k for k, r in enumerate(layout.rests_on) if r is not None and r in drop} - drop
        if not more:
            break
        drop |= more
    keep = [k for k in range(len(layout.scene.objects)) if k not in drop]
    if len(keep) < DENSE_OBJECTS[0]:
        return None
    new_index = {k: i for i, k in enumerate(keep)}
    scene = replace(layout.scene, objects=[layout.scene.objects[k] for k in keep])
    rs = build_ray_scene(scene)
    grasps = [Lb.antipodal_grasps(scene, k, rng, spec, rs_world=rs) for k in range(len(keep))]
    rests_on = [None if layout.rests_on[k] is None else new_index[layout.rests_on[k]] for k in keep]
    return DenseLayout(scene, rs, grasps, rests_on)


def build_ray_scene(scene: Any) -> Any:
    """The :class:`~gflab.data.synth.rays.RayScene` of a scene: geometry k = object k, then the static surfaces of its
    support (``scene.extra["support"]``, :meth:`~gflab.data.synth.scene.Support.surfaces`; geometry ``len(objects)``
    is the one textured like the table), or the table plane alone
    (:func:`~gflab.data.synth.render.build_raycasting_scene`) for a scene without one."""
    from . import render as R

    support = scene.extra.get("support")
    if support is None:
        return R.build_raycasting_scene(scene)
    rs = R.build_raycasting_scene(scene, with_plane=False)
    for v, f in support.surfaces(scene.plane_half):
        rs.add_triangles(v, f)
    return rs


def render_scene(scene: Any, cam: Any, rng: np.random.Generator, noise: bool = True, rs: Any = None,
                 nthreads: int = 1) -> Any:
    """Ray-cast one view as :func:`gflab.data.synth.render.render_open3d` does (the same outputs: rgb (H, W, 3)
    uint8, depth (H, W) float32 camera z in metres, ids (H, W) int32), with a support's second surface (the tote's
    plastic, the floor around a small table) shaded in its own texture; a scene without one is rendered by
    ``render_open3d`` itself."""
    from . import render as R

    support = scene.extra.get("support")
    if support is None or support.texture is None:
        return R.render_open3d(scene, cam, rng, noise=noise, nthreads=nthreads, rs=rs)
    rs = build_ray_scene(scene) if rs is None else rs
    k = cam.intrinsics
    origin, dirs = R.camera_rays(cam)
    hits = rs.cast(origin, dirs, nthreads=nthreads)
    t, gid = hits["t"], hits["gid"]
    n_obj = len(scene.objects)
    depth = np.where(np.isfinite(t), t, 0).astype(np.float32).reshape(k.height, k.width)
    ids = np.where(np.isfinite(t) & (gid < n_obj), gid + 1, 0).astype(np.int32).reshape(k.height, k.width)
    col = R.shade(scene, cam, hits, origin, dirs, rs, rng, nthreads=nthreads)
    second = np.isfinite(t) & (gid == n_obj + 1)
    if second.any():  # shaded as the table is, in the second texture
        other = replace(scene, plane_texture=support.texture, plane_period=support.texture_period)
        sub = {"t": t[second], "gid": np.full(int(second.sum()), n_obj), "n": hits["n"][second]}
        col[second] = R.shade(other, cam, sub, origin, dirs[second], rs, rng, nthreads=nthreads)
    return R.RenderResult(rgb=R.finish_rgb(col, k.height, k.width, rng, noise=noise), depth=depth, ids=ids)


def dense_rng(seed: int, split: str) -> np.random.Generator:
    """The random stream of the dense capture scene of ``seed`` and object ``split`` (its own: never a standard
    scene's); :func:`dense_layout` draws from it first."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0xDE45E, SPLIT_CODES[split]]))


def _make_dense_capture(out_dir: Path, seed: int, split: str, noise: bool, min_grasps: int,
                        pool: list[str] | None) -> Path:
    """:func:`make_capture_scene` of kind ``dense`` (objects of the catalogue's three families, household included)."""
    from . import labels as Lb
    from .objects import list_objects

    rng = dense_rng(seed, split)
    pool = list(pool) if pool is not None else list_objects(split, kinds=("rnd", "proc", "home"))
    spec = Lb.LabelGripper.for_robot()
    layout = dense_layout(rng, pool, spec, min_grasps)
    if layout is None:
        raise DatasetError(f"{out_dir}: no valid dense layout for seed {seed}")
    view, layout = _dense_camera_view(rng, layout, noise, spec)
    if view is None or layout is None:
        raise DatasetError(f"{out_dir}: no camera pose sees {DENSE_OBJECTS[0]} objects of the dense scene "
                           f"(seed {seed})")
    made_by = (f"gflab.data.synth.captures.make_capture_scene(out_dir, seed={seed}, split={split!r}, kind='dense', "
               f"noise={bool(noise)})")
    header = {"kind": "gflab synthetic capture", "scene_kind": "dense", "seed": seed, "split": split,
              "noise": bool(noise)}
    return _swap_in(out_dir, lambda tmp: _write_capture_folder(tmp, rng, layout.scene, layout.grasps, view, noise,
                                                               spec, header, made_by, layout.rests_on))


def _write_capture_folder(tmp: Path, rng: np.random.Generator, scene: Any, grasps: list[Any], view: tuple[Any, Any],
                          noise: bool, spec: Any, header: dict[str, Any], made_by: str,
                          rests_on: list[int | None] | None = None) -> None:
    """Write the capture files (colour, depth in mm, mask, camera.json with the true ``T_base_camera``) and the
    ground truth (``scene.json``, the object meshes) into the new folder ``tmp``. A scene with a support (dense) also
    records it, the small table's extent and each object's ``rests_on``."""
    import cv2

    from . import render as R

    cam, res = view
    depth = R.stereo_noise(res.depth, rng, cam.intrinsics.fx, left_band=True) if noise else res.depth
    depth_mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
    (tmp / "meshes").mkdir(parents=True)
    cv2.imwrite(str(tmp / "color.png"), cv2.cvtColor(res.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp / "depth.png"), depth_mm)
    cv2.imwrite(str(tmp / "mask.png"), res.ids.astype(np.uint8))
    kin = cam.intrinsics
    camera_json = {"width": kin.width, "height": kin.height, "fx": round(kin.fx, 4), "fy": round(kin.fy, 4),
                   "cx": round(kin.cx, 4), "cy": round(kin.cy, 4), "depth_scale": 1000,
                   "T_base_camera": np.asarray(cam.T_world_camera).round(6).tolist(),
                   "device": "synthetic RealSense D435i-like (gflab.data.synth, Open3D ray casting)"}
    (tmp / "camera.json").write_text(json.dumps(camera_json, indent=1))
    scene_json = {
        **header,
        "frame": "base (robot base on the table at the origin, z up, x towards the objects)",
        "table": {"plane_base": [0.0, 0.0, 1.0, 0.0], "z": 0.0, "note": "table top is z = 0 in the base frame"},
        "robot": {"base_position": [0.0, 0.0, 0.0], "reach_band_m": list(REACH_BAND)},
        "objects": _write_objects(tmp, scene, grasps, rests_on), "mask": "mask.png",
        "reference_grasps": "top-down antipodal grasps (gflab.data.synth.labels): center (contact midpoint), "
                            "axis (closing direction), width (contact distance) and depth below the top, metres",
        "gripper": {"max_open": spec.max_open, "jaw": spec.jaw, "mu": spec.mu},
        "made_by": made_by,
    }
    support = scene.extra.get("support")
    if support is not None:
        if support.kind == "small table":
            top = support.boxes[0]
            (x0, y0), (x1, y1) = top.center[:2] - top.half[:2], top.center[:2] + top.half[:2]
            scene_json["table"] = {**scene_json["table"], "extent_x_m": [round(float(x0), 5), round(float(x1), 5)],
                                   "extent_y_m": [round(float(y0), 5), round(float(y1), 5)],
                                   "floor_z": round(float(support.ground_z), 5)}
        scene_json["support"] = {**support.to_json(), "note": "static; the replay's objects are the 'objects' "
                                 "above (a tote's walls and a table's edge are not simulated)"}
    (tmp / "scene.json").write_text(json.dumps(scene_json, indent=1))


def _write_objects(tmp: Path, scene: Any, grasps: list[Any],
                   rests_on: list[int | None] | None = None) -> list[dict[str, Any]]:
    """Export each object's mesh to ``tmp/meshes/`` and return its ``scene.json`` record (pose, extents, mass from
    the volume, colour, the 30 deepest reference grasps; with ``rests_on``, the index of the object it stands on or
    None)."""
    import trimesh

    from .objects import object_source

    objs_json: list[dict[str, Any]] = []
    for i, (o, g) in enumerate(zip(scene.objects, grasps)):
        m = trimesh.Trimesh(np.asarray(o.mesh.vertices), np.asarray(o.mesh.faces), process=False)
        name = o.obj_id if not o.obj_id.startswith("file:") else f"user-{i}-{Path(o.obj_id[5:]).stem}"
        m.export(tmp / "meshes" / f"{name}.obj", file_type="obj", include_normals=False)
        vol = float(abs(m.volume)) if m.is_volume else float(m.convex_hull.volume)
        top = g.subset(np.argsort(-g.depth, kind="stable")[:30]) if len(g) else g
        objs_json.append({
            "index": i, "id": o.obj_id, "mask_value": i + 1, "source": object_source(o.obj_id),
            "mesh": f"meshes/{name}.obj", "mesh_units": "metres, object frame (origin at centre of mass)",
            "scale": round(o.scale, 6), "T_base_object": np.asarray(o.T_world_object).round(6).tolist(),
            "extents_m": np.asarray(m.extents).round(4).tolist(), "mass_kg": round(nominal_mass(vol), 4),
            "color": o.appearance.color.round(4).tolist(), "n_reference_grasps": len(g),
            "grasps_base": top.to_json(),
        })
        if rests_on is not None:
            objs_json[-1]["rests_on"] = rests_on[i]
    return objs_json
