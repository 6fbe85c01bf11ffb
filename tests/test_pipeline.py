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


def test_the_geometry_carries_the_clouds_normals_into_the_base_frame():
    """DetectResult.geometry(): one unit normal per point, the cloud's own turned by the mounting's rotation."""
    from gflab.pipeline import run_detect

    det = run_detect(SCENE, predictor=ReferencePredictor(per_object=5), top_k=2)
    g = det.geometry()
    R = np.asarray(det.T_base_camera, float)[:3, :3]
    assert g.normals is not None and g.normals.shape == g.points.shape
    np.testing.assert_allclose(g.normals, np.asarray(det.cloud.normals) @ R.T, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(g.normals, axis=1), 1.0, atol=1e-6)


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
    """`gflab grasp samples/scene01` with the shipped weights, as a user runs it: exit 0, a complete run folder and
    the grasp lifted."""
    out = tmp_path / "run"
    r = subprocess.run([str(Path(sys.executable).parent / "gflab"), "grasp", str(SCENE), "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads((out / "grasp.json").read_text())
    assert doc["chosen"] is not None and doc["sim"] is not None and doc["weights"].endswith(".pt")
    # the known answer: the shipped weights' grasp on scene01 is lifted with a pinch in the replay
    assert doc["sim"]["success"] is True and doc["sim"]["reason"] == "ok", doc["sim"]
    assert "SUCCESS" in r.stdout and "FAILED" not in r.stdout


# --------------------------------------------------------------------------------------------------------------
# the two widths: the object width (across the closing line) and the jaw opening (what the planner commands)
# --------------------------------------------------------------------------------------------------------------
def _mm(pattern: str, text: str) -> float:
    import re

    m = re.search(pattern, text)
    assert m, (pattern, text[-3000:])
    return float(m.group(1))


def test_console_grasp_json_overlay_and_recording_agree_on_both_widths(oracle_run, capsys, monkeypatch):
    """One run of the chain: the object width and the jaw opening of the executed grasp are the same to the
    millimetre in the console's summary and detections table, grasp.json, the overlay's legend, the notebook's text and
    the recording's grasp label and camera legend; the object width is below the opening, the opening at most the
    stroke."""
    from rerun.chunk import RrdReader

    from gflab.console import print_detections, print_run
    from gflab.notebook import pose_text
    from gflab.robot.spec import robot_spec
    from gflab.runs import SCHEMA, overlay_legend
    from gflab.viz.overlay import legend_markdown

    run, out = oracle_run
    doc = json.loads((out / "grasp.json").read_text())
    assert doc["schema"] == SCHEMA >= 3
    rank = doc["chosen"]["rank"]
    assert "width_m" not in doc["chosen"] and all("width_m" not in g for g in doc["grasps"])
    obj, opening = 1000 * doc["grasps"][rank - 1]["object_width_m"], 1000 * doc["chosen"]["opening_m"]
    assert doc["chosen"]["object_width_m"] == doc["grasps"][rank - 1]["object_width_m"]
    assert obj < opening <= 1000 * robot_spec().gripper.stroke_m + 1e-9, (obj, opening)

    monkeypatch.setenv("COLUMNS", "240")  # rich wraps nothing
    print_run(run, "gflab grasp", 1.0)
    summary = capsys.readouterr().out
    print_detections(run.detect, "scene01")
    table = capsys.readouterr().out
    header = next(ln for ln in table.splitlines() if "object width mm" in ln)
    names = [c.strip() for c in header.strip("┃ \n").split("┃")]
    row = next(ln for ln in table.splitlines() if ln.startswith("│") and ln.split("│")[1].strip() == str(rank))
    cells = [c.strip() for c in row.strip("│ \n").split("│")]
    legend = overlay_legend(run)[0][0]
    assert legend.startswith(f"executed #{rank}:"), legend
    chunks = list(RrdReader(out / "run.rrd").stream().to_chunks())
    label = next(c.to_record_batch().column("LineStrips3D:labels").to_pylist()[0][0]
                 for c in chunks if c.entity_path == "/world/grasp/best/outline")
    # the camera panel's legend in the recording is overlay.png's, line for line
    rec_legend = next(c.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
                      for c in chunks if c.entity_path == "/legend")
    assert rec_legend == legend_markdown(overlay_legend(run), title="Camera panel legend")
    assert f"**blue**: {legend}" in rec_legend
    seen = {
        "console summary": (_mm(r"object width\s*│\s*([\d.]+) mm", summary), _mm(r"jaw opening\s*│\s*([\d.]+) mm", summary)),
        "console detections": (float(cells[names.index("object width mm")]), float(cells[names.index("jaw opening mm")])),
        "overlay legend": (_mm(r"object width ([\d.]+) mm", legend), _mm(r"jaw opening ([\d.]+) mm", legend)),
        "notebook": (_mm(r"object width ([\d.]+) mm", pose_text(run.detect, rank - 1)),
                     _mm(r"jaw opening ([\d.]+) mm", pose_text(run.detect, rank - 1))),
        "recording": (_mm(r"object width ([\d.]+) mm", label), _mm(r"jaw opening ([\d.]+) mm", label)),
        "recording legend": (_mm(r"object width ([\d.]+) mm", rec_legend), _mm(r"jaw opening ([\d.]+) mm", rec_legend)),
    }
    for where, (o, j) in seen.items():  # printed with one decimal: within 0.05 mm of grasp.json
        assert abs(o - obj) <= 0.051 and abs(j - opening) <= 0.051, (where, o, j, obj, opening)


def _old_schema_run(out: Path, dst: Path) -> dict:
    """A run folder as gflab wrote it before the widths were named (schema 2): its grasp.json hand-written with the old
    keys (``grasps[].width_m`` the object width, ``chosen.width_m`` the jaw opening) and trajectory.npz's ``width_m``."""
    shutil.copytree(out, dst)
    new = json.loads((out / "grasp.json").read_text())
    grasps = [{"rank": g["rank"], "quality": g["quality"], "pixel": g["pixel"], "angle_rad": g["angle_rad"],
               "width_px": g["width_px"], "jaw_px": g["jaw_px"], "width_m": g["object_width_m"],
               "depth_m": g["depth_m"], "collision_free": g["collision_free"], "T_camera_tcp": g["T_camera_tcp"],
               "T_base_tcp": g["T_base_tcp"]} for g in new["grasps"]]
    old = {"schema": 2, "scene": new["scene"], "weights": new["weights"], "mounting": new["mounting"],
           "T_base_camera": new["T_base_camera"], "grasps": grasps,
           "chosen": {"rank": new["chosen"]["rank"], "T_base_tcp": new["chosen"]["T_base_tcp"],
                      "width_m": new["chosen"]["opening_m"]},
           "plan": new["plan"], "rejected": new["rejected"], "attempts": new["attempts"], "sim": new["sim"],
           "timings_s": new["timings_s"]}
    (dst / "grasp.json").write_text(json.dumps(old))
    with np.load(dst / "trajectory.npz") as z:
        arrays = {("width_m" if k == "opening_m" else k): z[k] for k in z.files}
    with open(dst / "trajectory.npz", "wb") as f:
        np.savez(f, **arrays)
    return old


def test_runs_written_before_the_widths_were_named_are_still_read(oracle_run, tmp_path):
    """A schema-2 run (old keys) is read by load_run, replayed (its grasp.json keeps its keys and schema) and
    exported; its widths are the ones it was written with."""
    from gflab.export import load_export_plan
    from gflab.pipeline import replay_run
    from gflab.runs import load_run, read_grasp_json

    run, out = oracle_run
    old = _old_schema_run(out, tmp_path / "old")
    doc, _ = read_grasp_json(tmp_path / "old")
    assert doc == old
    saved = load_run(tmp_path / "old")
    assert saved.schema == 2 and saved.chosen is not None
    assert [p.width_m for p in saved.candidates] == [p.width_m for p in run.detect.poses]
    assert saved.plan.width_m == run.plan.width_m == old["chosen"]["width_m"]
    result = replay_run(tmp_path / "old", verbose=False)
    after = json.loads((tmp_path / "old" / "grasp.json").read_text())
    assert after["sim"]["success"] == result.success and after["schema"] == 2
    assert {k: v for k, v in after.items() if k != "sim"} == {k: v for k, v in old.items() if k != "sim"}
    plan = load_export_plan(tmp_path / "old")
    np.testing.assert_allclose(plan.q, run.plan.trajectory.q)


def test_a_newer_schema_is_refused_naming_the_file(oracle_run, tmp_path):
    from gflab.errors import GflabError
    from gflab.export import load_export_plan
    from gflab.runs import SCHEMA, load_run, read_grasp_json

    _, out = oracle_run
    newer = tmp_path / "newer"
    shutil.copytree(out, newer)
    doc = json.loads((newer / "grasp.json").read_text())
    doc["schema"] = SCHEMA + 1
    (newer / "grasp.json").write_text(json.dumps(doc))
    for read in (read_grasp_json, load_run, load_export_plan):
        with pytest.raises(GflabError) as e:
            read(newer)
        msg = str(e.value)
        assert str(newer / "grasp.json") in msg and f"schema {SCHEMA + 1}" in msg and "newer gflab" in msg, msg


def test_a_ctrl_c_during_an_import_that_swallows_it_is_raised_after(tmp_path, monkeypatch, default_ctrl_c):
    """A library whose import catches ``BaseException`` (trimesh's optional imports do) drops a Ctrl-C that
    arrives meanwhile; the prefetch of ``gflab grasp`` raises it once the import is over (and a second Ctrl-C
    handler is not left installed)."""
    import signal

    from gflab.pipeline import prefetch_modules

    (tmp_path / "swallows_interrupts.py").write_text(
        "import os, signal, time\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    time.sleep(0.5)\n"
        "except BaseException:\n"
        "    DROPPED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        prefetch_modules(["swallows_interrupts"])
    assert sys.modules["swallows_interrupts"].DROPPED  # the library did drop it
    assert signal.getsignal(signal.SIGINT) is before
    assert prefetch_modules(["json"]) == []  # nothing pending afterwards
    del sys.modules["swallows_interrupts"]

