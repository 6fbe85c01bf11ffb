"""Stills of the 3-D view rendered from a recording by Rerun's headless viewer (needs a Vulkan device)."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.sim.scene import vulkan_available


@pytest.mark.skipif(not vulkan_available(), reason="no Vulkan device for Rerun's headless viewer")
def test_stills_show_the_grasp_moments(tmp_path, capfd):
    import cv2

    from gflab.grasp.reference import ReferencePredictor
    from gflab.pipeline import run_grasp
    from pathlib import Path

    scene = Path(__file__).resolve().parents[1] / "samples" / "scene01"
    run = run_grasp(scene, out=tmp_path / "run", predictor=ReferencePredictor(), verbose=False, stills=True)
    imgs = {n: cv2.imread(str(tmp_path / "run" / f"still_{n}.png")) for n in ("pregrasp", "closed", "lifted")}
    assert all(i is not None and i.std() > 10 for i in imgs.values())  # rendered, not blank
    # the arm moves between the moments: the pictures differ
    assert np.abs(imgs["closed"].astype(int) - imgs["lifted"].astype(int)).mean() > 1.0
    assert run.replay is not None
    err = capfd.readouterr().err  # the viewer process's start-up logs stay out of the user's terminal
    assert " INFO " not in err and "Listening for gRPC" not in err, err[-1500:]
