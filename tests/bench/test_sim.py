"""`gflab bench sim`: fresh synthetic scenes through the whole grasp chain, outcomes classified and counted.

The chain runs with :class:`gflab.grasp.reference.ReferencePredictor` (the scenes' reference grasps projected into the
image, the CLI's ``--oracle``), so these tests check generation, classification, tables and JSON independently of
any model's accuracy. Planning failures are provoked by moving the robot base away from the objects.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from gflab.bench.sim import CLASSES, SAMPLE_SEEDS, planning_class, run_sim_bench, run_trial, scene_seeds
from gflab.cli import app
from gflab.errors import GflabError
from gflab.grasp.reference import ReferencePredictor
from gflab.sim.judge import REPLAY_FAILURES
from gflab.types import PlanAttempt


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench_sim")
    out, keep = d / "sim.json", d / "keep"
    r = CliRunner().invoke(app, ["bench", "sim", "--n", "2", "--oracle", "--seed", "3", "--json", str(out),
                                 "--keep", str(keep)])
    assert r.exit_code == 0, (r.output, r.exception)
    return json.loads(out.read_text()), r.output, keep


def test_json_classes_add_up(cli_run):
    doc, _, _ = cli_run
    assert doc["n"] == 2 and len(doc["scenes"]) == 2
    assert set(doc["classes"]) == set(CLASSES)
    assert sum(doc["classes"].values()) == doc["n"]
    for c in CLASSES:
        assert doc["classes"][c] == sum(s["class"] == c for s in doc["scenes"])
    assert doc["success"] == doc["classes"]["success"] == sum(s["success"] for s in doc["scenes"])
    assert doc["success_rate"] == pytest.approx(doc["success"] / doc["n"])
    # the known answer: the reference grasps of both scenes of trial set 3 are lifted with a pinch
    assert [(s["class"], s["reason"]) for s in doc["scenes"]] == [("success", "ok")] * 2
    assert doc["seed_set"] == "development" and doc["provenance"]["physics"] == "nominal"
    for s in doc["scenes"]:
        assert s["class"] in CLASSES and s["class"] != "error", s
        assert s["success"] == (s["class"] == "success")
        assert s["wall_s"] > 0 and s["gen_s"] > 0 and s["seed"] not in SAMPLE_SEEDS
    assert doc["wall_s"]["total"] == pytest.approx(sum(s["wall_s"] for s in doc["scenes"]), abs=0.01)
    assert doc["predictor"] == "ReferencePredictor" and doc["weights"] is None
    assert doc["objects"] == "test" and doc["machine"]["cpu_count"] >= 1 and doc["date"]


def test_reference_grasps_lift_in_sim(cli_run):
    doc, _, _ = cli_run
    # the scenes' own antipodal grasps through lift → plan → replay: the object rises in every scene
    assert doc["success"] == doc["n"] == 2, doc["scenes"]
    for s in doc["scenes"]:
        assert s["lift_height_m"] >= 0.05 and s["chosen_rank"] >= 1 and s["reason"] == "ok"


def test_standard_runs_keep_their_command(cli_run):
    doc, _, _ = cli_run
    assert doc["kind"] == "standard" and doc["n_objects"] == 3
    assert doc["command"] == "gflab bench sim --n 2 --objects test --seed 3 --oracle --physics nominal"


def test_dense_kind_refuses_a_count(tmp_path):
    keep = tmp_path / "keep"
    with pytest.raises(GflabError, match="draws its own count"):
        run_sim_bench(n=1, kind="dense", n_objects=4, predictor=ReferencePredictor(), keep=keep)
    assert not (keep / "scenes").exists()
    r = CliRunner().invoke(app, ["bench", "sim", "--n", "1", "--kind", "dense", "--n-objects", "4", "--oracle",
                                 "--keep", str(keep)])
    assert isinstance(r.exception, GflabError) and "draws its own count" in str(r.exception), r.output
    assert not (keep / "scenes").exists()


def test_dense_runs_record_their_kind(tmp_path, monkeypatch):
    """--kind dense generates dense captures (8-20 objects on a support) and says so in the JSON (kind, no count) and
    its command (--kind dense); the chain is stubbed here (its outcomes on dense scenes are the benchmark's)."""
    import gflab.bench.sim as B

    seen = []

    def fake_trial(scene_dir, out_dir, seed, predictor, **kw):
        seen.append(json.loads((Path(scene_dir) / "scene.json").read_text()))
        return B.SceneTrial(seed, Path(scene_dir).name, False, "no grasp found", "stub", 0.01, kw["gen_s"])

    monkeypatch.setattr(B, "run_trial", fake_trial)
    doc = run_sim_bench(n=1, kind="dense", seed=3, predictor=ReferencePredictor(), keep=tmp_path / "keep")
    assert doc["kind"] == "dense" and doc["n_objects"] is None and doc["n"] == 1
    assert doc["command"] == "gflab bench sim --n 1 --objects test --seed 3 --kind dense --oracle --physics nominal"
    assert len(seen) == 1 and seen[0]["scene_kind"] == "dense" and 8 <= len(seen[0]["objects"]) <= 20
    assert seen[0]["support"]["kind"] in ("table", "tote", "small table")


def test_table_printed(cli_run):
    doc, output, _ = cli_run
    assert "outcome classes" in output and f"success {doc['success']}/{doc['n']}" in output
    for s in doc["scenes"]:
        assert str(s["seed"]) in output


def test_keep_holds_scenes_and_runs(cli_run):
    doc, _, keep = cli_run
    for s in doc["scenes"]:
        scene = keep / "scenes" / s["scene"]
        assert (scene / "scene.json").exists() and (scene / "camera.json").exists()
        gj = json.loads((keep / "runs" / s["scene"] / "grasp.json").read_text())
        assert gj["sim"]["success"] == s["success"] and gj["sim"]["reason"] == s["reason"]
        assert json.loads((scene / "scene.json").read_text())["split"] == "test"


def _moved_robot(src: Path, dst: Path, dx: float) -> Path:
    """The same capture with the robot base moved back by ``dx`` metres along base x (all base-frame data shifted)."""
    shutil.copytree(src, dst)
    S = np.eye(4)
    S[0, 3] = dx
    cam = json.loads((dst / "camera.json").read_text())
    cam["T_base_camera"] = (S @ np.asarray(cam["T_base_camera"])).tolist()
    (dst / "camera.json").write_text(json.dumps(cam))
    sc = json.loads((dst / "scene.json").read_text())
    for o in sc["objects"]:
        o["T_base_object"] = (S @ np.asarray(o["T_base_object"])).tolist()
        for g in o["grasps_base"]:
            g["center"] = (np.asarray(g["center"]) + S[:3, 3]).tolist()
    (dst / "scene.json").write_text(json.dumps(sc))
    return dst


def test_far_robot_is_unreachable(cli_run, tmp_path):
    doc, _, keep = cli_run
    s = doc["scenes"][0]
    scene = _moved_robot(keep / "scenes" / s["scene"], tmp_path / "far", dx=1.2)  # objects ~1.5 m from the base
    tr = run_trial(scene, tmp_path / "run", s["seed"], ReferencePredictor())
    assert tr.cls == "unreachable" and not tr.success, tr
    assert tr.attempts and all(not a["ok"] for a in tr.attempts)
    assert tr.reason.startswith("planning failed")


def test_no_candidate_is_no_grasp_found(cli_run, tmp_path):
    doc, _, keep = cli_run
    s = doc["scenes"][0]
    tr = run_trial(keep / "scenes" / s["scene"], tmp_path / "run", s["seed"], ReferencePredictor(per_object=0),
                   analytic=False)
    assert tr.cls == "no grasp found" and not tr.success and tr.n_candidates == 0
    # the analytic candidates through each object's centre of mass grasp what the detector left out
    tr = run_trial(keep / "scenes" / s["scene"], tmp_path / "run2", s["seed"], ReferencePredictor(per_object=0))
    assert tr.n_candidates > 0 and tr.cls != "no grasp found"


def test_planning_class_majority_and_ties():
    att = [PlanAttempt(1, False, "reach"), PlanAttempt(2, False, "collision"), PlanAttempt(3, False, "collision")]
    assert planning_class(att) == "collision"
    assert planning_class(att[:2]) == "unreachable"  # tie: the best-ranked candidate's reason
    assert planning_class([PlanAttempt(1, False, "ik")]) == "unreachable"
    assert planning_class([]) == "unreachable"


def test_classes_are_the_judges_outcomes():
    assert set(REPLAY_FAILURES) <= set(CLASSES) and "ok" not in CLASSES and CLASSES[0] == "success"


def test_scene_seeds_derived_and_stable():
    a = scene_seeds(0, 50)
    assert len(set(a)) == 50 and not set(a) & SAMPLE_SEEDS
    assert scene_seeds(0, 50) == a and scene_seeds(0, 10) == a[:10]  # a larger N extends the same trial set
    assert not set(scene_seeds(1, 50)) & set(a)


def test_bad_requests_fail_before_generating(tmp_path):
    keep = tmp_path / "keep"
    with pytest.raises(GflabError, match="nope.pt"):
        run_sim_bench(n=1, weights=tmp_path / "nope.pt", keep=keep)
    assert not (keep / "scenes").exists()
    with pytest.raises(GflabError, match="--objects"):
        run_sim_bench(n=1, objects="val", predictor=ReferencePredictor())
    with pytest.raises(GflabError, match="--n"):
        run_sim_bench(n=0, predictor=ReferencePredictor())


def test_weights_path_runs_the_model(tmp_path):
    # a random-init tiny checkpoint (seeded): its grasps all fall on the table, so the known answer is no grasp
    import torch

    from gflab.grasp.checkpoint import save_checkpoint
    from gflab.grasp.registry import create_model
    from gflab.train import TrainConfig, model_config

    torch.manual_seed(0)
    ck = save_checkpoint(tmp_path / "tiny.pt", create_model("graspformer_test"),
                         model_config(TrainConfig(model="graspformer_test", size=64), "random init"))
    doc = run_sim_bench(n=1, seed=7, weights=ck, analytic=False)  # the detector alone
    assert doc["weights"] == str(ck) and doc["predictor"] == "GraspPredictor"
    assert doc["analytic"] is False and doc["command"].endswith(" --no-analytic")
    assert sum(doc["classes"].values()) == 1 and doc["scenes"][0]["class"] == "no grasp found", doc["scenes"][0]
    assert re.search(r"\(\d+ off the objects", doc["scenes"][0]["reason"])  # counted in the overlay legend's words


def test_any_object_set_from_a_folder_of_meshes(tmp_path):
    """`--objects DIR`: scenes are generated from the user's own meshes (in metres) the same way."""
    from gflab.data.synth.objects import load_object_mesh

    meshes = tmp_path / "my_objects"
    meshes.mkdir()
    for k, (oid, size) in enumerate([("proc-001", 0.05), ("proc-013", 0.06), ("proc-025", 0.045), ("proc-002", 0.05)]):
        load_object_mesh(oid, scale=size).export(str(meshes / f"obj{k}.{'stl' if k % 2 else 'obj'}"))
    keep = tmp_path / "keep"
    doc = run_sim_bench(n=1, objects=str(meshes), seed=2, predictor=ReferencePredictor(), keep=keep, n_objects=2)
    assert doc["n"] == 1 and doc["scenes"][0]["class"] == "success", doc["scenes"][0]  # the reference grasp lifts
    scene = json.loads(next((keep / "scenes").glob("sim-user-*/scene.json")).read_text())
    assert all(o["id"].startswith("file:") and o["id"].endswith((".obj", ".stl")) for o in scene["objects"])
    with pytest.raises(GflabError, match="no mesh file"):
        run_sim_bench(n=1, objects=str(tmp_path), predictor=ReferencePredictor())
