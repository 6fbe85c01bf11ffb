"""The shipped detector stays dark on an empty table: no grasp passes the default threshold on empty-table
captures (oblique D435i-like views with stereo noise, the run-time ``tiles`` crops)."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.types import Capture


def _empty_table_capture(seed: int) -> Capture:
    from gflab.data.synth import render as R
    from gflab.data.synth import scene as S

    rng = np.random.default_rng([0xE417, seed])
    table = S.make_table_scene(rng, [])
    cam = S.oblique_camera(rng, np.array([0.4, 0.0, 0.0]), azimuth_deg=(-80.0, 80.0))
    res = R.render_open3d(table, cam, rng, noise=True)
    depth = R.stereo_noise(res.depth, rng, cam.intrinsics.fx, left_band=True)
    return Capture(color=res.rgb, depth=depth.astype(np.float32), intrinsics=cam.intrinsics,
                   T_base_camera=cam.T_world_camera)


@pytest.mark.parametrize("seed", range(4))
def test_no_grasp_on_an_empty_table(seed):
    from gflab.grasp.predictor import GraspPredictor
    from gflab.pointcloud import build_scene_cloud
    from gflab.weights import default_weights

    cap = _empty_table_capture(seed)
    cloud = build_scene_cloud(cap)
    pred = GraspPredictor.from_checkpoint(default_weights(), policy="tiles")
    pred.set_capture(cap, cloud=cloud)
    res = pred.predict()  # default threshold
    assert len(res.grasps) == 0, [round(g.quality, 3) for g in res.grasps]
