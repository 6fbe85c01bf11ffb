"""Renderers for :class:`~gflab.data.synth.scene.TableScene` and stereo-like depth noise.

- :func:`render_open3d` — ray casting (:mod:`~gflab.data.synth.rays`: Open3D's ``RaycastingScene``, or Embree
  directly where Open3D is missing): one primary ray per pixel centre,
  z-depth, instance ids from the geometry ids, Lambertian + Blinn-Phong shading of the hit triangles'
  normals with solid textures, hard shadows from a second ray batch towards the light.
- :func:`render_sapien` — SAPIEN 3 camera (Vulkan; lavapipe on CPU) with a chosen shader
  (``minimal``/``default``); depth from the camera's ``Position`` buffer, ids from ``Segmentation``.
- :func:`stereo_noise` — depth as an active stereo camera (RealSense D4xx-like) would return it.

All return images are H×W: ``rgb`` uint8 RGB, ``depth`` float32 metres (camera z; 0 = no hit),
``ids`` int32 (0 = table/background, k = ``scene.objects[k-1]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import Camera, TableScene


@dataclass
class RenderResult:
    """One rendered view: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 m, ``ids`` (H, W) int32."""

    rgb: np.ndarray
    depth: np.ndarray
    ids: np.ndarray


def build_raycasting_scene(scene: TableScene, with_plane: bool = True, engine: str | None = None):
    """:class:`~gflab.data.synth.rays.RayScene` of the world-frame object meshes (geometry id k = object k)
    and the table quad (geometry id len(objects)) when ``with_plane``; ``engine`` as the ray scene's."""
    from .rays import RayScene

    rs = RayScene(engine)
    for o in scene.objects:
        rs.add_triangles(o.world_vertices(), np.asarray(o.mesh.faces))
    if with_plane:
        h = scene.plane_half
        v = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], np.float32)
        rs.add_triangles(v, np.array([[0, 1, 2], [0, 2, 3]]))
    return rs


def camera_rays(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel world rays of a camera: (origin (3,), directions (H*W, 3)), row-major over (v, u).

    Directions have unit camera-z component, so a ray parameter ``t`` equals the camera z-depth.
    Pixel (u, v) is the centre of column u, row v (OpenCV convention).
    """
    k = camera.intrinsics
    u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
    d_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1).reshape(-1, 3)
    R = camera.T_world_camera[:3, :3]
    return camera.T_world_camera[:3, 3].copy(), d_cam @ R.T


def _object_albedo(app, p_obj: np.ndarray) -> np.ndarray:
    """Albedo (N, 3) of object points ``p_obj`` (N, 3, object frame, m) for an :class:`Appearance`."""
    if app.pattern == "plain":
        w = np.zeros(len(p_obj))
    elif app.pattern == "stripes":
        w = (np.sin(2 * np.pi * app.freq * (p_obj @ app.axis)) > 0).astype(float)
    elif app.pattern == "checker":
        q = np.floor(p_obj * app.freq).astype(np.int64)
        w = (q.sum(axis=1) % 2).astype(float)
    else:  # waves: smooth random solid texture
        wv = app.waves
        s = np.sin(app.freq * (p_obj @ wv[:, :3].T) + wv[:, 3]).sum(axis=1)
        w = np.clip(0.5 + 0.25 * s, 0, 1)
    return app.color[None] * (1 - w[:, None]) + app.color2[None] * w[:, None]


def shade(scene: TableScene, camera: Camera, hits: dict, origin: np.ndarray, dirs: np.ndarray,
          rs, rng: np.random.Generator, shadows: bool = True, nthreads: int = 1) -> np.ndarray:
    """Colour (N, 3) float in [0, 1] of the primary-ray hits (``RayScene.cast`` of ``rs``)."""
    t = hits["t"]
    gid = hits["gid"]
    n = hits["n"].copy()
    hit = np.isfinite(t)
    N = len(t)
    p = origin[None] + dirs * np.where(hit, t, 0)[:, None]
    # normals facing the camera
    flip = np.sum(n * dirs, axis=1) > 0
    n[flip] *= -1
    albedo = np.full((N, 3), 0.0)
    n_obj = len(scene.objects)
    plane = hit & (gid == n_obj)
    if plane.any():
        tex = scene.plane_texture
        T = tex.shape[0]
        uv = np.floor((p[plane, :2] / scene.plane_period) * T).astype(np.int64) % T
        albedo[plane] = tex[uv[:, 1], uv[:, 0]]
    for k, o in enumerate(scene.objects):
        m = hit & (gid == k)
        if m.any():
            Tw = o.T_world_object
            p_obj = (p[m] - Tw[:3, 3]) @ Tw[:3, :3]
            albedo[m] = _object_albedo(o.appearance, p_obj)
    L = scene.lighting
    ndl = np.clip(n @ L.direction, 0, None)
    lit = np.ones(N)
    if shadows and hit.any():
        idx = np.flatnonzero(hit)
        occ = rs.occluded(p[idx] + n[idx] * 1e-4, L.direction, tnear=1e-4, nthreads=nthreads)
        lit[idx[occ]] = L.shadow
    spec = np.zeros(N)
    hvec = L.direction[None] - dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    hvec /= np.linalg.norm(hvec, axis=1, keepdims=True)
    ks = np.zeros(N)
    for k, o in enumerate(scene.objects):
        if o.appearance.specular > 0:
            ks[hit & (gid == k)] = o.appearance.specular
    sel = ks > 0
    if sel.any():
        spec[sel] = ks[sel] * np.clip(np.sum(n[sel] * hvec[sel], 1), 0, 1) ** 40
    col = albedo * (L.ambient + L.diffuse * ndl * lit)[:, None] + (spec * (lit > 0.99))[:, None]
    col = col * L.tint[None]
    col[~hit] = 0.0
    return col


def finish_rgb(col: np.ndarray, H: int, W: int, rng: np.random.Generator, noise: bool = True) -> np.ndarray:
    """Float colours (H*W, 3) → uint8 image with exposure jitter, slight blur and sensor noise."""
    import cv2

    img = col.reshape(H, W, 3).astype(np.float32) * float(rng.uniform(0.9, 1.15))
    img = cv2.GaussianBlur(img, (3, 3), float(rng.uniform(0.3, 0.7)))
    if noise:
        img = img + rng.normal(0, rng.uniform(0.004, 0.015), img.shape).astype(np.float32)
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def render_open3d(scene: TableScene, camera: Camera, rng: np.random.Generator, shadows: bool = True,
                  noise: bool = True, nthreads: int = 1, rs=None) -> RenderResult:
    """Ray-cast one view of ``scene`` with Open3D (see module docstring for the outputs).

    Args:
        rs: a prebuilt :func:`build_raycasting_scene` (with plane) to reuse across views.
        noise: add sensor noise to the colour image (depth stays perfect; see :func:`stereo_noise`).
    """
    rs = build_raycasting_scene(scene) if rs is None else rs
    k = camera.intrinsics
    origin, dirs = camera_rays(camera)
    hits = rs.cast(origin, dirs, nthreads=nthreads)
    t = hits["t"]
    gid = hits["gid"]
    depth = np.where(np.isfinite(t), t, 0).astype(np.float32).reshape(k.height, k.width)
    n_obj = len(scene.objects)
    ids = np.where(np.isfinite(t) & (gid < n_obj), gid + 1, 0).astype(np.int32).reshape(k.height, k.width)
    col = shade(scene, camera, hits, origin, dirs, rs, rng, shadows=shadows, nthreads=nthreads)
    rgb = finish_rgb(col, k.height, k.width, rng, noise=noise)
    return RenderResult(rgb=rgb, depth=depth, ids=ids)


# --- SAPIEN ---------------------------------------------------------------------------------------------

_SAPIEN_OK: bool | None = None


def sapien_available() -> bool:
    """True when SAPIEN can create a render device (needs a Vulkan driver, e.g. Mesa lavapipe)."""
    global _SAPIEN_OK
    if _SAPIEN_OK is None:
        try:
            import sapien

            sapien.render.RenderSystem()
            _SAPIEN_OK = True
        except Exception:  # noqa: BLE001 - any failure means "no Vulkan device"
            _SAPIEN_OK = False
    return _SAPIEN_OK


def render_sapien(scene: TableScene, camera: Camera, rng: np.random.Generator, noise: bool = True,
                  shader: str = "trivial") -> RenderResult:
    """Render one view with a SAPIEN 3 camera (rasterised, Vulkan).

    Objects become render bodies with their base colour (patterns are not reproduced), the table a box with
    the texture's mean colour; one directional light with shadows plus ambient. Depth is the camera-frame z
    of SAPIEN's ``Position`` buffer (SAPIEN's camera looks along -z, so z_opencv = -z_gl); it matches
    :func:`render_open3d` to < 1e-6 m (tested).

    Shaders (measured on lavapipe, 224², 5 objects): ``trivial`` (flat albedo, no lighting) ~40 ms per view,
    ``default`` (lit, shadow-mapped) ~3.5 s — so the Open3D ray caster, which shades and shadows in
    ~10 ms, is the default renderer (``auto``).

    Raises:
        RuntimeError: no Vulkan device.
    """
    import sapien
    import trimesh

    from gflab.geometry import T_to_pq_wxyz

    if not sapien_available():
        raise RuntimeError("SAPIEN rendering needs a Vulkan device (install mesa-vulkan-drivers >= 25)")
    sapien.render.set_camera_shader_dir(shader)
    sc = sapien.Scene()
    L = scene.lighting
    sc.set_ambient_light(list(np.full(3, L.ambient) * L.tint))
    sc.add_directional_light(list(-L.direction), list(np.full(3, L.diffuse) * L.tint), shadow=True,
                             position=[0, 0, 1], shadow_scale=1.0, shadow_map_size=1024)
    mat = sapien.render.RenderMaterial(base_color=list(scene.plane_texture.reshape(-1, 3).mean(0)) + [1.0])
    mat.roughness = 0.9
    b = sc.create_actor_builder()
    b.add_box_visual(sapien.Pose([0, 0, -0.005]), half_size=[scene.plane_half, scene.plane_half, 0.005],
                     material=mat)
    b.build_static(name="table")
    import os
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        for k, o in enumerate(scene.objects):
            path = os.path.join(td, f"{k}.obj")
            trimesh.Trimesh(o.mesh.vertices, o.mesh.faces, process=False).export(path)
            m = sapien.render.RenderMaterial(base_color=list(o.appearance.color) + [1.0])
            m.roughness = 1.0 - 0.8 * o.appearance.specular
            m.metallic = 0.0
            b = sc.create_actor_builder()
            b.add_visual_from_file(path, material=m)
            p, q = T_to_pq_wxyz(o.T_world_object)
            b.initial_pose = sapien.Pose(p, q)
            b.build_static(name=f"obj{k}")
        k_in = camera.intrinsics
        cam = sc.add_camera("cam", k_in.width, k_in.height, fovy=1.0, near=0.02, far=10.0)
        cam.set_perspective_parameters(0.02, 10.0, k_in.fx, k_in.fy, k_in.cx + 0.5, k_in.cy + 0.5, 0.0)
        # SAPIEN camera frame: x forward, y left, z up. OpenCV → SAPIEN: columns (z, -x, -y).
        T_cv = camera.T_world_camera
        R_sp = np.stack([T_cv[:3, 2], -T_cv[:3, 0], -T_cv[:3, 1]], axis=1)
        T_sp = np.eye(4)
        T_sp[:3, :3] = R_sp
        T_sp[:3, 3] = T_cv[:3, 3]
        p, q = T_to_pq_wxyz(T_sp)
        cam.entity.set_pose(sapien.Pose(p, q))
        sc.update_render()
        cam.take_picture()
        rgba = cam.get_picture("Color")
        pos = cam.get_picture("Position")
        seg = cam.get_picture("Segmentation")
        name_of = {e.per_scene_id: e.name for e in sc.entities}
    z = -pos[..., 2]
    depth = np.where(z > 0, z, 0.0).astype(np.float32)  # background is cleared to 0 (w is shader-specific)
    ent = seg[..., 1]
    ids = np.zeros(ent.shape, np.int32)
    for eid in np.unique(ent):
        name = name_of.get(int(eid), "")
        if name.startswith("obj"):
            ids[ent == eid] = int(name[3:]) + 1
    col = np.clip(rgba[..., :3], 0, 1).reshape(-1, 3)
    rgb = finish_rgb(col, k_in.height, k_in.width, rng, noise=noise)
    return RenderResult(rgb=rgb, depth=depth, ids=ids)


# --- depth noise ----------------------------------------------------------------------------------------

def stereo_noise(depth: np.ndarray, rng: np.random.Generator, fx: float, baseline: float = 0.05,
                 subpixel: float = 0.08, sigma_at_half_m: tuple[float, float] = (0.0006, 0.0018),
                 edge_drop: float = 0.6, blob_rate: float = 1.5, speckle: float = 0.002,
                 left_band: bool = False) -> np.ndarray:
    """Corrupt a perfect z-depth map (H, W, float32 m, 0 invalid) like an active stereo camera.

    Effects: disparity quantisation (``subpixel`` px steps of d = fx·b/z), depth-dependent Gaussian noise
    (σ ∝ z², ``sigma_at_half_m`` at 0.5 m, with a smooth low-frequency component), occlusion shadows
    (pixels the right imager cannot see, to the left of foreground edges), random holes at depth edges
    (probability ``edge_drop``), ``Poisson(blob_rate)`` elliptical dropout blobs and isolated speckle
    dropouts. With ``left_band`` (full-frame D4xx images) pixels whose match would fall left of the
    right imager's frame (u - disparity < 0) are invalid too, the left-edge band of real RealSense depth.
    Invalid pixels are 0.

    Args:
        fx: focal length of this image in pixels (sets disparity and the edge/shadow widths).
        baseline: stereo baseline, metres (D435: 0.05).
    """
    import cv2

    z = depth.astype(np.float64).copy()
    H, W = z.shape
    valid = z > 0
    zs = np.where(valid, z, np.nan)
    # occlusion shadows: pixel x is hidden from the right imager if a pixel x+k has disparity larger by >= k
    disp = np.where(valid, fx * baseline / np.where(valid, z, 1), 0)
    occl = np.zeros_like(valid)
    kmax = int(min(W // 4, np.ceil(np.nanmax(disp) - np.nanmin(np.where(valid, disp, np.nan))) + 1)) if valid.any() else 0
    for k in range(1, max(kmax, 0) + 1):
        occl[:, :-k] |= disp[:, k:] - disp[:, :-k] >= k
    # quantised disparity and noise
    sigma = float(rng.uniform(*sigma_at_half_m))
    lowfreq = cv2.resize(rng.normal(size=(max(H // 32, 2), max(W // 32, 2))).astype(np.float32), (W, H),
                         interpolation=cv2.INTER_CUBIC)
    d_q = np.round(disp / subpixel) * subpixel
    zq = np.where(d_q > 0, fx * baseline / np.where(d_q > 0, d_q, 1), 0)
    zn = zq + (sigma * (zs / 0.5) ** 2) * (rng.normal(size=z.shape) + 0.5 * lowfreq)
    zn = np.where(valid, zn, 0)
    # edge holes
    z0 = np.nan_to_num(zs, nan=0.0)
    gx = np.abs(np.diff(z0, axis=1, prepend=z0[:, :1]))
    gy = np.abs(np.diff(z0, axis=0, prepend=z0[:1, :]))
    edge = ((gx > 0.01) | (gy > 0.01)).astype(np.uint8)
    r = max(1, int(round(W / 320)))
    edge = cv2.dilate(edge, np.ones((2 * r + 1, 2 * r + 1), np.uint8)).astype(bool)
    drop = (edge & (rng.random(z.shape) < edge_drop)) | occl | (rng.random(z.shape) < speckle)
    holes = np.zeros((H, W), np.uint8)
    for _ in range(rng.poisson(blob_rate)):
        c = (int(rng.integers(0, W)), int(rng.integers(0, H)))
        ax = (int(rng.uniform(0.003, 0.015) * W) + 1, int(rng.uniform(0.003, 0.015) * W) + 1)
        cv2.ellipse(holes, c, ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    drop |= holes.astype(bool)
    if left_band:
        drop |= np.arange(W)[None, :] - disp < 0
    zn[drop] = 0
    zn[(zn < 0.1) | (zn > 10)] = 0
    return zn.astype(np.float32)
