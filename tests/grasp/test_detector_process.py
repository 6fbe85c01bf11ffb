"""The detector in a worker process gives the in-process predictor's answer, and fails cleanly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from gflab.errors import CheckpointError, GflabError
from gflab.grasp.detector_process import DetectorProcess

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "samples" / "scene01"


def test_the_worker_answers_as_the_in_process_predictor(monkeypatch):
    """Bit for bit, with PyTorch in both (no cached ONNX export: the cache is off)."""
    monkeypatch.setenv("GFLAB_CACHE_DIR", "off")
    from gflab.capture import load_capture
    from gflab.pipeline import DECODE_FACTOR, DEFAULT_TOP_K, QUALITY_THRESHOLD, load_predictor
    from gflab.pointcloud import build_scene_cloud

    cap = load_capture(SCENE)
    cloud = build_scene_cloud(cap)
    kwargs = {"top_k": DECODE_FACTOR * DEFAULT_TOP_K, "threshold": QUALITY_THRESHOLD}
    local = load_predictor(None)  # the shipped weights
    # the child runs with a fresh interpreter's thread count; other tests may have changed this process's, and the
    # order of PyTorch's sums (so the last bits) follows the thread count
    fresh = int(subprocess.run([sys.executable, "-c", "import torch; print(torch.get_num_threads())"],
                               capture_output=True, text=True, check=True).stdout)
    before = torch.get_num_threads()
    torch.set_num_threads(fresh)
    try:
        local.set_capture(cap, cloud)
        expected = local.predict(**kwargs)
        expected_own = local.predict_objects(cloud.labels, 2, QUALITY_THRESHOLD)
    finally:
        torch.set_num_threads(before)
    with DetectorProcess(local_weights()) as worker:
        worker.wait_loaded()
        worker.set_capture(cap, cloud)
        got = worker.predict(**kwargs)
        worker.set_capture(cap, cloud)  # a second capture on the same child
        again = worker.predict(**kwargs)
        own = worker.predict_objects(cloud.labels, 2, QUALITY_THRESHOLD)
    assert worker.backend == "torch"
    assert own == expected_own and len(own) >= 2
    assert len(expected.grasps) > 0
    for res in (got, again):
        assert [(g.center, g.angle, g.width, g.quality) for g in res.grasps] == \
               [(g.center, g.angle, g.width, g.quality) for g in expected.grasps]
        assert set(res.maps) == set(expected.maps)
        for k, m in expected.maps.items():
            np.testing.assert_array_equal(res.maps[k], m)
        assert res.transform == expected.transform


def local_weights() -> Path:
    from gflab.weights import default_weights

    return default_weights()


def test_the_worker_exports_the_network_once_and_then_serves_the_export(tmp_path, monkeypatch):
    """A first command loads PyTorch and, while the caller plans (prepare_recording), exports the network into the
    cache; the next one runs the export (its grasps are PyTorch's: tests/grasp/test_exported.py)."""
    import time

    from gflab.capture import load_capture
    from gflab.grasp.exported import export_path
    from gflab.pointcloud import build_scene_cloud

    monkeypatch.setenv("GFLAB_CACHE_DIR", str(tmp_path))
    entry = export_path(local_weights())
    cap = load_capture(SCENE)
    cloud = build_scene_cloud(cap)
    answers = []
    for _ in range(2):
        with DetectorProcess(local_weights()) as worker:
            worker.wait_loaded()
            worker.set_capture(cap, cloud)
            answers.append((worker.backend, worker.predict(top_k=8, threshold=0.05)))
            worker.prepare_recording()
            deadline = time.monotonic() + 120
            while not entry.is_file() and time.monotonic() < deadline:
                time.sleep(0.2)
        assert entry.is_file()
    (first, a), (second, b) = answers
    assert (first, second) == ("torch", "onnx")
    assert len(a.grasps) == len(b.grasps) > 0
    for ga, gb in zip(a.grasps, b.grasps):
        assert np.allclose(ga.center, gb.center, atol=1e-3) and abs(ga.angle - gb.angle) < 1e-5


def test_a_bad_checkpoint_is_the_loaders_error(tmp_path):
    bad = tmp_path / "garbage.pt"
    bad.write_bytes(b"this is not a checkpoint")
    worker = DetectorProcess(bad)
    with pytest.raises(CheckpointError, match="garbage.pt"):
        worker.wait_loaded()
    worker.close()
    assert worker._proc.wait(10) == 0  # the child ended by itself after sending the error


def test_a_child_that_dies_is_a_clean_error():
    worker = DetectorProcess("geometric")  # the parameter-free baseline: quick to load
    worker.wait_loaded()
    os.kill(worker._proc.pid, signal.SIGKILL)
    worker._proc.wait(10)
    from gflab.capture import load_capture

    worker.set_capture(load_capture(SCENE), None, policy="center")
    with pytest.raises(GflabError, match="detector process ended without an answer"):
        worker.predict()
    worker.close()


def test_a_script_without_a_main_guard_can_run_the_chain(tmp_path):
    # the worker is a fresh interpreter on its own module: the caller's script is never imported again
    script = tmp_path / "plain.py"
    script.write_text("from gflab.pipeline import run_grasp\n"
                      f"run = run_grasp({str(SCENE)!r}, out={str(tmp_path / 'run')!r}, sim=False, verbose=False)\n"
                      "print('chosen rank', run.chosen_rank)\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.count("chosen rank") == 1 and (tmp_path / "run" / "grasp.json").is_file()


def test_python_dash_m_gflab_runs_the_command_once():
    r = subprocess.run([sys.executable, "-m", "gflab", "detect", str(SCENE), "--weights", "geometric"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.count("grasps in ") == 1 and r.stderr.count("✓ detect") == 1, (r.stdout, r.stderr)


def test_work_given_to_meanwhile_runs_once_while_the_child_answers():
    from gflab.capture import load_capture

    worker = DetectorProcess("geometric")
    import time

    t0 = time.monotonic()
    while not worker.poll_loaded():  # never blocks: False until the child's word arrives
        assert time.monotonic() - t0 < 60
        time.sleep(0.01)
    assert worker.poll_loaded()  # and stays True
    ran: list[str] = []
    worker.meanwhile(lambda: ran.append("imports"))
    worker.set_capture(load_capture(SCENE), None, policy="center")
    first = worker.predict()
    second = worker.predict()  # the work ran with the first request only
    worker.close()
    assert ran == ["imports"]
    assert [(g.center, g.angle) for g in first.grasps] == [(g.center, g.angle) for g in second.grasps]


def test_polling_a_bad_checkpoint_raises_the_loaders_error(tmp_path):
    bad = tmp_path / "garbage.pt"
    bad.write_bytes(b"this is not a checkpoint")
    worker = DetectorProcess(bad)
    import time

    t0 = time.monotonic()
    with pytest.raises(CheckpointError, match="garbage.pt"):
        while not worker.poll_loaded():
            assert time.monotonic() - t0 < 60
            time.sleep(0.01)
    worker.close()


def test_prefetch_leaves_the_later_names_once_told_to_stop():
    from gflab.pipeline import prefetch_modules

    asked: list[int] = []

    def stop() -> bool:
        asked.append(1)
        return len(asked) > 1  # stop at the second name past the first ones

    names = ["json", "csv", "fractions", "decimal"]
    assert prefetch_modules(names, stop=stop, first=1) == ["fractions", "decimal"]
    assert "csv" in sys.modules and len(asked) == 2
    assert prefetch_modules(names) == []



def test_the_worker_refines_and_records_what_this_process_would(tmp_path, monkeypatch):
    """With the detection the child refines every image grasp (:meth:`detect_and_refine`) to the very poses this
    process computes from the same detection, and writes a recording (:meth:`start_recording`) with the very data
    this process would log; a recording it cannot write is its error, raised here, naming the file."""
    from rerun.chunk import RrdReader

    from gflab.capture import load_capture
    from gflab.pipeline import analytic_grasps, detect_grasps, load_predictor
    from gflab.lift.refine import refine_items
    from gflab.pointcloud import build_scene_cloud
    from gflab.record import record_run
    from gflab.types import SceneGeometry

    monkeypatch.setenv("GFLAB_CACHE_DIR", "off")  # PyTorch in both processes: the same maps bit for bit
    cap = load_capture(SCENE)
    cloud = build_scene_cloud(cap)
    local = load_predictor(None)
    fresh = int(subprocess.run([sys.executable, "-c", "import torch; print(torch.get_num_threads())"],
                               capture_output=True, text=True, check=True).stdout)
    before = torch.get_num_threads()
    torch.set_num_threads(fresh)  # the child's thread count (the last bits of PyTorch's sums follow it)
    try:
        local.set_capture(cap, cloud)
        pred, grasps = detect_grasps(local, cloud, 8)
    finally:
        torch.set_num_threads(before)
    extra, coms = analytic_grasps(cap, cloud, pred)
    ours = refine_items(grasps, extra, cap, cloud, coms)
    with DetectorProcess(local_weights()) as worker:
        worker.set_capture(cap, cloud)
        pred_c, grasps_c, extra_c, theirs = worker.detect_and_refine(cloud, 8)
        assert grasps_c == grasps and extra_c == extra and len(grasps) >= 4
        assert [why for _, why in theirs] == [why for _, why in ours]
        assert sum(len(p) for p, _ in ours) >= 2
        for (pa, _), (pb, _) in zip(theirs, ours):
            assert len(pa) == len(pb)
            for a, b in zip(pa, pb):
                np.testing.assert_array_equal(a.T_camera_tcp, b.T_camera_tcp)
                assert (a.width_m, a.quality, a.object_id, a.robustness) == (b.width_m, b.quality, b.object_id,
                                                                             b.robustness)
        geometry = SceneGeometry(points=np.asarray(cloud.points), colors=np.asarray(cloud.colors),
                                 table_normal=None, table_origin=None)
        kwargs = dict(name="scene01", geometry=geometry, capture=cap, T_base_camera=None,
                      candidates=[p for poses, _ in ours for p in poses], summary={"scene": "scene01"})
        worker.prepare_recording()
        worker.start_recording(tmp_path / "child.rrd", kwargs)
        assert worker.finish_recording() == tmp_path / "child.rrd"
        record_run(tmp_path / "here.rrd", **kwargs)

        def content(path: Path) -> dict[str, list[int]]:
            rows: dict[str, list[int]] = {}
            for c in RrdReader(path).stream().to_chunks():
                if c.entity_path != "/__properties":
                    rows.setdefault(c.entity_path, []).append(c.num_rows)
            return rows

        assert content(tmp_path / "child.rrd") == content(tmp_path / "here.rrd")
        assert len(content(tmp_path / "child.rrd")) > 5
        (tmp_path / "a_file").write_text("not a folder")
        worker.start_recording(tmp_path / "a_file" / "child.rrd", kwargs)
        with pytest.raises(GflabError, match="a_file"):
            worker.finish_recording()

def test_aborting_the_worker_ends_it_at_once():
    worker = DetectorProcess("geometric")
    worker.wait_loaded()
    worker.abort()
    assert worker._proc.poll() is not None
    worker.close()  # safe after abort


def test_refining_done_elsewhere_ranks_as_refining_here():
    """refine_candidates given the refinement done already (refine_items, as the detector's process does it) gives
    the candidates and the rejections it gives refining itself; a refinement of other grasps is refused."""
    from gflab.capture import load_capture
    from gflab.grasp.baselines import load_baseline
    from gflab.grasp.predictor import GraspPredictor
    from gflab.lift.refine import refine_candidates, refine_items
    from gflab.pointcloud import build_scene_cloud

    cap = load_capture(SCENE)
    cloud = build_scene_cloud(cap)
    predictor = GraspPredictor(*load_baseline("geometric"), policy="center")
    predictor.set_capture(cap, cloud)
    grasps = list(predictor.predict(top_k=10).grasps)
    alone = refine_candidates(grasps, cap, cloud)
    given = refine_candidates(grasps, cap, cloud, refined=refine_items(grasps, (), cap, cloud))
    assert [(p.T_camera_tcp.tolist(), f) for p, f in alone[0]] == [(p.T_camera_tcp.tolist(), f) for p, f in given[0]]
    assert [(r.grasp2d, r.reason) for r in alone[1]] == [(r.grasp2d, r.reason) for r in given[1]]
    assert len(alone[0]) >= 2
    with pytest.raises(ValueError, match="refined grasps for"):
        refine_candidates(grasps, cap, cloud, refined=refine_items(grasps[:-1], (), cap, cloud))


def test_an_interrupted_request_ends_the_child():
    """A Ctrl-C while a request is being sent (the pipe may hold half a message) ends the child at once, so it never
    misreads what follows; the interrupt goes on."""
    worker = DetectorProcess("geometric")
    worker.wait_loaded()

    def interrupted(message):
        raise KeyboardInterrupt

    worker._to_child.send = interrupted
    with pytest.raises(KeyboardInterrupt):
        worker.start_recording("unused.rrd", {})
    assert worker._proc.poll() is not None
    worker.close()
