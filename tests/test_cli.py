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
    synth_help = _run("synth", "--help").stdout
    assert "--catalogue" in synth_help and "standard|large" in synth_help and "--more-shapes" not in synth_help


def test_a_missing_second_root_is_a_clear_error(tiny_jacquard, tmp_path):
    """A missing second ``--root`` is exit code 1 naming it, with nothing written."""
    missing = tmp_path / "nope"
    out = tmp_path / "b"
    res = _run("train", "--dataset", "jacquard", "--root", str(tiny_jacquard), "--root", str(missing), "--out",
               str(out), "--epochs", "1", "--batches-per-epoch", "1", "--size", "64")
    assert res.returncode == 1 and str(missing) in res.stderr and "Traceback" not in res.stderr
    assert not any(out.glob("*.pt"))


def test_eval_refuses_a_table_depth_reference_checkpoint(tiny_jacquard, tmp_path):
    """``gflab eval --weights`` of a checkpoint from the removed ``--depth-reference table`` experiment: exit code 1,
    one line naming the file and the experiment, no traceback."""
    from gflab.grasp.checkpoint import save_checkpoint
    from gflab.grasp.registry import create_model

    weights = save_checkpoint(tmp_path / "table.pt", create_model("graspformer_test"),
                              {"model": "graspformer_test", "in_chans": 4, "width_norm": 100.0, "size": 64,
                               "input_norm": "gflab-v2:depth-inpaint-minus-support-plane-clip1,rgb-div255-minus-mean"})
    res = _run("eval", "--weights", str(weights), "--dataset", "jacquard", "--root", str(tiny_jacquard))
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert f"{weights}: made with the table depth reference, removed from gflab" in res.stderr


_EXIT_SCRIPT = """
import atexit, sys, threading, time
from pathlib import Path
from gflab.cli.app import exit_process
out = Path(sys.argv[1])
atexit.register(lambda: (out / "atexit").write_text("ran"))
if sys.argv[2] == "thread":  # a thread that is not a daemon: the exit waits for it
    threading.Thread(target=lambda: (time.sleep(0.5), (out / "thread").write_text("done"))).start()
sys.stdout.write("x" * 100000)  # buffered, no newline: flushed before the process ends
exit_process(3)
"""


def test_exit_process_flushes_runs_atexit_and_keeps_the_code(tmp_path):
    for mode in ("plain", "thread"):
        out = tmp_path / mode
        out.mkdir()
        r = subprocess.run([sys.executable, "-c", _EXIT_SCRIPT, str(out), mode], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 3, r.stderr
        assert r.stdout == "x" * 100000
        assert (out / "atexit").read_text() == "ran"
        assert (out / "thread").exists() == (mode == "thread")
