"""The metric "tiles" crop policy: tile size from depth and intrinsics, exact mapping back, merging across tiles."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gflab.grasp.predictor import GraspPredictor
from gflab.types import CameraIntrinsics, Capture


class BatchMarkerModel(nn.Module):
    """Per batch element: a quality peak on the centroid of the raised (nearer) region of the depth channel."""

    def forward(self, inp: torch.Tensor) -> dict[str, torch.Tensor]:
        B, _, h, w = inp.shape
        yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                                indexing="ij")
        q = torch.zeros(B, 1, h, w)
        for b in range(B):
            d = inp[b, 0]
            wts = torch.clamp(d.median() - d, min=0.0)
            if wts.max() < 0.02:  # no object in this tile
                continue
            wts = torch.where(wts > 0.5 * wts.max(), wts, torch.zeros_like(wts))
            cx, cy = float((wts * xx).sum() / wts.sum()), float((wts * yy).sum() / wts.sum())
            q[b, 0] = torch.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 6.0 ** 2))
        z = torch.zeros_like(q)
        return {"quality": q, "cos": z + 1.0, "sin": z, "width": z + 0.2}


def _capture(boxes: list[tuple[int, int]], z_table: float = 0.8, fx: float = 600.0) -> Capture:
    H, W = 480, 640
    depth = np.full((H, W), z_table, np.float32)
    rgb = np.full((H, W, 3), 150, np.uint8)
    for u, v in boxes:
        depth[v - 15:v + 16, u - 15:u + 16] = z_table - 0.05
        rgb[v - 15:v + 16, u - 15:u + 16] = (200, 30, 30)
    K = CameraIntrinsics(W, H, fx, fx, (W - 1) / 2, (H - 1) / 2)
    return Capture(rgb, depth, K)


def test_tile_side_is_metric_and_tiles_cover_workspace():
    cap = _capture([(100, 120), (540, 380)])
    p = GraspPredictor(BatchMarkerModel(), {"width_norm": 100.0, "size": 224}, tile_m=0.35)
    tfs = p.tiles_for(cap, (85, 105, 555, 395))
    side = round(0.35 * 600.0 / 0.8)  # the roi's median depth is the table's
    assert all(abs((t.crop_box[2] - t.crop_box[0]) - side) <= 1 for t in tfs)
    assert len(tfs) >= 4
    # every roi corner is inside some tile
    for u, v in [(85, 105), (555, 105), (85, 395), (555, 395)]:
        assert any(t.crop_box[0] <= u < t.crop_box[2] and t.crop_box[1] <= v < t.crop_box[3] for t in tfs)


def test_tiles_find_both_far_apart_objects_in_original_pixels():
    from gflab.pointcloud import build_scene_cloud

    cap = _capture([(100, 120), (540, 380)])
    cloud = build_scene_cloud(cap)
    p = GraspPredictor(BatchMarkerModel(), {"width_norm": 100.0, "size": 224}, policy="tiles")
    p.set_capture(cap, cloud)
    res = p.predict(top_k=5, threshold=0.1, min_distance=10)
    centres = np.array([g.center for g in res.grasps])
    for u, v in [(100, 120), (540, 380)]:
        d = np.hypot(centres[:, 0] - u, centres[:, 1] - v).min()
        assert d <= 1.5, (u, v, centres)
    # merged across overlapping tiles: no two returned grasps closer than the minimum distance
    for i in range(len(centres)):
        for j in range(i + 1, len(centres)):
            assert np.hypot(*(centres[i] - centres[j])) > 10 / res.transform.scale - 1e-6
