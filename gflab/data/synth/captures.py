"""Synthetic RGB-D capture folders (gflab's capture format) with full ground truth.

The world frame of a capture scene *is* the robot base frame: z up, the table top is z = 0 and the RM65-B
base stands on the table at the origin, x pointing towards the objects. Objects rest in stable poses
0.25–0.38 m from the base axis (|y| ≤ 0.12 m), inside the arm's top-down reach band (0.20–0.42 m), and an
oblique RealSense D435i-like camera (640×480, fx≈fy≈615) looks at them from 0.5–0.7 m, from the side
opposite or beside the robot.

Folder written by :func:`make_capture_scene`::

    color.png      8-bit RGB 640×480
    depth.png      uint16, depth_scale 1000 (mm), 0 = invalid; D435i-like noise and holes unless noise=False
    camera.json    {width, height, fx, fy, cx, cy, depth_scale, T_base_camera (4×4), device}
    scene.json     ground truth: objects (id, source, mesh file, scale, T_base_object, mass), table plane,
                   reference antipodal grasps per object (base frame), how it was made
    mask.png       uint8 instance map: 0 = table, k = scene.json objects[k-1]
    meshes/<id>.obj  each object's mesh in its own frame, metres (already scaled: apply T_base_object only)
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from gflab.errors import DatasetError
from gflab.sim.materials import nominal_mass

REACH_BAND = (0.20, 0.42)
PLACE_BAND = (0.25, 0.38)


def make_capture_scene(out_dir: Path, seed: int, split: str = "test", n_objects: int = 3,
                       noise: bool = True, min_grasps: int = 5, pool: list[str] | None = None) -> Path:
    """Write a synthetic capture folder ``out_dir`` (replaced if it exists) and return its path.

    Args:
        out_dir: the capture folder to create.
        seed: everything (objects, poses, looks, camera, noise) follows from it.
        split: object split the objects come from (``test`` = objects unseen in training).
        n_objects: objects on the table.
        noise: D435i-like depth noise/holes and RGB sensor noise (False: perfect depth).
        min_grasps: objects with fewer reference antipodal grasps are swapped for others.
        pool: the object ids to draw from instead of the split's (e.g. :func:`gflab.data.synth.objects.user_objects`
            of a folder of meshes; ``split`` is then only a label, "user").

    Raises:
        DatasetError: bad split/count, or no valid layout was found.
    """
    import cv2

    from . import labels as Lb
    from . import render as R
    from . import scene as S
    from .objects import list_objects, object_source

    if split not in ("train", "test", "all", "user"):
        raise DatasetError(f"capture split {split!r}: use train, test, all or user")
    if not 1 <= n_objects <= 8:
        raise DatasetError(f"n_objects={n_objects}: use 1..8")
    out_dir = Path(out_dir)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xCA97,
                                                        {"train": 1, "test": 2, "all": 3, "user": 4}[split]]))
    pool = list(pool) if pool is not None else list_objects(split)
    if len(pool) < n_objects:
        raise DatasetError(f"n_objects={n_objects}: the object set has only {len(pool)} objects")
    spec = Lb.LabelGripper.for_robot()  # reference grasps for the robot's own gripper

    def in_band(o) -> bool:
        v = o.world_vertices()[:, :2]
        r = np.hypot(v[:, 0], v[:, 1])
        c = o.T_world_object[:2, 3]
        return bool(PLACE_BAND[0] <= math.hypot(*c) <= PLACE_BAND[1] and abs(c[1]) <= 0.12
                    and r.min() >= REACH_BAND[0] - 0.02 and r.max() <= REACH_BAND[1] + 0.03 and c[0] > 0)

    chosen = [str(x) for x in rng.choice(pool, size=n_objects, replace=False)]
    scene = None
    for _ in range(30):
        placed = S.arrange_objects(rng, chosen, center=(0.315, 0.0), half_extent=(0.07, 0.12), gap=0.02,
                                   scale_range=(0.045, 0.11), accept=in_band)
        if len(placed) < n_objects:
            chosen = [str(x) for x in rng.choice(pool, size=n_objects, replace=False)]
            continue
        scene = S.make_table_scene(rng, placed)
        rs = R.build_raycasting_scene(scene)
        grasps = [Lb.antipodal_grasps(scene, k, rng, spec, rs_world=rs) for k in range(n_objects)]
        bad = [k for k, g in enumerate(grasps) if len(g) < min_grasps]
        if not bad:
            break
        spare = [p for p in pool if p not in chosen]
        if not spare:  # a small object set: try another layout of the same objects
            continue
        for k in bad:  # swap ungraspable objects for other ones
            chosen[k] = str(rng.choice(spare))
        scene = None
    if scene is None:
        raise DatasetError(f"{out_dir}: no valid capture layout for seed {seed}")

    centroid = np.mean([o.T_world_object[:3, 3] for o in scene.objects], axis=0)
    target = np.array([centroid[0], centroid[1], 0.02])
    for _ in range(50):
        cam = S.oblique_camera(rng, target, azimuth_deg=(-80.0, 80.0))
        res = R.render_open3d(scene, cam, rng, noise=noise, rs=rs)
        uv, z = cam.project_world(np.array([o.T_world_object[:3, 3] for o in scene.objects]))
        k = cam.intrinsics
        ok = True
        for i, (p, zi) in enumerate(zip(uv, z)):
            u, v = int(round(p[0])), int(round(p[1]))
            if not (zi > 0 and 0 <= u < k.width and 0 <= v < k.height and res.ids[v, u] == i + 1):
                ok = False
        if ok:
            break
    else:
        raise DatasetError(f"{out_dir}: no camera pose sees every object (seed {seed})")

    depth = R.stereo_noise(res.depth, rng, cam.intrinsics.fx, left_band=True) if noise else res.depth
    depth_mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)

    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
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
    objs_json: list[dict[str, Any]] = []
    import trimesh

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
    scene_json = {
        "kind": "gflab synthetic capture", "seed": int(seed), "split": split, "noise": bool(noise),
        "frame": "base (robot base on the table at the origin, z up, x towards the objects)",
        "table": {"plane_base": [0.0, 0.0, 1.0, 0.0], "z": 0.0, "note": "table top is z = 0 in the base frame"},
        "robot": {"base_position": [0.0, 0.0, 0.0], "reach_band_m": list(REACH_BAND)},
        "objects": objs_json, "mask": "mask.png",
        "reference_grasps": "top-down antipodal grasps (gflab.data.synth.labels): center (contact midpoint), "
                            "axis (closing direction), width (contact distance) and depth below the top, metres",
        "gripper": {"max_open": spec.max_open, "jaw": spec.jaw, "mu": spec.mu},
        "made_by": f"gflab.data.synth.captures.make_capture_scene(out_dir, seed={int(seed)}, split={split!r}, "
                   f"n_objects={n_objects}, noise={bool(noise)})",
    }
    (tmp / "scene.json").write_text(json.dumps(scene_json, indent=1))
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    os.replace(tmp, out_dir)
    return out_dir
