"""The rim of a container wall is not an object (gflab.pointcloud.hanging.is_wall_rim): known answers on point sets
built for the purpose, and on a dense tote scene of the project's generator where the rim of the tote's near wall
had been a cluster."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.pointcloud.hanging import is_wall_rim
from gflab.pointcloud.plane import TablePlane


def _plane() -> TablePlane:
    """The table z = 0 of a frame with z up (the tests' stand-in for the camera frame)."""
    return TablePlane(normal=np.array([0.0, 0.0, 1.0]), offset=0.0, inliers=np.zeros(0, int), inlier_fraction=1.0,
                      origin=np.zeros(3), axes=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))


def _slab(x: tuple[float, float], y: tuple[float, float], z: tuple[float, float], step: float = 0.002) -> np.ndarray:
    """Points filling a box [x0, x1] × [y0, y1] × [z0, z1] on a grid of ``step`` metres."""
    g = [np.arange(a, b + 1e-9, step) if b > a else np.array([a]) for a, b in (x, y, z)]
    return np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)


RIM = _slab((0.0, 0.20), (0.0, 0.006), (0.09, 0.092))  # 20 cm long, 6 mm wide, at 9 cm: the top of a wall


def test_a_thin_long_strip_high_above_the_table_is_a_rim() -> None:
    assert is_wall_rim(RIM, [], _plane())


def test_an_object_against_the_wall_under_a_short_stretch_of_the_rim_leaves_it_a_rim() -> None:
    against = _slab((0.02, 0.06), (-0.04, 0.0), (0.0, 0.05))  # 4 cm of the rim's 20 cm
    assert is_wall_rim(RIM, [against], _plane())


@pytest.mark.parametrize("what, points, others", [
    ("a pen lying on the table", _slab((0.0, 0.15), (0.0, 0.008), (0.0, 0.008)), []),
    ("a strip on top of a box: a stack", RIM, [_slab((-0.01, 0.21), (-0.03, 0.03), (0.0, 0.088))]),
    ("a strip too wide for a wall", _slab((0.0, 0.20), (0.0, 0.03), (0.09, 0.092)), []),
    ("a strip too short for a wall", _slab((0.0, 0.10), (0.0, 0.006), (0.09, 0.092)), []),
    ("a strip lower than 4 cm", _slab((0.0, 0.20), (0.0, 0.006), (0.03, 0.032)), []),
])
def test_what_is_not_a_rim(what: str, points: np.ndarray, others: list[np.ndarray]) -> None:
    assert not is_wall_rim(points, others, _plane()), what


@pytest.mark.slow
def test_the_rim_of_a_tote_in_a_generated_dense_scene_is_left_out(tmp_path) -> None:
    """Dense scene 18 of development trial set 110 (the project's generator, development objects): the tote's near
    wall shows its outer face and its top; the top, 6-8 mm wide and 25 cm long at 8-9 cm, had been a cluster that
    drew the best-ranked candidate ('wrong object' in the replay). With the rule it is gone and every other cluster
    stays; its points stay in the cloud."""
    from gflab.bench.sim import scene_seeds
    from gflab.capture import load_capture
    from gflab.data.synth.captures import make_capture_scene
    from gflab.pointcloud import build_scene_cloud
    from gflab.pointcloud.clusters import thin_and_long

    cap = load_capture(make_capture_scene(tmp_path / "dense", scene_seeds(110, 60)[17], split="test-dev",
                                          kind="dense"))
    ruled, unruled = build_scene_cloud(cap), build_scene_cloud(cap, drop_rims=False)

    def strip(c) -> bool:
        return thin_and_long(c.points, unruled.plane) and float(np.percentile(unruled.plane.height(c.points), 5)) > 0.04

    rims = [c for c in unruled.clusters if strip(c)]
    assert len(rims) == 1
    assert len(ruled.clusters) == len(unruled.clusters) - 1
    assert not any(strip(c) for c in ruled.clusters)
    kept = {tuple(np.round(c.centroid, 6)) for c in ruled.clusters}
    assert kept == {tuple(np.round(c.centroid, 6)) for c in unruled.clusters if c is not rims[0]}
    assert len(ruled.points) == len(unruled.points)
