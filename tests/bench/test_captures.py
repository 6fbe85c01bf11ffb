"""`gflab bench captures` on the bundled sample: the row, the totals, perturbed trials, and a clean error."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "scene01"
GFLAB = str(Path(sys.executable).parent / "gflab")
ENV = {**os.environ, "GFLAB_NO_PROGRESS": "1"}


def test_bench_captures_json_with_perturbed_trials(tmp_path):
    out = tmp_path / "captures.json"
    r = subprocess.run([GFLAB, "bench", "captures", str(SAMPLE), "--trials", "3", "--seed", "4", "--json", str(out)],
                       capture_output=True, text=True, timeout=600, env=ENV)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads(out.read_text())
    assert doc["n"] == 1 and doc["completed"] == 1 and doc["trials"] == 3 and doc["seed"] == 4
    (row,) = doc["captures"]
    assert row["name"] == "scene01" and row["completed"] and row["error"] is None
    assert 0.0 < row["top"]["object_width_m"] <= row["top"]["stroke_m"] and row["top"]["collision_free"]
    assert row["top"]["com_share"] <= 0.15 and row["top"]["perturbation_share"] == 1.0  # through the centre of mass
    sim = row["sim"]
    # the known answer: scene01 is lifted by the shipped weights, exactly and in the three perturbed trials of seed 4
    assert row["outcome"] == "executed" and sim["success"] and sim["reason"] == "ok"
    assert sim["trials"] == 3 and sim["successes"] == 3 and sim["trial_successes"] == [True, True, True]
    assert len(row["content_sha256"]) == 64 and doc["schema"] == 3 and doc["provenance"]["weights_sha256"]
    assert sim["success_rate"] == round(sim["successes"] / 3, 4) == doc["trial_success_rate"]
    assert doc["lifted"] == int(sim["success"])
    assert "perturbed trials" in r.stdout


def test_bench_captures_bad_folder_is_a_clean_error(tmp_path):
    (tmp_path / "not_a_capture").mkdir()
    r = subprocess.run([GFLAB, "bench", "captures", str(tmp_path / "not_a_capture")], capture_output=True, text=True,
                       timeout=120, env=ENV)
    assert r.returncode == 1 and "not a capture folder" in r.stderr and "Traceback" not in r.stderr

