"""Outputs that are safe to reuse and errors that never surprise, through the command line as a user meets them.

Each case checks the exit code, the one-line message (no traceback) and the file tree before and after: nothing
written, or the previous run intact. The fault-injection test kills ``gflab grasp --overwrite`` at random moments
of its write phase (slowed by ``GFLAB_TEST_WRITE_DELAY``, see :mod:`gflab.fileio`) and finds the run folder always
either the old run or the complete new one.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gflab.runs import SCHEMA

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "samples" / "scene01"
GFLAB = str(Path(sys.executable).parent / "gflab")

RUN_FILES = {"grasp.json", "trajectory.npz", "geometry.npz", "maps.npz", "overlay.png", "run.rrd"}
FAST = ("--weights", "geometric")  # the parameter-free detector: the write phase is the same, the run shorter


def gflab(*args: str, env: dict | None = None, timeout: float = 300, cwd: Path | None = None
          ) -> subprocess.CompletedProcess:
    return subprocess.run([GFLAB, *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})}, cwd=cwd)


def tree(root: Path) -> dict[str, str]:
    """Every path under ``root`` (hidden ones included) -> its SHA-256, "dir", or "link -> target"."""
    out: dict[str, str] = {}
    if not root.exists() and not root.is_symlink():
        return out
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = f"link -> {os.readlink(p)}"
        elif p.is_dir():
            out[rel] = "dir"
        else:
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def one_line_error(r: subprocess.CompletedProcess, *needles: str, code: int = 1) -> str:
    """The single ``gflab: error:`` line of a failed command, checked for the exit code and ``needles``."""
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == code, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("gflab: error:")]
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def nothing_computed(r: subprocess.CompletedProcess) -> None:
    """No stage banner: the command stopped before any compute."""
    assert "✓" not in r.stderr, r.stderr


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> tuple[Path, Path]:
    """A copy of samples/scene01 and a complete run of it (with the replay), made once."""
    root = tmp_path_factory.mktemp("safe")
    cap = root / "capture"
    shutil.copytree(SCENE, cap)
    run = root / "run"
    r = gflab("grasp", cap, *FAST, "--out", run)
    assert r.returncode == 0, r.stderr
    return cap, run


# --------------------------------------------------------------------------------------------------------------
# output folders: checked before any compute
# --------------------------------------------------------------------------------------------------------------
def _immutable(folder: Path) -> bool:
    """Make ``folder`` unwritable even for root (``chattr +i``); False where that is not possible."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return True
    return subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0


@pytest.mark.parametrize("case", ["file", "under_file", "dangling_link", "read_only", "not_empty", "capture"])
def test_unusable_out_is_refused_before_compute(case, tmp_path):
    parent = tmp_path / "p"
    parent.mkdir()
    extra: tuple[str, ...] = ()
    if case == "file":
        out = parent / "out"
        out.write_text("a user's file\n")
        needle = "is a file, not a folder"
    elif case == "under_file":
        (parent / "f").write_text("x")
        out = parent / "f" / "out"
        needle = "is a file, not a folder"
    elif case == "dangling_link":
        out = parent / "out"
        out.symlink_to(parent / "nowhere")
        needle = "dangling symbolic link"
    elif case == "read_only":
        ro = parent / "ro"
        ro.mkdir()
        if not _immutable(ro):
            pytest.skip("cannot make a read-only folder here (no chattr)")
        out = ro / "out"
        needle = "cannot write in"
    elif case == "not_empty":
        out = parent / "out"
        out.mkdir()
        (out / "grasp.json").write_text('{"mine": true}\n')
        needle = "folder exists and is not empty; pass --overwrite to replace it"
    else:
        out = parent / "cap"
        shutil.copytree(SCENE, out)
        extra = ("--overwrite",)
        needle = "is a capture folder"
    before = tree(tmp_path)
    try:
        t0 = time.perf_counter()
        r = gflab("grasp", SCENE, "--no-sim", "--out", out, *extra)
        wall = time.perf_counter() - t0
    finally:
        if case == "read_only" and os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(parent / "ro")])
    one_line_error(r, str(out), needle)
    nothing_computed(r)
    assert wall < 8.0, wall  # the import of the command line only, not 8-13 s of detection
    assert tree(tmp_path) == before


def test_detect_json_pointing_at_a_folder(tmp_path):
    (tmp_path / "j").mkdir()
    before = tree(tmp_path)
    r = gflab("detect", SCENE, "--json", tmp_path / "j")
    one_line_error(r, "is a folder; give a file name")
    nothing_computed(r)
    assert tree(tmp_path) == before


def test_second_writer_is_refused_and_a_killed_writer_releases_the_lock(tmp_path):
    from gflab.fileio import lock_file_for

    out = tmp_path / "out"
    lock = lock_file_for(out)
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\nfrom gflab.fileio import lock_dir\n"
        f"with lock_dir({str(out)!r}):\n    print('locked', flush=True)\n    time.sleep(60)\n")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = gflab("grasp", SCENE, "--no-sim", "--out", out)
        one_line_error(r, str(out), "another gflab run is writing this folder")
        nothing_computed(r)
        with open(lock) as fh:  # the lock is really held: a non-blocking flock fails
            with pytest.raises(BlockingIOError):
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    from gflab.fileio import lock_dir

    with lock_dir(out):  # the OS released the dead writer's lock
        pass
    assert not out.exists() and not lock.exists() and not any(tmp_path.iterdir())


def test_overwrite_replaces_the_folder_as_a_whole(base, tmp_path):
    cap, run = base
    out = tmp_path / "out"
    out.mkdir()
    (out / "grasp.json").write_text('{"mine": true}\n')
    (out / "stale.png").write_text("an old still")
    r = gflab("grasp", SCENE, "--no-sim", *FAST, "--out", out, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == RUN_FILES  # nothing merged, nothing stale kept
    assert json.loads((out / "grasp.json").read_text())["schema"] == SCHEMA
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary sibling, no lock file left


def _wait_for_write_phase(proc: subprocess.Popen, parent: Path, name: str, limit: float = 120,
                          stale: frozenset[Path] = frozenset()) -> None:
    """Until the writer's temporary folder appears (``stale``: temporary folders of earlier, killed writers)."""
    t0 = time.monotonic()
    while not set(parent.glob(f".{name}.tmp-*")) - stale:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() - t0 < limit
        time.sleep(0.05)


@pytest.mark.parametrize("sig, code, line", [
    (signal.SIGTERM, 143, "gflab: terminated (SIGTERM)"),
    pytest.param(signal.SIGINT, 130, "gflab: interrupted", marks=pytest.mark.slow),
    pytest.param(signal.SIGHUP, 129, "gflab: terminated (SIGHUP)", marks=pytest.mark.slow)])
def test_a_signal_during_the_write_leaves_the_old_run_and_no_temporary(base, tmp_path, sig, code, line):
    _, run = base
    out = tmp_path / "out"
    shutil.copytree(run, out)
    before = tree(tmp_path)
    proc = subprocess.Popen([GFLAB, "grasp", str(SCENE), "--no-sim", *FAST, "--out", str(out), "--overwrite"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "GFLAB_TEST_WRITE_DELAY": "0.5"})
    _wait_for_write_phase(proc, tmp_path, "out")
    time.sleep(0.6)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert line in err and "Traceback" not in err, err
    assert tree(tmp_path) == before  # the old run untouched, the temporary folder and the lock file gone


def _kill_during_write(out: Path, delay: float, rng: random.Random) -> float:
    """Start ``gflab grasp --overwrite`` into ``out``, SIGKILL it at a random moment after its temporary folder
    appears (the write phase: the recording, 6 files and the swap, each file and the swap after ``delay``, takes
    about 3 s; the window runs a little past it); returns the moment chosen (s)."""
    stale = frozenset(out.parent.glob(f".{out.name}.tmp-*"))
    proc = subprocess.Popen([GFLAB, "grasp", str(SCENE), "--no-sim", *FAST, "--out", str(out), "--overwrite"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "GFLAB_TEST_WRITE_DELAY": str(delay)})
    _wait_for_write_phase(proc, out.parent, out.name, stale=stale)
    at = rng.uniform(0.0, 4.0)
    time.sleep(at)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    return at


@pytest.mark.slow
def test_killed_at_random_during_the_write_the_folder_is_old_or_new(base, tmp_path):
    from gflab.runs import load_run

    _, run = base
    out = tmp_path / "out"
    shutil.copytree(run, out)
    rng = random.Random(28)
    outcomes: dict[str, list[float]] = {"old": [], "new": []}
    for _ in range(20):
        before = tree(out)
        at = _kill_during_write(out, 0.25, rng)
        after = tree(out)
        if after == before:
            outcomes["old"].append(round(at, 2))
            continue
        assert set(after) == RUN_FILES, sorted(after)  # the complete new run, nothing else
        load_run(out)  # every file readable
        doc = json.loads((out / "grasp.json").read_text())
        assert doc["schema"] == SCHEMA and doc["scene"] == str(SCENE)
        outcomes["new"].append(round(at, 2))
    assert outcomes["old"] and outcomes["new"]  # the kills fell before and after the swap
    # a later run removes the temporary folders the killed ones left
    r = gflab("grasp", SCENE, "--no-sim", *FAST, "--out", out, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    print(outcomes)


# --------------------------------------------------------------------------------------------------------------
# gflab replay on malformed run folders
# --------------------------------------------------------------------------------------------------------------
def _edit_json(run: Path, fn) -> None:
    doc = json.loads((run / "grasp.json").read_text())
    doc = fn(doc)
    (run / "grasp.json").write_text(json.dumps(doc))


def _set(doc: dict, key: str, value) -> dict:
    doc[key] = value
    return doc


def _rank_as_text(doc: dict) -> dict:
    doc["chosen"]["rank"] = "1"
    return doc


def _npz_rewrite(run: Path, name: str, **changes) -> None:
    with np.load(run / name) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    with open(run / name, "wb") as f:
        np.savez(f, **arrays)


def _over_the_limits(run: Path) -> None:
    with np.load(run / "trajectory.npz") as z:
        q = z["q"].copy()
    q[len(q) // 2, 1] = 4.0  # joint2 far past its limit
    _npz_rewrite(run, "trajectory.npz", q=q)


def _object_array(run: Path) -> None:
    with np.load(run / "trajectory.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["q"] = np.array([object()] * 3, dtype=object)
    with open(run / "trajectory.npz", "wb") as f:
        np.savez(f, **arrays)


CORRUPTIONS = {
    "grasp_list": (lambda r: (r / "grasp.json").write_text("[]"), "grasp.json", "a JSON object is expected"),
    "scene_number": (lambda r: _edit_json(r, lambda d: _set(d, "scene", 5)), "grasp.json", "'scene'"),
    "rank_text": (lambda r: _edit_json(r, _rank_as_text), "grasp.json", "chosen.rank must be an integer"),
    "schema_newer": (lambda r: _edit_json(r, lambda d: _set(d, "schema", 99)), "grasp.json", "newer gflab"),
    "grasps_strings": (lambda r: _edit_json(r, lambda d: _set(d, "grasps", ["x"])), "grasp.json", "grasps[0]"),
    "trajectory_empty": (lambda r: (r / "trajectory.npz").write_bytes(b""), "trajectory.npz", "empty"),
    "trajectory_truncated": (lambda r: (r / "trajectory.npz").write_bytes((r / "trajectory.npz").read_bytes()[:500]),
                             "trajectory.npz", "not a readable .npz"),
    "trajectory_object": (_object_array, "trajectory.npz", "'q'"),
    "trajectory_limits": (_over_the_limits, "trajectory.npz", "joint2 position"),
    "maps_garbage": (lambda r: (r / "maps.npz").write_bytes(os.urandom(2000)), "maps.npz", "not a readable .npz"),
    "geometry_counts": (lambda r: _npz_rewrite(r, "geometry.npz", object_sizes=np.array([1, 2, 3, 4, 5])),
                        "geometry.npz", "object_sizes"),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_replay_of_a_malformed_run_is_one_line(base, tmp_path, case):
    _, run = base
    bad = tmp_path / "run"
    shutil.copytree(run, bad)
    corrupt, fname, needle = CORRUPTIONS[case]
    corrupt(bad)
    before = tree(tmp_path)
    r = gflab("replay", bad)
    line = one_line_error(r, fname, needle)
    assert "gflab: interrupted" not in r.stderr, line  # an EOFError is not a Ctrl-C
    assert tree(tmp_path) == before


def test_replay_needs_only_the_run_folder(base, tmp_path):
    """The capture moved away: the replay puts the same true objects on the table (stored in geometry.npz) and gives
    the same verdict bit for bit."""
    cap, run = base
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    first = json.loads((copy / "grasp.json").read_text())["sim"]
    moved = tmp_path / "moved-capture"
    shutil.move(str(cap), moved)
    try:
        r = gflab("replay", copy)
    finally:
        shutil.move(str(moved), cap)
    assert r.returncode == 0, r.stderr
    assert json.loads((copy / "grasp.json").read_text())["sim"] == first


def _as_schema_1(doc: dict) -> dict:
    """A grasp.json as gflab wrote it before schemas: no ``schema`` key, both widths named ``width_m``."""
    doc = {k: v for k, v in doc.items() if k != "schema"}
    doc["grasps"] = [{("width_m" if k == "object_width_m" else k): v for k, v in g.items()} for g in doc["grasps"]]
    if doc.get("chosen"):
        doc["chosen"] = {"rank": doc["chosen"]["rank"], "T_base_tcp": doc["chosen"]["T_base_tcp"],
                         "width_m": doc["chosen"]["opening_m"]}
    return doc


def test_an_older_run_without_schema_is_read_as_it_was(base, tmp_path):
    from gflab.runs import load_run

    _, run = base
    old = tmp_path / "run"
    shutil.copytree(run, old)
    _edit_json(old, _as_schema_1)
    with np.load(old / "geometry.npz") as z:
        arrays = {k: z[k] for k in z.files if k != "schema" and not k.startswith("sim_")}
    with open(old / "geometry.npz", "wb") as f:
        np.savez_compressed(f, **arrays)
    saved = load_run(old)
    assert saved.schema == 1 and saved.sim_objects is None  # replay re-reads scene.json through the stored path
    new = load_run(run)
    assert new.schema == SCHEMA and new.sim_objects and all(o.vertices is not None for o in new.sim_objects)
    assert [p.width_m for p in saved.candidates] == [p.width_m for p in new.candidates]


def test_version():
    from gflab import __version__

    r = gflab("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"gflab {__version__}"


# --------------------------------------------------------------------------------------------------------------
# checkpoints
# --------------------------------------------------------------------------------------------------------------
def _checkpoint(tmp_path: Path, name: str, **config) -> Path:
    import torch

    from gflab.weights import default_weights

    payload = torch.load(default_weights(), weights_only=True)
    payload["config"].update(config)
    if name == "nan":
        k = next(k for k, v in payload["state_dict"].items() if v.is_floating_point())
        payload["state_dict"][k] = payload["state_dict"][k].clone().fill_(float("nan"))
    f = tmp_path / f"{name}.pt"
    torch.save(payload, f)
    return f


class _Evil:
    def __reduce__(self):
        return (os.system, ("touch PWNED",))


@pytest.mark.parametrize("case, config, needle", [
    ("size0", {"size": 0}, "not a gflab checkpoint (size 0"),
    ("size100", {"size": 100}, "not a gflab checkpoint (size 100"),
    ("chans2", {"in_chans": 2}, "not a gflab checkpoint (in_chans 2"),
    ("nan", {}, "weights are not finite"),
    ("pickle", None, "not a gflab checkpoint (it holds Python objects"),
])
def test_bad_checkpoints_are_one_line(tmp_path, case, config, needle):
    import torch

    if config is None:
        f = tmp_path / "evil.pt"
        torch.save({"format": "gflab-checkpoint", "x": _Evil()}, f)
    else:
        f = _checkpoint(tmp_path, case, **config)
    before = tree(tmp_path)
    r = gflab("grasp", SCENE, "--weights", f, "--out", tmp_path / "out", cwd=tmp_path)
    line = one_line_error(r, str(f), needle)
    assert "weights_only" not in line and len(r.stderr.strip().splitlines()) == 1
    nothing_computed(r)  # the weights are checked before the point cloud is built
    assert tree(tmp_path) == before  # no output, and the pickle never ran (no PWNED file)


# --------------------------------------------------------------------------------------------------------------
# gflab view
# --------------------------------------------------------------------------------------------------------------
def test_view_bind_and_ports(base):
    import socket

    _, run = base
    with socket.socket() as busy:
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = gflab("view", run, "--bind", "0.0.0.0", "--port", port, timeout=60)
    assert "anyone who can reach this machine on the network can read the recordings" in r.stderr
    one_line_error(r, f"--port {port}: the port is in use")
    r = gflab("view", run, "--bind", "10.255.255.1", timeout=60)
    one_line_error(r, "--bind 10.255.255.1: not an address of this machine")
    r = gflab("view", run, "--bind", "no such host", timeout=60)
    one_line_error(r, "--bind no such host: not an address or host name")
    r = gflab("view", run, "--port", "70000", timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "65535" in r.stderr
