"""Evaluation with known answers: a fake model that always predicts one known grasp, on images whose ground truth is
written to match it or not, so the top-1 accuracy is known exactly — through ``evaluate_model`` and ``gflab eval``."""

from __future__ import annotations

import ast
import inspect
import json
import math
import re
from pathlib import Path

import pytest
import torch
from torch import nn

from gflab.types import Grasp2D

SIZE = 32  # model input side; the tiny images are 64 px, so the view halves them
IMG = 64
PEAK = (16.0, 16.0)  # model pixel of the fake model's quality peak
ANGLE = 0.3  # rad
WIDTH_N = 0.2  # normalised width → 0.2 · 100 = 20 model px = 40 original px
CONFIG = {"model": "fixed_grasp_test", "in_chans": 4, "width_norm": 100.0, "size": SIZE}


class FixedGraspModel(nn.Module):
    """Whatever the input: a sharp quality peak at model pixel PEAK, angle ANGLE, width WIDTH_N."""

    def __init__(self, in_chans: int = 4) -> None:
        super().__init__()
        self.dummy = nn.Parameter(torch.zeros(1))  # evaluate_model reads the device from the parameters

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        B, _, h, w = x.shape
        yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                                indexing="ij")
        q = torch.exp(-((xx - PEAK[0]) ** 2 + (yy - PEAK[1]) ** 2) / 2.0)[None, None].repeat(B, 1, 1, 1)
        one = torch.ones_like(q) + 0 * self.dummy
        return {"quality": q, "cos": one * math.cos(2 * ANGLE), "sin": one * math.sin(2 * ANGLE),
                "width": one * WIDTH_N}


def predicted_original() -> Grasp2D:
    """The fake model's grasp in the 64-px original image: view pixel p ↦ (p + 0.5)·2 − 0.5, width doubled."""
    s = IMG / SIZE
    w = WIDTH_N * CONFIG["width_norm"] * s
    return Grasp2D(((PEAK[0] + 0.5) * s - 0.5, (PEAK[1] + 0.5) * s - 0.5), ANGLE, w, w / 2)


def _moved(g: Grasp2D, dx: float = 0.0, dangle_deg: float = 0.0) -> Grasp2D:
    return Grasp2D((g.center[0] + dx, g.center[1]), g.angle + math.radians(dangle_deg), g.width, g.jaw)


# ground truth per image (sorted object/image order of the 12 tiny images) and whether the fixed prediction is right
P = predicted_original()
CASES: list[tuple[list[Grasp2D], bool | None]] = [
    ([P], True),                                     # exact
    ([_moved(P, dangle_deg=25)], True),              # 25° off (≤ 30°), same rectangle: IoU well above 0.25
    ([_moved(P, dangle_deg=-28), _moved(P, dx=30)], True),  # one of several matches
    ([_moved(P, dangle_deg=180)], True),             # θ and θ + π are the same grasp
    ([_moved(P, dangle_deg=40)], False),             # angle off by more than 30°
    ([_moved(P, dangle_deg=90)], False),
    ([_moved(P, dx=30)], False),                     # no overlap
    ([_moved(P, dx=-25), _moved(P, dangle_deg=60)], False),
    ([P], True),
    ([], None),                                      # no ground truth: skipped, not counted
    ([_moved(P, dx=2)], True),                       # small shift: IoU > 0.25
    ([_moved(P, dangle_deg=-35)], False),
]
N_COUNTED = sum(c is not None for _, c in CASES)  # 11
N_CORRECT = sum(c is True for _, c in CASES)  # 6


@pytest.fixture
def known_answer_root(tiny_jacquard: Path) -> Path:
    """The tiny Jacquard dataset (4 objects × 3 views) with its grasp files rewritten from CASES."""
    files = sorted(tiny_jacquard.rglob("*_grasps.txt"), key=lambda p: (p.parent.name, int(p.name.split("_")[0])))
    assert len(files) == len(CASES)
    for f, (gts, _) in zip(files, CASES):
        f.write_text("".join(g.to_jacquard_row() + "\n" for g in gts))
    return tiny_jacquard


@pytest.fixture
def fixed_model_checkpoint(tmp_path: Path, monkeypatch) -> Path:
    """A gflab checkpoint of FixedGraspModel, registered (for this test only) as ``fixed_grasp_test``."""
    from gflab.grasp import registry
    from gflab.grasp.checkpoint import save_checkpoint

    monkeypatch.setitem(registry._MODELS, CONFIG["model"], FixedGraspModel)
    return save_checkpoint(tmp_path / "fixed.pt", FixedGraspModel(), CONFIG)


def test_evaluate_model_known_answer(known_answer_root: Path) -> None:
    from gflab.data.jacquard import JacquardDataset
    from gflab.eval import evaluate_model

    base = JacquardDataset(known_answer_root)
    res = evaluate_model(FixedGraspModel(), CONFIG, base, list(range(len(base))), progress=False)
    assert (res["correct"], res["n"], res["skipped_no_ground_truth"]) == (N_CORRECT, N_COUNTED, 1)
    assert res["accuracy"] == N_CORRECT / N_COUNTED
    assert [it["correct"] for it in res["items"]] == [c for _, c in CASES if c is not None]
    for it in res["items"]:  # the prediction came back to the original pixels exactly
        assert it["pred"][:2] == pytest.approx(list(P.center), abs=1e-3)
        assert it["pred"][2] == pytest.approx(math.degrees(ANGLE), abs=1e-3)
        assert it["pred"][3] == pytest.approx(P.width, rel=1e-4)
    # a subset, and per-object accuracy (objects are groups of 3 consecutive images)
    sub = evaluate_model(FixedGraspModel(), CONFIG, base, [0, 1, 4, 5, 6], progress=False)
    assert (sub["correct"], sub["n"]) == (2, 5)
    assert sub["per_object"] == {"obj00": 1.0, "obj01": 0.0, "obj02": 0.0}


def test_gflab_eval_cli_known_answer(known_answer_root: Path, fixed_model_checkpoint: Path, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from gflab.cli import app

    out = tmp_path / "res.json"
    r = CliRunner().invoke(app, ["eval", "--weights", str(fixed_model_checkpoint), "--dataset", "jacquard",
                                 "--root", str(known_answer_root), "--split", "all", "--json", str(out)])
    assert r.exit_code == 0, r.output
    payload = json.loads(out.read_text())
    assert (payload["correct"], payload["n"], payload["skipped_no_ground_truth"]) == (N_CORRECT, N_COUNTED, 1)
    assert payload["accuracy"] == N_CORRECT / N_COUNTED
    text = " ".join(r.output.split())
    assert re.search(rf"accuracy {100 * N_CORRECT / N_COUNTED:.2f} % \({N_CORRECT}/{N_COUNTED}; 95 % Wilson", text), text
    # per-image results and provenance, so that two evaluations pair image by image in `gflab bench compare`
    from gflab.bench.compare import compare_runs
    from gflab.stats import wilson_interval

    assert len(payload["items"]) == N_COUNTED and sum(it["correct"] for it in payload["items"]) == N_CORRECT
    assert payload["wilson95"] == list(wilson_interval(N_CORRECT, N_COUNTED)) and payload["schema"] == 3
    assert payload["command"].startswith("gflab eval --dataset jacquard") and payload["provenance"]["weights_sha256"]
    same = compare_runs(payload, payload)
    assert same["benchmark"] == "eval" and same["n"] == N_COUNTED and same["a_only"] == same["b_only"] == 0


def test_gflab_eval_cli_test_split_is_make_datasets(known_answer_root: Path, fixed_model_checkpoint: Path,
                                                    tmp_path: Path) -> None:
    """``--split test`` evaluates exactly the test subset of make_dataset (same seed and split kind)."""
    from typer.testing import CliRunner

    from gflab.cli import app
    from gflab.data import DatasetConfig, make_dataset

    for kind in ("object", "image"):
        test = make_dataset(DatasetConfig(kind="jacquard", root=str(known_answer_root), split=kind, seed=3)).test
        expected = [CASES[i][1] for i in test.indices if CASES[i][1] is not None]
        out = tmp_path / f"{kind}.json"
        r = CliRunner().invoke(app, ["eval", "--weights", str(fixed_model_checkpoint), "--dataset", "jacquard",
                                     "--root", str(known_answer_root), "--split", "test", "--split-kind", kind,
                                     "--seed", "3", "--json", str(out)])
        assert r.exit_code == 0, r.output
        payload = json.loads(out.read_text())
        assert (payload["correct"], payload["n"]) == (sum(expected), len(expected))


def test_splits_come_from_the_checkpoint_on_its_training_data(known_answer_root: Path, tmp_path: Path,
                                                             monkeypatch) -> None:
    """On the dataset a checkpoint was trained on, eval rebuilds the checkpoint's split (kind, seed, fraction); a
    contradicting --seed is an error; on another dataset the user's values hold."""
    from typer.testing import CliRunner

    from gflab.cli import app
    from gflab.data import DatasetConfig, make_dataset
    from gflab.errors import GflabError
    from gflab.eval import split_config
    from gflab.grasp import registry
    from gflab.grasp.checkpoint import save_checkpoint

    trained = {"kind": "jacquard", "root": str(known_answer_root), "split": "image", "seed": 5,
               "test_fraction": 0.25, "val_fraction": 0.1}
    cfg = split_config({"dataset": trained}, "jacquard", known_answer_root)
    assert (cfg.split, cfg.seed, cfg.test_fraction) == ("image", 5, 0.25)
    with pytest.raises(GflabError, match="--seed 5"):
        split_config({"dataset": trained}, "jacquard", known_answer_root, seed=0)
    with pytest.raises(GflabError, match="--split-kind image"):
        split_config({"dataset": trained}, "jacquard", known_answer_root, split_kind="object")
    other = split_config({"dataset": trained}, "jacquard", tmp_path, seed=2)
    assert (other.split, other.seed, other.test_fraction) == ("object", 2, 0.1)

    monkeypatch.setitem(registry._MODELS, CONFIG["model"], FixedGraspModel)
    ck = save_checkpoint(tmp_path / "trained.pt", FixedGraspModel(), {**CONFIG, "dataset": trained})
    test = make_dataset(DatasetConfig(kind="jacquard", root=str(known_answer_root), split="image", seed=5,
                                      test_fraction=0.25)).test
    expected = [CASES[i][1] for i in test.indices if CASES[i][1] is not None]
    out = tmp_path / "r.json"
    r = CliRunner().invoke(app, ["eval", "--weights", str(ck), "--dataset", "jacquard", "--root",
                                 str(known_answer_root), "--json", str(out)])
    assert r.exit_code == 0, r.output
    payload = json.loads(out.read_text())
    assert (payload["n"], payload["seed"], payload["split_kind"]) == (len(expected), 5, "image")
    r = CliRunner().invoke(app, ["eval", "--weights", str(ck), "--dataset", "jacquard", "--root",
                                 str(known_answer_root), "--seed", "1"])
    assert r.exit_code != 0 and "would test on images it trained on" in str(r.exception)


def test_eval_of_a_parameter_free_baseline(known_answer_root: Path, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from gflab.cli import app

    out = tmp_path / "g.json"
    r = CliRunner().invoke(app, ["eval", "--model", "center_guess", "--dataset", "jacquard", "--root",
                                 str(known_answer_root), "--split", "all", "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert json.loads(out.read_text())["weights"] == "center_guess"
    r = CliRunner().invoke(app, ["eval", "--model", "ggcnn", "--dataset", "jacquard", "--root",
                                 str(known_answer_root)])
    assert r.exit_code != 0 and "--weights" in str(r.exception)


def test_eval_progress_bar_on_stderr(capsys) -> None:
    from gflab.eval import eval_progress, progress_enabled

    with eval_progress(3, enabled=True) as advance:
        for _ in range(3):
            advance()
    cap = capsys.readouterr()
    assert "3/3" in cap.err and cap.out == ""
    with eval_progress(3, enabled=False) as advance:
        advance()
    assert capsys.readouterr().err == ""
    assert progress_enabled() is False  # GFLAB_NO_PROGRESS is set for the tests (and stderr is captured)


def _imports(module) -> set[str]:
    """Every module named in an import statement of ``module`` (imports inside functions included)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(inspect.getsource(module))):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_eval_does_not_import_train() -> None:
    """The arrow goes train → eval only; both open datasets through gflab.data."""
    import gflab.eval
    import gflab.train

    assert "gflab.train" not in _imports(gflab.eval)
    assert "gflab.eval" in _imports(gflab.train)
    assert "gflab.data.factory" in _imports(gflab.eval) and "gflab.data.factory" in _imports(gflab.train)


def test_eval_rebuilds_the_split_of_several_training_roots(known_answer_root: Path, tmp_path: Path,
                                                           monkeypatch) -> None:
    """A checkpoint trained on ``--root A --root B``: eval with the same roots in the same order rebuilds its split
    (a contradicting --seed is an error); other roots, or the same in another order, are another dataset."""
    import shutil

    from typer.testing import CliRunner

    from gflab.cli import app
    from gflab.data import make_dataset
    from gflab.errors import GflabError
    from gflab.eval import split_config
    from gflab.grasp import registry
    from gflab.grasp.checkpoint import save_checkpoint

    roots = []
    for name in ("a", "b"):
        root = tmp_path / name
        for obj in ("obj00", "obj01", "obj02", "obj03"):
            shutil.copytree(known_answer_root / obj, root / ("test" if obj == "obj03" else "train") / obj)
        roots.append(root)
    a, b = roots
    trained = {"kind": "synth", "root": str(a), "extra_roots": [str(b)], "split": "image", "seed": 3,
               "test_fraction": 0.34, "val_fraction": 0.1}
    cfg = split_config({"dataset": trained}, "synth", [a, b])
    assert (cfg.split, cfg.seed, cfg.test_fraction, cfg.roots) == ("image", 3, 0.34, (str(a), str(b)))
    with pytest.raises(GflabError, match="--seed 3"):
        split_config({"dataset": trained}, "synth", [a, b], seed=0)
    for other in ([b, a], [a]):  # object-wise on synthetic roots: their test/ folders, never trained on
        c = split_config({"dataset": trained}, "synth", other)
        assert (c.split, c.seed, c.roots) == ("object", 0, tuple(str(r) for r in other))
        with pytest.raises(GflabError, match="same --root"):  # held-out scenes of train/: not the trained ones
            split_config({"dataset": trained}, "synth", other, split_kind="image")
        assert split_config({"dataset": trained}, "synth", other, split_kind="image", split="all").split == "image"

    monkeypatch.setitem(registry._MODELS, CONFIG["model"], FixedGraspModel)
    ck = save_checkpoint(tmp_path / "trained.pt", FixedGraspModel(), {**CONFIG, "dataset": trained})
    test = make_dataset(cfg).test
    assert {test.base.object_ids[i].split("/")[0] for i in test.indices} == {"a", "b"}  # scenes of both roots
    out = tmp_path / "r.json"
    r = CliRunner().invoke(app, ["eval", "--weights", str(ck), "--dataset", "synth", "--root", str(a), "--root",
                                 str(b), "--json", str(out)])
    assert r.exit_code == 0, r.output
    payload = json.loads(out.read_text())
    n_gt = sum(bool(test.base[i].grasps) for i in test.indices)
    assert (payload["n"], payload["seed"], payload["split_kind"], payload["root"]) == (n_gt, 3, "image", f"{a}+{b}")


#: The shipped weights' top-1 grasps on the tiny boxes (2 objects × 2 views; x, y px, angle deg, width, jaw px,
#: quality) and whether each is correct, as evaluated before ``TrainConfig`` held a ``DatasetConfig``.
SHIPPED_ON_TINY_BOXES = {
    "0_obj00": (True, [37.731, 32.243, -38.445, 7.525, 3.763, 0.891]),
    "1_obj00": (False, [39.22, 29.159, -10.728, 8.142, 4.071, 0.868]),
    "0_obj01": (True, [44.586, 27.854, -50.848, 8.027, 4.013, 0.935]),
    "1_obj01": (True, [24.181, 39.714, 81.087, 8.033, 4.017, 0.999]),
}


def test_shipped_weights_evaluate_as_recorded(tmp_path: Path) -> None:
    """``gflab eval`` of the shipped checkpoint (its config recorded with the earlier, flat training fields) gives
    the per-image results recorded before the training config changed shape."""
    from gflab.eval import evaluate_cli
    from tests.conftest import write_tiny_jacquard

    root = write_tiny_jacquard(tmp_path / "tiny", n_objects=2, n_views=2)
    res = evaluate_cli(weights=None, dataset="jacquard", root=[root], split="all", json_out=tmp_path / "r.json")
    got = {it["image"]: (it["correct"], it["pred"]) for it in res["items"]}
    assert set(got) == set(SHIPPED_ON_TINY_BOXES)
    for image, (correct, pred) in SHIPPED_ON_TINY_BOXES.items():
        assert got[image][0] == correct and got[image][1] == pytest.approx(pred, abs=2e-3), image
    assert json.loads((tmp_path / "r.json").read_text())["correct"] == 3
