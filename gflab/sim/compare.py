"""The reconstruction's own check: the same plan replayed in the scene of true meshes and in the scene rebuilt from
the capture's point cloud exactly as for a real capture (:func:`gflab.sim.objects.objects_for_replay`, height map),
and how far the rebuilt visible surface lies from the true one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gflab.results import DetectResult
from gflab.sim.judge import ReplayConfig
from gflab.types import GraspPlan, ReplayResult


@dataclass(frozen=True)
class ReconstructionCheck:
    """One plan replayed twice. ``surface_error_m``: mean distance from the reconstruction's upward faces (what the
    camera saw of each object) to the nearest true mesh surface, metres (NaN when not computed)."""

    true: ReplayResult
    reconstructed: ReplayResult
    surface_error_m: float

    @property
    def agree(self) -> bool:
        """Both replays end with the same verdict (success or not)."""
        return bool(self.true.success) == bool(self.reconstructed.success)


def _top_face_samples(objects, step: float = 0.005) -> np.ndarray:
    """Points on the upward faces of reconstructed objects' pieces (base frame), about ``step`` apart: a grid over
    each piece's top, kept inside its outline (the convex hull of its corners in xy; the middle of a piece too small
    for the grid)."""
    import shapely
    from shapely.geometry import MultiPoint

    out = []
    for o in objects:
        for v in o.pieces or ():
            vb = v + o.T_base_object[:3, 3]
            lo, hi = vb.min(axis=0), vb.max(axis=0)
            xs = np.arange(lo[0], hi[0] + 1e-9, step) if hi[0] - lo[0] > step else np.array([(lo[0] + hi[0]) / 2])
            ys = np.arange(lo[1], hi[1] + 1e-9, step) if hi[1] - lo[1] > step else np.array([(lo[1] + hi[1]) / 2])
            X, Y = np.meshgrid(xs, ys)
            X, Y = X.ravel(), Y.ravel()
            inside = shapely.contains_xy(MultiPoint(vb[:, :2]).convex_hull.buffer(1e-9), X, Y)
            if inside.any():
                X, Y = X[inside], Y[inside]
            else:
                X, Y = np.array([(lo[0] + hi[0]) / 2]), np.array([(lo[1] + hi[1]) / 2])
            out.append(np.stack([X, Y, np.full(X.size, hi[2])], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3))


def surface_error(reconstructed, true_objects) -> float:
    """Mean distance (m) from the reconstruction's upward faces to the nearest true mesh surface (Open3D's ray-casting
    scene's distance query)."""
    import open3d as o3d

    pts = _top_face_samples(reconstructed)
    if not len(pts):
        return float("nan")
    rs = o3d.t.geometry.RaycastingScene()
    n = 0
    for o in true_objects:
        v, f = o.load_mesh()
        if f is None:
            continue
        vb = (v @ o.T_base_object[:3, :3].T + o.T_base_object[:3, 3]).astype(np.float32)
        rs.add_triangles(o3d.core.Tensor(vb), o3d.core.Tensor(np.asarray(f, np.uint32)))
        n += 1
    if not n:
        return float("nan")
    return float(np.mean(rs.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()))


def compare_reconstruction(det: DetectResult, plan: GraspPlan, config: ReplayConfig = ReplayConfig()
                           ) -> ReconstructionCheck:
    """Replay ``plan`` with the capture's true objects (``scene.json``) and with the objects rebuilt from its cloud."""
    from gflab.sim.objects import objects_for_replay, objects_from_scene_json
    from gflab.sim.replay import replay_plan

    true_objs = objects_from_scene_json(det.capture.path)
    rebuilt = objects_for_replay(det.geometry(), None, calibrated=False)
    r_true = replay_plan(plan, true_objs, config=config)
    r_rec = replay_plan(plan, rebuilt.objects, config=config, table_z=rebuilt.table_z)
    return ReconstructionCheck(r_true, r_rec, surface_error(rebuilt.objects, true_objs))
