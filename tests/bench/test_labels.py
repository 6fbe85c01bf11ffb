"""`gflab bench labels`: reference labels executed as labelled and replayed; the JSON adds up."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gflab.bench.labels import label_pose
from gflab.errors import GflabError

GFLAB = str(Path(sys.executable).parent / "gflab")


def test_label_pose_is_top_down_along_the_axis_with_the_pads_over_the_contacts():
    from gflab.data.synth.labels import LabelGripper
    from gflab.robot.spec import robot_spec

    p = label_pose(np.array([0.3, 0.1, 0.02]), np.array([0.6, 0.8, 0.05]), 0.03)
    R, t = p.T_base_tcp[:3, :3], p.T_base_tcp[:3, 3]
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)  # approach straight down
    np.testing.assert_allclose(R[:, 0], [0.6, 0.8, 0.0], atol=1e-12)  # closing along the label's horizontal axis
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    tip_z = t[2] - robot_spec().gripper.pad_length_m / 2
    assert tip_z == pytest.approx(0.02 - LabelGripper.for_robot().tip_below_contact)
    assert p.width_m == 0.03
    with pytest.raises(GflabError, match="vertical"):
        label_pose(np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.03)


def test_bench_labels_json_adds_up(tmp_path):
    out = tmp_path / "labels.json"
    r = subprocess.run([GFLAB, "bench", "labels", "--n", "1", "--per-object", "1", "--seed", "7", "--json", str(out)],
                       capture_output=True, text=True, timeout=600, env={**os.environ, "GFLAB_NO_PROGRESS": "1"})
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads(out.read_text())
    assert doc["n_scenes"] == 1 and doc["labels"] == len(doc["trials"]) == 3  # one label of each of 3 objects
    assert sum(doc["classes"].values()) == doc["labels"]
    planned = [t for t in doc["trials"] if t["planned"]]
    assert doc["planned"] == len(planned) and doc["lifted"] == sum(t["outcome"] == "success" for t in planned)
    assert all(t["outcome"].startswith("planning: ") for t in doc["trials"] if not t["planned"])
    assert planned, doc["trials"]  # seed 7's labels can be planned (measured: 2 of 3)
    assert doc["agreement"] == round(doc["lifted"] / doc["planned"], 4)
    assert "agreement" in r.stdout


def test_bench_labels_bad_options_fail_cleanly():
    r = subprocess.run([GFLAB, "bench", "labels", "--objects", "mine"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "--objects" in r.stderr and "Traceback" not in r.stderr
