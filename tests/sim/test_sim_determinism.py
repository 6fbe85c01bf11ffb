"""A replay gives bit-identical results in fresh processes (thread counts, hash seeds and cache states differ).

The plan is deliberately chaotic: samples/scene01's reference grasp on ``rnd-280`` with the jaw at its full 66 mm
stroke, whose right pad lands on the object during the approach and shoves it 2-4 cm. Moving the grasp up by 40 µm
flips its outcome (missed <-> lifted), so any run-to-run difference in the physics or the collision shapes would
show here. Also: the on-disk convex decomposition cache and the approach-contact diagnostics.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from gflab.geometry import make_T
from gflab.sim import SimObject, objects_from_scene_json, replay_plan
from gflab.sim import scene as sim_scene
from tests.sim.sim_plans import cube_vertices, replay_digest, rm65_topdown_plan

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SCENE = REPO / "samples" / "scene01"
GRASP_RND280 = np.array([0.32654, -0.08475, 0.02508])  # base frame, m; x, y are replaced by rnd-280's position
YAW_RND280 = 0.181

CHILD = """
import json, pickle, sys
from gflab.sim import replay_plan
from tests.sim.sim_plans import replay_digest
d = pickle.load(open(sys.argv[1], "rb"))
r = replay_plan(d["plan"], d["objects"], seed=0)
print("DIGEST " + json.dumps(replay_digest(r, d["objects"])))
"""


def _child(job: Path, env_extra: dict[str, str]) -> dict:
    env = dict(os.environ, **env_extra)
    p = subprocess.run([sys.executable, "-c", CHILD, str(job)], capture_output=True, text=True,
                       env=env, timeout=120, cwd=str(REPO))
    assert p.returncode == 0, p.stderr[-3000:]
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("DIGEST ")]
    assert line, p.stdout[-2000:] + p.stderr[-2000:]
    return json.loads(line[-1][len("DIGEST "):])


@pytest.fixture(scope="module")
def scene01_objects():
    if not SCENE.is_dir():
        pytest.skip(f"{SCENE} missing")
    return objects_from_scene_json(SCENE)


def test_replay_is_identical_in_fresh_processes(tmp_path, scene01_objects):
    target = next(o for o in scene01_objects if o.name == "rnd-280")
    grasp = np.array([*target.T_base_object[:2, 3], GRASP_RND280[2]])
    plan = rm65_topdown_plan(grasp, yaw=YAW_RND280, width=0.066)
    job = tmp_path / "job.pkl"
    job.write_bytes(pickle.dumps({"plan": plan, "objects": scene01_objects}))
    cache = tmp_path / "cache"
    runs = [
        _child(job, {"OMP_NUM_THREADS": "1", "PYTHONHASHSEED": "1", sim_scene.CACHE_ENV: "off"}),  # fresh CoACD
        _child(job, {"OMP_NUM_THREADS": "2", "PYTHONHASHSEED": "2", sim_scene.CACHE_ENV: str(cache)}),  # writes cache
        _child(job, {"OMP_NUM_THREADS": "1", "PYTHONHASHSEED": "3", sim_scene.CACHE_ENV: str(cache)}),  # reads cache
    ]
    assert list(cache.glob("convex/*.npz")), "the concave U-shaped proc-350 should have been decomposed and cached"
    here = replay_digest(replay_plan(plan, scene01_objects, seed=0), scene01_objects)
    for r in runs:
        assert r == here
    assert here["object_id"] == "rnd-280"


def _u_shape() -> tuple[Path, trimesh.Trimesh]:
    path = SCENE / "meshes" / "proc-350.obj"  # a concave U-shaped block, one connected component
    if not path.is_file():
        pytest.skip(f"{path} missing")
    return path, trimesh.load(path, force="mesh")


def test_decomposition_cache_round_trip_and_corruption(tmp_path, monkeypatch):
    pytest.importorskip("coacd")
    monkeypatch.setenv(sim_scene.CACHE_ENV, str(tmp_path))
    path, mesh = _u_shape()
    obj = SimObject("u", np.eye(4), mesh_path=str(path))  # collision="auto": the concave component goes to CoACD
    sim_scene._PIECES_CACHE.clear()
    first = sim_scene.convex_pieces(obj)
    files = list((tmp_path / "convex").glob("*.npz"))
    assert len(first) >= 2 and len(files) == 1
    total = sum(trimesh.convex.convex_hull(p).volume for p in first)
    assert total == pytest.approx(mesh.volume, rel=0.1)  # the pieces fill the U, not its hull
    assert total < 0.9 * mesh.convex_hull.volume
    sim_scene._PIECES_CACHE.clear()
    again = sim_scene.convex_pieces(obj)  # read back from disk
    assert len(again) == len(first) and all(np.array_equal(p, q) for p, q in zip(first, again))
    files[0].write_bytes(b"not an npz")  # a corrupt entry is recomputed (identically) and rewritten
    sim_scene._PIECES_CACHE.clear()
    fixed = sim_scene.convex_pieces(obj)
    assert len(fixed) == len(first) and all(np.array_equal(p, q) for p, q in zip(first, fixed))
    sim_scene._PIECES_CACHE.clear()
    monkeypatch.setenv(sim_scene.CACHE_ENV, "off")
    assert sim_scene.cache_dir() is None


def test_degenerate_decomposition_falls_back_to_the_hull(monkeypatch):
    monkeypatch.setenv(sim_scene.CACHE_ENV, "off")
    path, mesh = _u_shape()
    obj = SimObject("u", np.eye(4), mesh_path=str(path), collision="coacd")
    sliver = [np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.0005]], float)]  # 8 mm³: a thin piece
    monkeypatch.setattr(sim_scene, "_coacd", lambda v, f: sliver)
    sim_scene._PIECES_CACHE.clear()
    pieces = sim_scene.convex_pieces(obj)
    sim_scene._PIECES_CACHE.clear()
    assert len(pieces) == 1
    assert trimesh.convex.convex_hull(pieces[0]).volume == pytest.approx(mesh.convex_hull.volume, rel=1e-6)


def test_approach_contact_is_reported():
    at = np.array([0.30, 0.0, 0.02])
    cube = SimObject("cube", make_T(p=at), vertices=cube_vertices(0.04))
    # jaw centre 3 cm off along the closing axis: the right pad comes down on the cube's top face
    r = replay_plan(rm65_topdown_plan(at + [0.03, 0.0, 0.01], yaw=0.0, width=0.06), [cube])
    assert not r.success
    assert r.extra["approach_contact"] is not None and r.extra["approach_contact"]["link"] == "finger_right"
    t_close0 = r.extra["phase_t"][0] - 0.6  # sim_plans' close phase lasts 0.6 s
    assert r.extra["approach_contact"]["t"] < t_close0 + 1e-9
    ok = replay_plan(rm65_topdown_plan(at + [0.0, 0.0, 0.01], yaw=0.0, width=0.06), [replace(cube)])
    assert ok.success and ok.extra["approach_contact"] is None
    assert ok.extra["target_shift_before_close_m"] < 1e-4
