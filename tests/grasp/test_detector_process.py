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


def test_the_worker_answers_as_the_in_process_predictor():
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
