"""Thin standing objects (a pen, a marker stood on its end): a known answer for the whole chain.

The scene is the project's own ray-cast capture of one thin square stick standing on the table, with its true box
mesh in ``scene.json`` so that the replay judges the grasp on the true geometry (not the scene rebuilt from the
capture). The shipped weights must close the jaw across the stick in its top part, from above, and the stick must
come up in every perturbed trial: it neither tips while the pads close nor slips out.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gflab.capture import save_capture
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.types import CameraIntrinsics

K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
XY = (0.40, 0.05)


def stick_capture(folder: Path, width_m: float, height_m: float) -> BoxSpec:
    """Write a capture folder of one ``width_m`` × ``width_m`` × ``height_m`` stick standing at ``XY`` (1 mm depth
    noise), with its true mesh; returns the stick."""
    import trimesh

    stick = BoxSpec((width_m, width_m, height_m), XY, math.radians(20), (30, 30, 200))
    cap = box_table_capture([stick], camera_pose((0.05, 0.0, 0.75), (0.40, 0.0, 0.0)), K, depth_noise=0.001, seed=1)
    save_capture(cap, folder, overwrite=True)
    (folder / "meshes").mkdir()
    trimesh.creation.box(extents=stick.size).export(folder / "meshes" / "stick.obj")
    doc = {"objects": [{"id": "stick", "mesh": "meshes/stick.obj", "T_base_object": stick.T_world_box.tolist()}]}
    (folder / "scene.json").write_text(json.dumps(doc))
    return stick


@pytest.mark.slow
@pytest.mark.parametrize("width_m, height_m", [(0.015, 0.13), (0.010, 0.12)])
def test_a_thin_standing_stick_is_pinched_near_its_top_and_lifted(tmp_path, width_m, height_m):
    from gflab.pipeline import run_grasp

    stick_capture(tmp_path / "scene", width_m, height_m)
    run = run_grasp(tmp_path / "scene", out=tmp_path / "run", verbose=False, render=False, trials=3)
    assert run.plan is not None and run.replay is not None
    tcp = np.asarray(run.plan.T_base_tcp, float)
    assert np.linalg.norm(tcp[:2, 3] - np.array(XY)) < 0.005  # on the stick's axis
    below_top = height_m - tcp[2, 3]
    assert 0.005 < below_top < 0.04  # the pads around its top part, their tips well above the table
    assert tcp[2, 2] < -0.95  # from above: the approach axis points down
    doc = json.loads((tmp_path / "run" / "grasp.json").read_text())
    assert abs(doc["chosen"]["object_width_m"] - width_m) < 0.004  # the jaw closes across the stick
    assert doc["sim"]["judged_in"] == "scene.json"  # the true box, not the rebuilt one
    assert run.trial_successes == (True, True, True), run.replay.extra.get("outcome")


@pytest.mark.slow
def test_a_stick_too_thin_for_a_closing_line_is_skipped_with_that_reason(tmp_path):
    """6 mm across (5 px in the image): too few points on its sides for an antipodal line, so no grasp is made on it;
    the error counts the reasons in the overlay legend's words, and no run folder is written."""
    from gflab.errors import NoGraspError
    from gflab.pipeline import run_grasp

    stick_capture(tmp_path / "scene", 0.006, 0.12)
    with pytest.raises(NoGraspError, match=r"no feasible grasp: .*\(.*\d+ no closing line"):
        run_grasp(tmp_path / "scene", out=tmp_path / "run", verbose=False, render=False)
    assert not (tmp_path / "run").exists()
