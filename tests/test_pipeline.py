"""End-to-end chain tests: capture → cloud → grasps → 6-DoF → plan → replay → outputs.

The chain is exercised with the reference (oracle) predictor that returns the sample's reference grasps projected into
the image (so the test checks lifting, planning, replay and outputs independently of any model's accuracy), and with
the shipped weights through the real CLI in a subprocess.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gflab.grasp.reference import ReferencePredictor

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "samples" / "scene01"


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    from gflab.pipeline import run_grasp

    out = tmp_path_factory.mktemp("run") / "scene01"
    return run_grasp(SCENE, out=out, predictor=ReferencePredictor(), verbose=False, top_k=5), out


def test_chain_writes_all_outputs(oracle_run):
    run, out = oracle_run
    for f in ("grasp.json", "trajectory.npz", "geometry.npz", "overlay.png", "run.rrd", "maps.npz"):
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
    # the simulated bodies are drawn, each with its shape, at its replayed poses
    for name in run.replay.frames.object_names:
        assert f"world/sim_objects/{name}/mesh" in norm, (name, sorted(n for n in norm if "sim_objects" in n))
    n_frames = len(run.replay.frames)
    link_rows = [v for k, v in sim_rows.items() if k.count("/") == 3]  # /world/robot/<link>: one pose per frame
    assert link_rows and all(v == n_frames for v in link_rows), (n_frames, dict(sim_rows))
    r = subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(out / "run.rrd")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_bad_scene_dir_is_a_clean_error(tmp_path):
    r = subprocess.run([str(Path(sys.executable).parent / "gflab"), "grasp", str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert "nope" in r.stderr and "Traceback" not in r.stderr


def test_top_k_bounds_the_candidates(oracle_run, tmp_path):
    from gflab.pipeline import run_detect

    det = run_detect(SCENE, predictor=ReferencePredictor(per_object=5), top_k=2)
    assert len(det.poses) == 2 and len(det.collision_free) == 2
    run, _ = oracle_run
    assert len(run.detect.poses) <= 5 and all(a.rank <= 5 for a in run.attempts)


def test_replay_needs_only_the_run_folder(oracle_run, tmp_path):
    """`gflab replay` rebuilds the scene from geometry.npz and the plan from trajectory.npz: it runs with the capture
    folder gone and no weights, and gives the same verdict as the chain (a replay is deterministic)."""
    from gflab.pipeline import replay_run
    from gflab.runs import load_run

    run, out = oracle_run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    doc = json.loads((copy / "grasp.json").read_text())
    doc["scene"] = str(tmp_path / "moved-away")  # the capture is not at hand any more
    doc["mounting"] = "virtual"  # so the objects come from the saved clusters, not scene.json
    (copy / "grasp.json").write_text(json.dumps(doc))
    saved = load_run(copy)
    assert len(saved.geometry.object_points) == len(run.detect.cloud.clusters)
    np.testing.assert_allclose(saved.plan.trajectory.q, run.plan.trajectory.q)
    result = replay_run(copy, verbose=False)
    assert json.loads((copy / "grasp.json").read_text())["sim"]["success"] == result.success
    assert (copy / "run.rrd").stat().st_size > 0


def test_cli_grasp_on_the_bundled_sample(tmp_path):
    """`gflab grasp samples/scene01` with the shipped weights, as a user runs it: exit 0 and a complete run folder."""
    out = tmp_path / "run"
    r = subprocess.run([str(Path(sys.executable).parent / "gflab"), "grasp", str(SCENE), "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads((out / "grasp.json").read_text())
    assert doc["chosen"] is not None and doc["sim"] is not None and doc["weights"].endswith(".pt")
    assert "SUCCESS" in r.stdout or "FAILED" in r.stdout
