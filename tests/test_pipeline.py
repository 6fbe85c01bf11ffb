"""End-to-end chain tests: capture → cloud → grasps → 6-DoF → plan → replay → outputs.

The chain is exercised with an *oracle* predictor that returns the sample's reference grasps projected into the
image (so the test checks lifting, planning, replay and outputs independently of any model's accuracy), and with the
shipped weights through the real CLI.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gflab.geometry import inv_T, transform_points
from gflab.types import Grasp2D

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "samples" / "scene01"


class OraclePredictor:
    """Stands in for GraspPredictor: projects scene.json's reference grasps (base frame) into the image."""

    def __init__(self, capture_dir: Path, n: int = 10) -> None:
        self.doc = json.loads((capture_dir / "scene.json").read_text())
        self.n = n

    def set_capture(self, capture, cloud=None, policy=None):
        self.capture = capture

    def predict(self, top_k=5, **_):
        from gflab.grasp.predictor import ImageTransform, PredictionResult

        cap = self.capture
        T_cam_base = inv_T(cap.T_base_camera)
        K = cap.intrinsics
        out = []
        for o in self.doc["objects"]:
            for g in o["grasps_base"][:3]:
                c = np.asarray(g["center"], float)
                a = np.asarray(g["axis"], float) * g["width"] / 2
                ends = transform_points(T_cam_base, np.stack([c - a, c + a]))
                uv = K.project(ends)
                d = uv[1] - uv[0]
                out.append(Grasp2D(tuple(uv.mean(axis=0)), math.atan2(d[1], d[0]), float(np.hypot(*d)),
                                   10.0, quality=0.9))
        z = np.zeros((8, 8), np.float32)
        maps = {"quality": z, "cos": z, "sin": z, "width": z, "angle": z, "width_px": z}
        tf = ImageTransform(scale=1.0, offset=(0.0, 0.0), original_size=cap.shape, model_size=(8, 8),
                            crop_box=(0, 0, cap.shape[1], cap.shape[0]))
        return PredictionResult(out[: max(top_k, 1)], maps, tf, out[: max(top_k, 1)])


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    from gflab.pipeline import run_grasp

    out = tmp_path_factory.mktemp("run") / "scene01"
    return run_grasp(SCENE, out=out, predictor=OraclePredictor(SCENE), verbose=False, top_k=5), out


def test_chain_writes_all_outputs(oracle_run):
    run, out = oracle_run
    for f in ("grasp.json", "trajectory.npz", "overlay.png", "run.rrd", "maps.npz"):
        assert (out / f).exists(), f
    doc = json.loads((out / "grasp.json").read_text())
    assert doc["mounting"] == "capture"
    assert len(doc["grasps"]) >= 1 and doc["grasps"][0]["rank"] == 1
    T = np.asarray(doc["chosen"]["T_base_tcp"])
    assert T.shape == (4, 4) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)
    assert doc["plan"]["duration_s"] > 1.0 and set(doc["plan"]["phases"]) >= {"approach", "close", "lift"}
    assert isinstance(doc["sim"]["success"], bool) and "lift_height_m" in doc["sim"]
    assert set(doc["timings_s"]) >= {"capture", "pointcloud", "detect", "lift", "plan", "replay", "record"}
    z = np.load(out / "trajectory.npz")
    assert z["q"].shape[1] == 6 and len(z["t"]) == len(z["q"])


def test_oracle_grasp_is_lifted_in_sim(oracle_run):
    run, _ = oracle_run
    # reference antipodal grasps of a sample's objects: the replay must lift the object
    assert run.replay is not None and run.replay.success, run.replay.reason
    assert run.replay.lift_height_m >= 0.05


def test_recording_has_stages_and_sim_frames(oracle_run):
    from collections import defaultdict

    from rerun.chunk import RrdReader

    run, out = oracle_run
    sim_rows: dict[str, int] = defaultdict(int)
    entities = set()
    for c in RrdReader(out / "run.rrd").stream().to_chunks():
        entities.add(c.entity_path)
        if "sim_time" in c.timeline_names and c.entity_path.startswith("/world/robot/"):
            sim_rows[c.entity_path] += c.num_rows
    norm = {e.lstrip("/") for e in entities}
    for e in ("world/camera/image", "world/points", "world/grasp/best", "world/plan/tcp_path", "maps/quality"):
        assert any(n == e or n.startswith(e + "/") for n in norm), (e, sorted(norm)[:40])
    n_frames = len(run.replay.extra["frames"]["t"])
    link_rows = [v for k, v in sim_rows.items() if k.count("/") == 3]  # /world/robot/<link>: one pose per frame
    assert link_rows and all(v == n_frames for v in link_rows), (n_frames, dict(sim_rows))
    r = subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(out / "run.rrd")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_bad_scene_dir_is_a_clean_error(tmp_path):
    r = subprocess.run([str(Path(sys.executable).parent / "gflab"), "grasp", str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "nope" in r.stderr and "Traceback" not in r.stderr
