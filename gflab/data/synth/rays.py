"""Ray casting against triangle meshes for the synthetic generator, with two interchangeable engines.

- ``open3d``: Open3D's ``RaycastingScene`` (Embree inside), the default wherever Open3D is installed.
- ``embree``: Embree through the small ``embreex`` binding, for machines that cannot hold Open3D (the lent
  GPU machines: no package registry, and Open3D's wheel is over what a call there can carry).

Both return the same hits (tested against each other): the first triangle along each ray, its geometry id
(the order meshes were added in) and its unit face normal ``cross(v1 - v0, v2 - v0)``. Pick one with the
environment variable ``GFLAB_RAYCASTER`` (``open3d`` | ``embree``); unset, Open3D is used when it imports.

Frames and units are the caller's (the generator works in the world frame, metres). A ray's ``t`` is in
units of its direction vector: with unit camera-z directions it is the z-depth.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from gflab.errors import DatasetError

#: Geometry id of a ray that hits nothing (Open3D's ``RaycastingScene.INVALID_ID``).
INVALID_ID = 2**32 - 1
ENGINES = ("open3d", "embree")
ENV_VAR = "GFLAB_RAYCASTER"


def default_engine() -> str:
    """The engine ``GFLAB_RAYCASTER`` names, else ``open3d`` when it imports, else ``embree``.

    Raises:
        DatasetError: the variable names an unknown engine, or neither engine is installed.
    """
    name = os.environ.get(ENV_VAR, "").strip().lower()
    if name:
        if name not in ENGINES:
            raise DatasetError(f"{ENV_VAR}={name!r}: unknown ray caster; use one of {', '.join(ENGINES)}")
        return name
    return _installed_engine()


@functools.lru_cache(maxsize=1)
def _installed_engine() -> str:
    """The first engine whose package imports (probed once per process: a scene builds several ray scenes)."""
    for engine, module in (("open3d", "open3d"), ("embree", "embreex")):
        try:
            __import__(module)
            return engine
        except ImportError:
            continue
    raise DatasetError("no ray caster for the synthetic generator: install open3d-cpu or embreex")


def _flat_rays(origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """Broadcast (..., 3) origins and directions; return them as contiguous (N, 3) float32 and the shape (...)."""
    o, d = np.broadcast_arrays(np.asarray(origins, np.float64), np.asarray(dirs, np.float64))
    shape = o.shape[:-1]
    return (np.ascontiguousarray(o.reshape(-1, 3), np.float32), np.ascontiguousarray(d.reshape(-1, 3), np.float32),
            shape)


class RayScene:
    """Triangle meshes to cast rays against; add every mesh first, then cast.

    Args:
        engine: ``open3d`` | ``embree``; None = :func:`default_engine`.
    """

    def __init__(self, engine: str | None = None) -> None:
        self.engine = engine or default_engine()
        if self.engine not in ENGINES:
            raise DatasetError(f"unknown ray caster {self.engine!r}; use one of {', '.join(ENGINES)}")
        self._count = 0
        if self.engine == "open3d":
            import open3d as o3d

            self._o3d = o3d
            self._rs = o3d.t.geometry.RaycastingScene()
        else:
            import embreex.rtcore_scene as rtcs

            self._rs = rtcs.EmbreeScene()
            self._meshes: list[object] = []  # keeps the embreex geometries alive
            self._normals: list[np.ndarray] = []  # per geometry: (F, 3) unit face normals (Embree gives none)

    def __len__(self) -> int:
        return self._count

    def add_triangles(self, vertices: np.ndarray, faces: np.ndarray) -> int:
        """Add one mesh: ``vertices`` (V, 3), ``faces`` (F, 3) vertex indices. Returns its geometry id."""
        v = np.ascontiguousarray(vertices, np.float32)
        f = np.asarray(faces, np.int64)
        gid = self._count
        self._count += 1
        if self.engine == "open3d":
            o3d = self._o3d
            return int(self._rs.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f.astype(np.uint32))))
        from embreex.mesh_construction import TriangleMesh

        a, b, c = (v[f[:, i]].astype(np.float64) for i in range(3))
        n = np.cross(b - a, c - a)
        self._normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30))
        self._meshes.append(TriangleMesh(self._rs, v, np.ascontiguousarray(f, np.int32)))
        return gid

    def cast(self, origins: np.ndarray, dirs: np.ndarray, nthreads: int = 1) -> dict[str, np.ndarray]:
        """First hit of each ray.

        Args:
            origins, dirs: (..., 3) ray origins and directions (broadcast against each other).
            nthreads: Open3D's worker threads (0 = all); Embree's binding casts on the calling thread.

        Returns:
            ``t`` (...) float64 ray parameter (inf = no hit), ``gid`` (...) int64 geometry id
            (:data:`INVALID_ID` = no hit), ``n`` (..., 3) float64 unit face normal (0 = no hit).
        """
        o, d, shape = _flat_rays(origins, dirs)
        if self.engine == "open3d":
            o3d = self._o3d
            out = self._rs.cast_rays(o3d.core.Tensor(np.concatenate([o, d], 1)), nthreads=nthreads)
            t = out["t_hit"].numpy().astype(np.float64)
            gid = out["geometry_ids"].numpy().astype(np.int64)
            hit = gid < self._count
            # Open3D's own normals: the same as Embree's computed ones to float32 rounding (tested)
            n = np.where(hit[:, None], out["primitive_normals"].numpy().astype(np.float64), 0.0)
        else:
            out = self._rs.run(o, d, output=1)
            gid = out["geomID"].astype(np.int64)
            prim = out["primID"].astype(np.int64)
            t = out["tfar"].astype(np.float64)
            hit = gid >= 0
            n = np.zeros((len(t), 3))
            for g in np.unique(gid[hit]):
                sel = gid == g
                n[sel] = self._normals[int(g)][prim[sel]]
        t = np.where(hit, t, np.inf)
        gid = np.where(hit, gid, INVALID_ID)
        return {"t": t.reshape(shape), "gid": gid.reshape(shape), "n": n.reshape(shape + (3,))}

    def occluded(self, origins: np.ndarray, dirs: np.ndarray, tnear: float = 0.0,
                 nthreads: int = 1) -> np.ndarray:
        """Whether anything lies along each ray beyond ``tnear`` (same units as ``t``): (...) bool."""
        o, d, shape = _flat_rays(origins, dirs)
        if self.engine == "open3d":
            o3d = self._o3d
            occ = self._rs.test_occlusions(o3d.core.Tensor(np.concatenate([o, d], 1)), tnear=tnear,
                                           nthreads=nthreads).numpy().astype(bool)
        else:
            # Embree's binding has no tnear: start the rays that far along instead (the same segment)
            occ = self._rs.run(np.ascontiguousarray(o + d * np.float32(tnear), np.float32), d, query="OCCLUDED") >= 0
        return occ.reshape(shape)
