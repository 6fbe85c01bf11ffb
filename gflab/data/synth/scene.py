"""Tabletop scenes for synthetic data: objects in stable resting poses on the plane z = 0, their
appearance, the table texture, the light, and cameras.

World frame: z up, the table top is z = 0. For capture scenes the world frame *is* the robot base frame.
Cameras are OpenCV (x right, y down, z forward); ``T_world_camera`` maps camera points to the world.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gflab.geometry import look_at, make_T, rot_z
from gflab.types import CameraIntrinsics

from . import objects as objs

OBJECT_PATTERNS = ("plain", "plain", "stripes", "checker", "waves")
PLANE_PATTERNS = ("noise", "wood", "checker", "plain", "fabric", "image")
# photo textures shipped in pybullet_data (path, crop as fractions y0, y1, x0, x1)
PLANE_IMAGES = (("table/table.png", (0.0, 1.0, 0.0, 1.0)),
                ("roboschool/models_outdoor/stadium/stadium_grass.jpg", (0.0, 1.0, 0.0, 0.45)),
                ("tray/tray.jpg", (0.35, 0.7, 0.25, 0.75)),
                ("jenga/jenga.png", (0.6, 0.95, 0.05, 0.3)))


@dataclass
class Appearance:
    """Surface look of one object (solid texture evaluated in the object frame).

    Attributes:
        color: (3,) RGB in [0, 1], base albedo.
        color2: (3,) RGB in [0, 1], second albedo of the pattern.
        pattern: plain | stripes | checker | waves.
        freq: pattern frequency, cycles per metre.
        axis: (3,) unit direction of stripes, object frame.
        specular: specular strength in [0, 1].
        waves: (4, 4) random wave directions (xyz) and phases for the "waves" pattern.
    """

    color: np.ndarray
    color2: np.ndarray
    pattern: str
    freq: float
    axis: np.ndarray
    specular: float
    waves: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {"color": self.color.round(4).tolist(), "color2": self.color2.round(4).tolist(),
                "pattern": self.pattern, "freq": round(self.freq, 3), "specular": round(self.specular, 3)}


@dataclass
class SceneObject:
    """An object placed in the scene.

    Attributes:
        obj_id: catalogue id (``rnd-NNN`` / ``proc-NNN``).
        scale: metres per normalised unit (= largest extent in metres).
        mesh: trimesh in the object frame, metres (origin at the centre of mass).
        T_world_object: 4×4 pose.
        appearance: surface look.
        stable_pose: index of the resting pose used.
    """

    obj_id: str
    scale: float
    mesh: Any
    T_world_object: np.ndarray
    appearance: Appearance
    stable_pose: int = 0

    def world_vertices(self) -> np.ndarray:
        """(V, 3) mesh vertices in the world frame, metres."""
        T = self.T_world_object
        return self.mesh.vertices @ T[:3, :3].T + T[:3, 3]

    def world_mesh(self):
        """A copy of the mesh transformed to the world frame."""
        m = self.mesh.copy()
        m.apply_transform(self.T_world_object)
        return m


@dataclass
class Lighting:
    """Directional light plus ambient term.

    Attributes:
        direction: (3,) unit vector from the scene *towards* the light, world frame.
        ambient: ambient intensity.
        diffuse: diffuse intensity.
        tint: (3,) light colour multiplier.
        shadow: brightness factor of shadowed pixels (0 black … 1 no shadow).
    """

    direction: np.ndarray
    ambient: float
    diffuse: float
    tint: np.ndarray
    shadow: float


@dataclass
class TableScene:
    """Objects on a textured table (the plane z = 0).

    Attributes:
        objects: the placed objects.
        plane_texture: (T, T, 3) float32 RGB in [0, 1], tiled over the plane with period ``plane_period`` m.
        plane_period: metres covered by one texture tile.
        plane_pattern: name of the texture recipe.
        lighting: the light.
        plane_half: half size of the plane square, metres.
    """

    objects: list[SceneObject]
    plane_texture: np.ndarray
    plane_period: float
    plane_pattern: str
    lighting: Lighting
    plane_half: float = 3.0
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: intrinsics plus its pose ``T_world_camera`` (OpenCV frame)."""

    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray

    def to_json(self) -> dict[str, Any]:
        k = self.intrinsics
        return {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                "T_world_camera": np.asarray(self.T_world_camera).round(6).tolist()}

    def project_world(self, p_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) → (pixels (N, 2) of (u, v), camera depth z (N,))."""
        T = self.T_world_camera
        p_cam = (np.asarray(p_world, float) - T[:3, 3]) @ T[:3, :3]
        return self.intrinsics.project(p_cam), p_cam[:, 2]


# --- appearance ----------------------------------------------------------------------------------------

def _hsv(h: float, s: float, v: float) -> np.ndarray:
    import colorsys

    return np.array(colorsys.hsv_to_rgb(h % 1.0, s, v))


def random_appearance(rng: np.random.Generator) -> Appearance:
    """A random object look: saturated or greyish colours, optional stripes/checker/waves."""
    h = rng.random()
    s = rng.choice([rng.uniform(0.0, 0.2), rng.uniform(0.4, 1.0)], p=[0.25, 0.75])
    v = rng.uniform(0.15, 0.95)
    c1 = _hsv(h, s, v)
    c2 = _hsv(h + rng.uniform(-0.5, 0.5), rng.uniform(0, 1), rng.uniform(0.1, 1.0))
    ax = rng.normal(size=3)
    waves = np.concatenate([rng.normal(size=(4, 3)), rng.uniform(0, 2 * np.pi, (4, 1))], axis=1)
    return Appearance(color=c1, color2=c2, pattern=str(rng.choice(OBJECT_PATTERNS)), freq=float(rng.uniform(25, 120)),
                      axis=ax / np.linalg.norm(ax), specular=float(rng.uniform(0, 0.6) if rng.random() < 0.5 else 0.0),
                      waves=waves)


def _value_noise(rng: np.random.Generator, n: int, cells: int) -> np.ndarray:
    import cv2

    g = rng.random((cells, cells)).astype(np.float32)
    g = np.pad(g, 1, mode="wrap")  # roughly seamless tiling
    big = cv2.resize(g, (n + 2 * n // cells, n + 2 * n // cells), interpolation=cv2.INTER_CUBIC)
    o = n // cells
    return big[o:o + n, o:o + n]


def random_plane_texture(rng: np.random.Generator, n: int = 512) -> tuple[np.ndarray, str]:
    """A tileable-ish table texture (n, n, 3) float32 in [0, 1] and its recipe name."""
    pattern = str(rng.choice(PLANE_PATTERNS))
    base = _hsv(rng.random(), rng.uniform(0.0, 0.5), rng.uniform(0.3, 0.95))
    noise = sum(w * _value_noise(rng, n, c) for w, c in ((0.5, 4), (0.3, 16), (0.15, 64), (0.05, 256)))
    noise = (noise - noise.mean()) / (noise.std() + 1e-6)
    amp = rng.uniform(0.03, 0.15)
    photo = _plane_image(rng, n) if pattern == "image" else None
    if photo is not None:
        tint = 1.0 + rng.uniform(-0.25, 0.25, 3)
        tex = photo * tint[None, None, :] * (1 + 0.5 * amp * noise)[..., None] * rng.uniform(0.7, 1.2)
        return np.clip(tex, 0, 1).astype(np.float32), pattern
    if pattern == "image":
        pattern = "noise"
    if pattern == "wood":
        y = np.linspace(0, 1, n, endpoint=False)[:, None]
        rings = np.sin(2 * np.pi * (rng.integers(8, 30) * y + 0.6 * noise * amp * 10))
        shade = 1 + amp * noise + 0.12 * rings
    elif pattern == "checker":
        k = int(rng.choice([4, 8, 16]))
        ii, jj = np.meshgrid(np.arange(n) * k // n, np.arange(n) * k // n, indexing="ij")
        shade = 1 + amp * noise + rng.uniform(0.1, 0.35) * (((ii + jj) % 2) * 2 - 1)
    elif pattern == "fabric":
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        k = rng.uniform(0.3, 1.2)
        shade = 1 + amp * noise + 0.08 * np.sin(k * ii) * np.sin(k * jj)
    elif pattern == "plain":
        shade = 1 + 0.3 * amp * noise
    else:  # noise (concrete-like)
        shade = 1 + 2 * amp * noise
    tex = base[None, None, :] * shade[..., None]
    return np.clip(tex, 0, 1).astype(np.float32), pattern


def _plane_image(rng: np.random.Generator, n: int) -> np.ndarray | None:
    """A random crop of one of pybullet_data's photo textures, (n, n, 3) float RGB, or None if missing."""
    import cv2

    rel, (y0, y1, x0, x1) = PLANE_IMAGES[int(rng.integers(len(PLANE_IMAGES)))]
    img = _read_texture(rel)
    if img is None:
        return None
    H, W = img.shape[:2]
    crop = img[int(y0 * H):int(y1 * H), int(x0 * W):int(x1 * W)]
    if rng.random() < 0.5:
        crop = crop.transpose(1, 0, 2)
    return cv2.resize(crop, (n, n), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0


_TEXTURES: dict[str, np.ndarray | None] = {}


def _read_texture(rel: str) -> np.ndarray | None:
    import cv2

    if rel not in _TEXTURES:
        im = cv2.imread(str(objs.pybullet_data_dir() / rel), cv2.IMREAD_COLOR)
        _TEXTURES[rel] = None if im is None else cv2.cvtColor(im, cv2.COLOR_BGR2RGB)
    return _TEXTURES[rel]


def random_lighting(rng: np.random.Generator) -> Lighting:
    """A random directional light (elevation 35–90°) with ambient and tint."""
    el = math.radians(rng.uniform(35, 90))
    az = rng.uniform(0, 2 * np.pi)
    d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    tint = 1.0 + rng.uniform(-0.08, 0.08, 3)
    return Lighting(direction=d, ambient=float(rng.uniform(0.25, 0.55)), diffuse=float(rng.uniform(0.5, 0.9)),
                    tint=tint, shadow=float(rng.uniform(0.3, 0.7)))


# --- placing objects -----------------------------------------------------------------------------------

def sample_scale(rng: np.random.Generator, lo: float = 0.035, hi: float = 0.15, obj_id: str | None = None,
                 min_thickness: float = 0.02, p_thick: float = 0.85) -> float:
    """Largest extent of an object in metres, log-uniform in [lo, hi].

    With probability ``p_thick`` (and an ``obj_id``), ``lo`` is raised so the object's smallest extent is at
    least ``min_thickness`` m (thin objects cannot be grasped 1 cm deep; a few stay in as negatives).
    """
    if obj_id is not None and objs.is_user_object(obj_id):
        rng.random()  # keep the random stream aligned with the catalogue objects
        return objs.user_object_extent(obj_id)  # a user's mesh keeps its own size (metres)
    if obj_id is not None and rng.random() < p_thick:
        lo = min(max(lo, min_thickness / max(objs.min_extent(obj_id), 1e-3)), hi)
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def place_object(rng: np.random.Generator, obj_id: str, scale: float, xy: tuple[float, float],
                 yaw: float | None = None) -> SceneObject:
    """Put ``obj_id`` (largest extent ``scale`` m) in a random stable resting pose at ``xy`` with random yaw."""
    Ts, probs = objs.stable_poses(obj_id)
    k = int(rng.choice(len(probs), p=probs))
    T_rest = Ts[k].copy()
    T_rest[:3, 3] *= scale
    yaw = float(rng.uniform(0, 2 * np.pi)) if yaw is None else yaw
    T = make_T(rot_z(yaw), np.array([xy[0], xy[1], 0.0])) @ T_rest
    return SceneObject(obj_id=obj_id, scale=scale, mesh=object_mesh(obj_id, scale), T_world_object=T,
                       appearance=random_appearance(rng), stable_pose=k)


@functools.lru_cache(maxsize=512)
def _unit_mesh(obj_id: str):
    return objs.load_object_mesh(obj_id)


def object_mesh(obj_id: str, scale: float):
    """:func:`gflab.data.synth.objects.load_object_mesh` (a fresh mesh, largest extent ``scale`` m, origin at the
    centre of mass) from a per-process cache of the normalised mesh: a layout tries an object dozens of times, and
    loading and repairing its mesh each time was most of a crowded layout's time."""
    mesh = _unit_mesh(obj_id).copy()
    if scale != 1.0:
        mesh.apply_scale(scale)
    return mesh


def footprint(obj: SceneObject, pad: float = 0.0):
    """Shapely polygon of the object's convex footprint on the table (world xy), grown by ``pad`` m."""
    from shapely.geometry import MultiPoint

    return MultiPoint(obj.world_vertices()[:, :2]).convex_hull.buffer(pad)


def footprint_min_width(obj: SceneObject) -> float:
    """Smallest side of the minimum-area rectangle around the object's footprint, metres."""
    c = np.asarray(footprint(obj).minimum_rotated_rectangle.exterior.coords)[:4]
    sides = np.linalg.norm(np.diff(np.vstack([c, c[:1]]), axis=0), axis=1)
    return float(sides.min())


def arrange_objects(rng: np.random.Generator, obj_ids: list[str], center: tuple[float, float],
                    half_extent: tuple[float, float], gap: float = 0.006, tries: int = 40,
                    scale_range: tuple[float, float] = (0.035, 0.15),
                    accept=None, scale_ranges: list[tuple[float, float]] | None = None) -> list[SceneObject]:
    """Place objects one by one at random xy inside ``center ± half_extent`` without overlapping footprints.

    Every object rests on the table in one of its stable poses, so the result is physically stable and
    free of interpenetration (footprints are at least ``gap`` apart). Objects that do not fit are dropped.
    ``accept(obj) -> bool`` can veto a placement (e.g. a reachability band). ``scale_ranges`` (one per object)
    replaces ``scale_range`` object by object.
    """
    placed: list[SceneObject] = []
    shapes = []
    for i, oid in enumerate(obj_ids):
        scale = sample_scale(rng, *(scale_range if scale_ranges is None else scale_ranges[i]), obj_id=oid)
        for _ in range(tries):
            xy = (center[0] + rng.uniform(-half_extent[0], half_extent[0]),
                  center[1] + rng.uniform(-half_extent[1], half_extent[1]))
            o = place_object(rng, oid, scale, xy)
            if accept is not None and not accept(o):
                continue
            fp = footprint(o, gap / 2)
            if all(not fp.intersects(s) for s in shapes):
                placed.append(o)
                shapes.append(fp)
                break
    return placed


def make_table_scene(rng: np.random.Generator, objects_: list[SceneObject]) -> TableScene:
    """Wrap placed objects with a random table texture and light."""
    tex, pattern = random_plane_texture(rng)
    return TableScene(objects=objects_, plane_texture=tex, plane_period=float(rng.uniform(0.3, 0.8)),
                      plane_pattern=pattern, lighting=random_lighting(rng))


def single_object_scene(rng: np.random.Generator, obj_id: str, scale: float | None = None) -> TableScene:
    """One object (Jacquard-style) near the world origin."""
    scale = sample_scale(rng, obj_id=obj_id) if scale is None else scale
    o = place_object(rng, obj_id, scale, (float(rng.uniform(-0.01, 0.01)), float(rng.uniform(-0.01, 0.01))))
    return make_table_scene(rng, [o])


def clutter_scene(rng: np.random.Generator, obj_ids: list[str], half_extent: float = 0.12) -> TableScene:
    """2–6 objects scattered around the origin without contact."""
    placed = arrange_objects(rng, obj_ids, (0.0, 0.0), (half_extent, half_extent), scale_range=(0.035, 0.12))
    return make_table_scene(rng, placed)


# --- supports: what a dense scene stands on (the table, a tote, a small table) ---------------------------

#: What a dense scene's objects stand on (:class:`Support`).
SUPPORT_KINDS: tuple[str, ...] = ("table", "tote", "small table")
#: Height of a small table's top above the floor around it, metres.
FLOOR_DROP_M = 0.70


@dataclass(frozen=True)
class StaticBox:
    """An axis-aligned static box of a scene's surroundings (a tote's floor or wall, a table top or leg).

    Attributes:
        name: what it is (``tote floor``, ``tote wall +x``, ``table top``, ``table leg 1``, ...).
        center: (3,) centre, world (= base) frame, metres.
        half: (3,) half extents along the world axes, metres.
    """

    name: str
    center: np.ndarray
    half: np.ndarray

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (8, 3) in the world frame, metres; faces (12, 3)) of the box."""
        import trimesh

        m = trimesh.creation.box(extents=2.0 * np.asarray(self.half, float))
        return np.asarray(m.vertices) + np.asarray(self.center, float), np.asarray(m.faces)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "center": np.round(np.asarray(self.center, float), 5).tolist(),
                "half_extents": np.round(np.asarray(self.half, float), 5).tolist()}


@dataclass
class Support:
    """What a dense scene's objects stand on, world (= base) frame, metres; the support's top is z = 0.

    Attributes:
        kind: one of :data:`SUPPORT_KINDS`: ``table`` (the plane z = 0 everywhere), ``tote`` (a walled bin whose
            floor's top is z = 0, standing on a table at ``ground_z``) or ``small table`` (a table top at z = 0 of
            limited extent with the floor :data:`FLOOR_DROP_M` below it at ``ground_z``).
        region: (x0, y0, x1, y1) the rectangle every object's footprint lies in (inside the tote's walls, on the
            table top), metres.
        boxes: the static boxes drawn and written into ``scene.json`` (tote floor and walls; table top and legs).
        ground_z: height of the plane under it all (the table under the tote, the floor around the small table; 0
            for ``table``), metres.
        texture: (T, T, 3) float32 RGB in [0, 1] of the second surface (the tote's plastic, the floor), tiled every
            ``texture_period`` m; None for ``table``.
        wall_height: a tote's wall height above its floor, metres (None otherwise).
    """

    kind: str
    region: tuple[float, float, float, float]
    boxes: list[StaticBox] = field(default_factory=list)
    ground_z: float = 0.0
    texture: np.ndarray | None = None
    texture_period: float = 0.5
    wall_height: float | None = None

    def holds(self, obj: SceneObject) -> bool:
        """Whether the object's footprint lies inside :attr:`region`."""
        from shapely.geometry import box

        return bool(footprint(obj).within(box(*self.region)))

    def surfaces(self, plane_half: float = 3.0) -> list[tuple[np.ndarray, np.ndarray]]:
        """The static surfaces to ray cast, each (vertices (V, 3) world frame m, faces (F, 3)): first the one
        textured like a table (the plane z = 0; the table under a tote; a small table's top and legs), then, when
        :attr:`texture` is set, the other one (the tote; the floor)."""
        h = plane_half
        quad = (np.array([[-h, -h, self.ground_z], [h, -h, self.ground_z], [h, h, self.ground_z],
                          [-h, h, self.ground_z]], np.float32), np.array([[0, 1, 2], [0, 2, 3]]))
        if self.kind == "table":
            return [quad]
        meshes = [b.mesh() for b in self.boxes]
        offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
        boxes = (np.concatenate([v for v, _ in meshes]), np.concatenate([f + o for (_, f), o in zip(meshes, offsets)]))
        return [quad, boxes] if self.kind == "tote" else [boxes, quad]

    def to_json(self) -> dict[str, Any]:
        """The ``scene.json`` record: kind, region, ground height, wall height and the static boxes."""
        out: dict[str, Any] = {"kind": self.kind, "region_xy_m": [round(float(x), 5) for x in self.region],
                               "ground_z": round(float(self.ground_z), 5)}
        if self.wall_height is not None:
            out["wall_height_m"] = round(float(self.wall_height), 5)
        out["static_boxes"] = [b.to_json() for b in self.boxes]
        return out


def _plastic_texture(rng: np.random.Generator, n: int = 64) -> np.ndarray:
    """A near-uniform plastic colour (n, n, 3) float32: grey, black or a saturated hue, with faint mottling."""
    base = _hsv(rng.random(), rng.choice([rng.uniform(0.0, 0.15), rng.uniform(0.5, 0.9)]), rng.uniform(0.12, 0.8))
    mottle = _value_noise(rng, n, 8)
    tex = base[None, None, :] * (1.0 + 0.06 * (mottle - mottle.mean()))[..., None]
    return np.clip(tex, 0, 1).astype(np.float32)


def make_support(rng: np.random.Generator, kind: str, center: tuple[float, float] = (0.315, 0.0)) -> Support:
    """A support of ``kind`` (:data:`SUPPORT_KINDS`) drawn from ``rng`` around the placement centre ``center``
    (world xy, metres).

    - ``table``: the plane z = 0 (no boxes).
    - ``tote``: inside 22-26 cm (x) by 34-42 cm (y) centred on ``center``, walls 8-12 cm tall and 5-8 mm thick
      standing on a 5 mm floor whose top is z = 0 (the table under it at z = -5 mm); footprints stay 3 mm inside.
    - ``small table``: a top of 50-60 cm (x, its far edge 45-50 cm from the base) by 45-60 cm (y), 3 cm thick,
      on four 4 cm legs, with the floor :data:`FLOOR_DROP_M` below its top; footprints stay 1 cm inside its edges.
    """
    cx, cy = center
    if kind == "table":
        return Support("table", (-3.0, -3.0, 3.0, 3.0))
    if kind == "tote":
        hx, hy = float(rng.uniform(0.11, 0.13)), float(rng.uniform(0.17, 0.21))
        wall, t, floor_t = float(rng.uniform(0.08, 0.12)), float(rng.uniform(0.005, 0.008)), 0.005
        boxes = [StaticBox("tote floor", np.array([cx, cy, -floor_t / 2]), np.array([hx + t, hy + t, floor_t / 2]))]
        for sx in (1, -1):
            boxes.append(StaticBox(f"tote wall {'+' if sx > 0 else '-'}x", np.array([cx + sx * (hx + t / 2), cy,
                                                                                      wall / 2]),
                                   np.array([t / 2, hy + t, wall / 2])))
        for sy in (1, -1):
            boxes.append(StaticBox(f"tote wall {'+' if sy > 0 else '-'}y",
                                   np.array([cx, cy + sy * (hy + t / 2), wall / 2]), np.array([hx, t / 2, wall / 2])))
        m = 0.003
        return Support("tote", (cx - hx + m, cy - hy + m, cx + hx - m, cy + hy - m), boxes, -floor_t,
                       _plastic_texture(rng), 0.5, wall)
    if kind == "small table":
        depth, width = float(rng.uniform(0.50, 0.60)), float(rng.uniform(0.45, 0.60))
        x1, yc = float(rng.uniform(0.45, 0.50)), cy + float(rng.uniform(-0.03, 0.03))
        x0, top_t, leg = x1 - depth, 0.03, 0.02
        boxes = [StaticBox("table top", np.array([(x0 + x1) / 2, yc, -top_t / 2]),
                           np.array([depth / 2, width / 2, top_t / 2]))]
        leg_h = (FLOOR_DROP_M - top_t) / 2
        for i, (lx, ly) in enumerate([(x0 + 0.05, yc - width / 2 + 0.05), (x1 - 0.05, yc - width / 2 + 0.05),
                                      (x1 - 0.05, yc + width / 2 - 0.05), (x0 + 0.05, yc + width / 2 - 0.05)]):
            boxes.append(StaticBox(f"table leg {i + 1}", np.array([lx, ly, -top_t - leg_h]),
                                   np.array([leg, leg, leg_h])))
        tex, _ = random_plane_texture(rng)
        m = 0.01
        return Support("small table", (x0 + m, yc - width / 2 + m, x1 - m, yc + width / 2 - m), boxes,
                       -FLOOR_DROP_M, tex, float(rng.uniform(0.3, 0.8)))
    raise ValueError(f"support {kind!r}: use one of {', '.join(SUPPORT_KINDS)}")


def flat_top(obj: SceneObject, step: float = 0.0015, tol: float = 0.001,
             max_tilt_deg: float = 3.0) -> tuple[float, np.ndarray, np.ndarray]:
    """Where something may rest on an object: its top level and the grid points of that level.

    Rays cast straight down on a ``step`` m grid over the object's footprint box (world xy) meet its mesh at
    heights ``z``; the top is the highest, and a grid point is *flat* where its surface is within ``tol`` m of the
    top, faces up within ``max_tilt_deg`` and its four neighbours are flat too.

    Returns:
        (z_top m, xy (H, W, 2) grid points in the world frame m, flat (H, W) bool).
    """
    from scipy import ndimage

    from .rays import RayScene

    v = obj.world_vertices()
    lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
    X, Y = np.meshgrid(np.arange(lo[0] + step / 2, hi[0], step), np.arange(lo[1] + step / 2, hi[1], step))
    rs = RayScene()
    rs.add_triangles(v, np.asarray(obj.mesh.faces))
    z0 = float(v[:, 2].max()) + 0.01
    h = rs.cast(np.stack([X, Y, np.full_like(X, z0)], -1), np.array([0.0, 0.0, -1.0]))
    z = z0 - h["t"]  # -inf where the ray misses
    if not np.isfinite(z).any():
        return -np.inf, np.stack([X, Y], -1), np.zeros(X.shape, bool)
    z_top = float(z[np.isfinite(z)].max())
    flat = np.isfinite(z) & (z >= z_top - tol) & (np.abs(h["n"][..., 2]) >= math.cos(math.radians(max_tilt_deg)))
    return z_top, np.stack([X, Y], -1), ndimage.binary_erosion(flat)


def stack_object(rng: np.random.Generator, lower: SceneObject, obj_id: str, scale: float,
                 top: tuple[float, np.ndarray, np.ndarray] | None = None, tries: int = 10) -> SceneObject | None:
    """``obj_id`` (largest extent ``scale`` m) resting on ``lower``'s flat top in one of its stable poses, or None.

    Each try draws a resting pose and yaw and puts the object's centre of mass over a flat point of the top
    (:func:`flat_top`, or ``top`` computed before) at least its footprint's radius from the top's edge when there is
    one (else at one farthest from it); it is kept when every grid point under its footprint is flat, so it rests on a
    plane as on the table (exactly on top, no physics needed) and its footprint lies inside the lower object's.
    """
    import shapely
    from scipy import ndimage
    from shapely.geometry import box

    z_top, xy, flat = flat_top(lower) if top is None else top
    if flat.sum() < 9:
        return None
    step = float(np.hypot(*(xy[1, 1] - xy[0, 0]))) / math.sqrt(2.0) if min(flat.shape) > 1 else 0.0
    clear = ndimage.distance_transform_edt(flat) * step  # metres from each flat point to the nearest other one
    pts, room = xy[flat], clear[flat]
    extent = box(xy[..., 0].min(), xy[..., 1].min(), xy[..., 0].max(), xy[..., 1].max())
    for _ in range(tries):
        o = place_object(rng, obj_id, scale, (0.0, 0.0))
        radius = float(np.linalg.norm(o.world_vertices()[:, :2] - o.T_world_object[:2, 3], axis=1).max())
        fits = room >= radius if (room >= radius).any() else room >= room.max()
        o.T_world_object[:2, 3] += pts[fits][int(rng.integers(int(fits.sum())))]
        fp = footprint(o)
        if not fp.within(extent):
            continue
        inside = shapely.contains_xy(fp, xy[..., 0], xy[..., 1])
        if inside.any() and bool(flat[inside].all()):
            o.T_world_object[2, 3] += z_top
            return o
    return None


# --- cameras -------------------------------------------------------------------------------------------

def topdown_camera(rng: np.random.Generator, target: np.ndarray, size: int = 224,
                   view_width: tuple[float, float] = (0.18, 0.32), height: tuple[float, float] = (0.45, 0.75),
                   tilt_deg: float = 6.0, shift: float = 0.015) -> Camera:
    """A roughly top-down square camera over ``target`` (world xyz).

    The image covers ``view_width`` metres of table (uniformly sampled), the camera is ``height`` m above
    the table, tilted by at most ``tilt_deg`` with a random roll, and aimed within ``shift`` m of the target.
    """
    h = float(rng.uniform(*height))
    w = float(rng.uniform(*view_width))
    f = size * h / w
    tilt = math.radians(rng.uniform(0, tilt_deg))
    az = rng.uniform(0, 2 * np.pi)
    aim = np.asarray(target, float) + np.array([rng.uniform(-shift, shift), rng.uniform(-shift, shift), 0.0])
    aim[2] = 0.0
    eye = aim + h * np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])
    roll = rng.uniform(0, 2 * np.pi)
    up = np.array([math.cos(roll), math.sin(roll), 0.0])
    T = look_at(eye, aim, up)
    c = (size - 1) / 2.0
    return Camera(CameraIntrinsics(size, size, f, f, c, c), T)


def workspace_camera(rng: np.random.Generator, aim_xy: np.ndarray, size: int = 224,
                     elevation_deg: tuple[float, float] = (35.0, 90.0), distance: tuple[float, float] = (0.4, 0.9),
                     view_width: tuple[float, float] = (0.28, 0.45)) -> Camera:
    """A square camera as the run-time ``tiles`` crops see the table: oblique or top-down, any azimuth.

    The camera sits ``distance`` m from the aim point (``aim_xy`` on the table, world xy), at an elevation
    sampled uniformly in ``elevation_deg`` over the table plane (90 = straight down) and an azimuth uniform over
    360°, with the image's up direction pointing away from the camera's foot (as a real camera on a stand) and a
    small random roll. The focal length makes the image ``view_width`` m wide at the aim point, the metric
    scale of a 0.35 m tile of a 640×480 capture resized to 224 px.
    """
    d = float(rng.uniform(*distance))
    el = math.radians(rng.uniform(*elevation_deg))
    az = rng.uniform(0, 2 * np.pi)
    w = float(rng.uniform(*view_width))
    aim = np.array([float(aim_xy[0]), float(aim_xy[1]), 0.0])
    eye = aim + d * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    away = -np.array([math.cos(az), math.sin(az), 0.0])  # from the camera's foot towards the aim point
    roll = math.radians(rng.uniform(-10.0, 10.0))
    if el > math.radians(88.0):  # straight down: any roll
        roll = rng.uniform(0, 2 * np.pi)
    up = math.cos(roll) * away + math.sin(roll) * np.array([-away[1], away[0], 0.0]) + np.array([0.0, 0.0, 1e-3])
    T = look_at(eye, aim, up)
    f = size * d / w
    c = (size - 1) / 2.0
    return Camera(CameraIntrinsics(size, size, f, f, c, c), T)


def oblique_camera(rng: np.random.Generator, target: np.ndarray, distance: tuple[float, float] = (0.5, 0.7),
                   elevation_deg: tuple[float, float] = (40.0, 65.0), azimuth_deg: tuple[float, float] = (-70, 70),
                   width: int = 640, height: int = 480, fx: float = 615.0, fy: float = 615.0) -> Camera:
    """A RealSense D435i-like oblique camera (640×480, fx≈fy≈615) looking at ``target``.

    The azimuth is measured in the world xy plane from +x: 0 puts the camera on the far side of the target
    (larger x), looking back towards the origin.
    """
    d = float(rng.uniform(*distance))
    el = math.radians(rng.uniform(*elevation_deg))
    az = math.radians(rng.uniform(*azimuth_deg))
    target = np.asarray(target, float)
    eye = target + d * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    T = look_at(eye, target, np.array([0.0, 0.0, 1.0]))
    k = CameraIntrinsics(width, height, fx + float(rng.uniform(-3, 3)), fy + float(rng.uniform(-3, 3)),
                         width / 2 + float(rng.uniform(-4, 4)), height / 2 + float(rng.uniform(-4, 4)))
    return Camera(k, T)
