"""The parameter-free floors: known answers on drawn depth images, and their place in the registry."""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch

from gflab.grasp.baselines import baseline_config, geometric_grasps, is_parameter_free
from gflab.grasp.maps import decode_maps
from gflab.grasp.registry import create_model, list_models


def _table_with_box(angle_deg: float, size=(60, 20), centre=(130.0, 90.0)) -> np.ndarray:
    """A tilted table (depth rising 8 cm across the image) with a 4 cm tall rotated box."""
    yy, xx = np.mgrid[0:224, 0:224]
    depth = 0.6 + 0.08 * yy / 223 + 0.01 * xx / 223
    box = cv2.boxPoints((centre, size, angle_deg)).astype(np.int32)
    m = np.zeros((224, 224), np.uint8)
    cv2.fillPoly(m, [box], 1)
    return (depth - 0.04 * m).astype(np.float32)


def test_geometric_rule_known_answer():
    d = _table_with_box(30.0)
    (cx, cy, ang, w, score), = geometric_grasps(d - d.mean())
    assert abs(cx - 130) < 1.5 and abs(cy - 90) < 1.5
    # OpenCV's box angle rotates the 60 px side by 30 deg; the minor axis (20 px) is perpendicular to it
    minor = math.radians(30 + 90)
    diff = (ang - minor) % math.pi
    assert min(diff, math.pi - diff) < math.radians(3)
    assert 20 <= w <= 20 * 1.1 + 4
    assert score == 1.0


def test_geometric_model_maps_decode_to_the_rule():
    d = _table_with_box(-20.0, size=(70, 24), centre=(80.0, 150.0))
    x = torch.zeros(1, 4, 224, 224)
    x[0, 0] = torch.from_numpy(np.clip(d - d.mean(), -1, 1))
    net = create_model("geometric")
    out = net(x)
    g, = decode_maps(*(out[k][0, 0].numpy() for k in ("quality", "cos", "sin", "width")),
                     width_norm=baseline_config("geometric")["width_norm"], top_k=1, threshold=0.0)
    cx, cy, ang, w, _ = geometric_grasps(x[0, 0].numpy())[0]
    assert abs(g.center[0] - cx) < 1.5 and abs(g.center[1] - cy) < 1.5
    assert abs(g.width - w) < 1.0
    diff = (g.angle - ang) % math.pi
    assert min(diff, math.pi - diff) < math.radians(2)


def test_empty_table_gives_no_segment_and_baselines_are_registered():
    d = _table_with_box(0.0, size=(0, 0))
    assert geometric_grasps(d - d.mean()) == []
    assert {"geometric", "center_guess"} <= set(list_models())
    for name in ("geometric", "center_guess"):
        assert is_parameter_free(create_model(name))
    assert not is_parameter_free(create_model("ggcnn"))
    out = create_model("center_guess")(torch.zeros(2, 4, 224, 224))
    g, = decode_maps(*(out[k][1, 0].numpy() for k in ("quality", "cos", "sin", "width")), top_k=1, threshold=0.0)
    assert abs(g.center[0] - 111.5) <= 1 and abs(g.center[1] - 111.5) <= 1 and abs(g.width - 56) < 1


def test_the_geometric_rule_drives_the_grasp_pipeline():
    """``--weights geometric`` runs the whole detection of ``gflab grasp`` with the rule instead of a network."""
    from pathlib import Path

    from gflab.grasp.baselines import GeometricBaseline
    from gflab.pipeline import load_predictor, run_detect

    assert isinstance(load_predictor("geometric").model, GeometricBaseline)
    det = run_detect(Path(__file__).resolve().parents[2] / "samples" / "scene01", weights="geometric")
    assert det.weights == "geometric" and len(det.poses) >= 1
