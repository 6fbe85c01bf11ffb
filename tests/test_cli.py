"""The command line tells the truth: choices listed and checked by the parser, exit codes as documented."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

GFLAB = str(Path(sys.executable).parent / "gflab")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([GFLAB, *args], capture_output=True, text=True, timeout=120)


def test_exit_codes():
    assert _run("--help").returncode == 0
    bad_choice = _run("bench", "sim", "--physics", "nope")
    assert bad_choice.returncode == 2 and "'nope' is not one of 'nominal', 'lenient'" in bad_choice.stderr
    bad_set = _run("bench", "sim", "--objects", "/nonexistent/meshes")
    assert bad_set.returncode == 1 and "folder of mesh files" in bad_set.stderr
    assert _run("no-such-command").returncode == 2
    assert _run("grasp", "--top-k", "0", "samples/scene01").returncode == 2  # below the option's minimum
    missing = _run("replay", "/nonexistent/run")
    assert missing.returncode == 1 and "grasp.json: not found" in missing.stderr and "Traceback" not in missing.stderr


def test_help_lists_choices_and_exit_codes():
    out = _run("eval", "--help").stdout
    assert "jacquard" in out and "cornell" in out and "synth" in out and "Exit codes" in out
    grasp_help = _run("grasp", "--help").stdout
    assert "--seed" in grasp_help and "--trials" in grasp_help  # the seed picks the perturbed trials
    assert "planning" in grasp_help  # --top-k says what it controls


def test_angle_bins_for_a_model_without_them_is_a_clear_error(tiny_jacquard, tmp_path):
    """``gflab train --angle-bins`` on a CNN baseline: exit code 1, the model and the option named, no traceback,
    no run folder contents written."""
    out = tmp_path / "run"
    res = _run("train", "--model", "ggcnn_test", "--dataset", "jacquard", "--root", str(tiny_jacquard), "--out",
               str(out), "--epochs", "1", "--batches-per-epoch", "1", "--batch-size", "2", "--size", "64",
               "--split", "image", "--angle-bins", "6")
    assert res.returncode == 1, res.stderr
    assert "ggcnn_test" in res.stderr and "angle_bins" in res.stderr and "Traceback" not in res.stderr
    assert not any(out.glob("*.pt"))
    assert "--angle-bins" in _run("train", "--help").stdout


def test_depth_reference_and_several_roots_on_the_command_line(tiny_jacquard, tmp_path):
    """``--depth-reference`` lists and checks its choices; a missing second ``--root`` is exit code 1 naming it, with
    nothing written."""
    bad = _run("train", "--root", str(tiny_jacquard), "--out", str(tmp_path / "a"), "--depth-reference", "median")
    assert bad.returncode == 2 and "'median' is not one of 'mean', 'table'" in bad.stderr
    missing = tmp_path / "nope"
    out = tmp_path / "b"
    res = _run("train", "--dataset", "jacquard", "--root", str(tiny_jacquard), "--root", str(missing), "--out",
               str(out), "--epochs", "1", "--batches-per-epoch", "1", "--size", "64")
    assert res.returncode == 1 and str(missing) in res.stderr and "Traceback" not in res.stderr
    assert not any(out.glob("*.pt"))
