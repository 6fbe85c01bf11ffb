"""`gflab bench ablation`: every variant trained with the same tiny budget and evaluated on the same test split.

Runs at a smoke-test budget (4 batches of 2 at 64 px, ``graspformer_test`` widths, a generated 24 + 3 scene
dataset), so it checks the protocol, the table and the parameter bookkeeping, not the accuracies themselves.
"""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from gflab.bench.ablation import VARIANT_NAMES, ensure_data, param_counts, select_variants
from gflab.cli import app
from gflab.errors import DatasetError, GflabError

# graspformer_test: dims (8, 16, 16, 32), heads (1, 2, 2, 4), one GTB per stage
TEST_STAGES = ((8, 1), (16, 2), (16, 2), (32, 4))


def higsa_params(c: int, k: int) -> int:
    """HIGSA: grouped QKV 1×1 (3C²/k), output projection (C² + C), two depthwise 3×3 (18C), one α per head."""
    return 3 * c * c // k + c * c + c + 18 * c + k


def msa_params(c: int) -> int:
    """ViT attention: QKV linear (3C², no bias) and output linear (C² + C)."""
    return 4 * c * c + c


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    from gflab.data.synth.generate import generate_dataset

    root = tmp_path_factory.mktemp("abl_data")
    generate_dataset(root / "train", n_scenes=24, split="train", seed=0, size=64, kind="single", progress=False)
    generate_dataset(root / "test", n_scenes=3, split="test", seed=1, size=64, kind="single", progress=False)
    return root


@pytest.fixture(scope="module")
def cli_run(data_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("abl") / "ablation.json"
    r = CliRunner().invoke(app, ["bench", "ablation", "--budget-batches", "4", "--size", "64", "--model",
                                 "graspformer_test", "--batch-size", "2", "--root", str(data_root), "--json", str(out),
                                 "--threads", "1"])
    assert r.exit_code == 0, (r.output, r.exception)
    return json.loads(out.read_text()), r.output


def test_every_variant_has_params_and_accuracy(cli_run):
    doc, output = cli_run
    assert [v["name"] for v in doc["variants"]] == list(VARIANT_NAMES)
    n_val = {v["n_val"] for v in doc["variants"]}
    assert len(n_val) == 1 and n_val.pop() >= 1  # the same validation images for every variant
    for v in doc["variants"]:
        assert 0.0 <= v["val_accuracy"] <= 1.0 and v["val_correct"] == round(v["val_accuracy"] * v["n_val"])
        assert "accuracy" not in v and "n_test" not in v  # no variant is scored on the test split
        assert v["params"] > v["gtb_params"] > v["attn_params"] > 0 and v["dcm_params"] > 0
        assert v["train_batches"] == 4 and v["final_train_loss"] > 0
        assert v["name"] in output
    # the test split is used once, for the variant validation picked
    sel = doc["selected"]
    assert sel["val_accuracy"] == max(v["val_accuracy"] for v in doc["variants"])
    assert sel["name"] == next(v["name"] for v in doc["variants"] if v["val_accuracy"] == sel["val_accuracy"])
    assert sel["n_test"] >= 1 and sel["test_correct"] == round(sel["test_accuracy"] * sel["n_test"])
    assert "selected on validation" in output
    assert doc["generated_data"] is False and doc["budget_batches"] == 4 and doc["size"] == 64
    assert "HIGSA / MSA attention parameters" in output


def test_parameter_counts_known_answers(cli_run):
    doc, _ = cli_run
    by = {v["name"]: v for v in doc["variants"]}
    higsa = sum(higsa_params(c, k) for c, k in TEST_STAGES)
    msa = sum(msa_params(c) for c, _ in TEST_STAGES)
    assert by["baseline"]["attn_params"] == higsa
    assert by["msa"]["attn_params"] == msa
    assert by["msa"]["params"] - by["baseline"]["params"] == msa - higsa  # only the attention differs
    assert doc["attn_param_ratio_higsa_msa"] == pytest.approx(higsa / msa, abs=1e-4)
    for name in ("dcm_l1", "dcm_no_relative", "dcm_no_skip"):  # DCM options change the maths, not the shapes
        assert by[name]["params"] == by["baseline"]["params"]
        assert by[name]["dcm_params"] == by["baseline"]["dcm_params"]


def test_variants_build_the_documented_models():
    from gflab.grasp.attention import MSA
    from gflab.grasp.graspformer import DCM
    from gflab.grasp.registry import create_model

    for v in select_variants(None):
        m = create_model("graspformer_test", **v.model_kwargs)
        dcms = [x for x in m.modules() if isinstance(x, DCM)]
        assert dcms and all(d.norm == v.model_kwargs.get("dcm_norm", "l2") for d in dcms)
        assert all(d.relative == v.model_kwargs.get("dcm_relative", True) for d in dcms)
        assert all(d.skip == v.model_kwargs.get("dcm_skip", True) for d in dcms)
        assert any(isinstance(x, MSA) for x in m.modules()) == (v.name == "msa")
        assert param_counts(m)["params"] == sum(p.numel() for p in m.parameters())


def test_variant_selection():
    assert [v.name for v in select_variants("msa, baseline")] == ["baseline", "msa"]
    with pytest.raises(GflabError, match="nope"):
        select_variants("baseline,nope")


def test_data_root_checked_or_generated(tmp_path, data_root):
    assert ensure_data(data_root, 64) == (data_root, False)
    assert ensure_data(None, 64, default_root=data_root) == (data_root, False)
    (tmp_path / "bad").mkdir()
    with pytest.raises(DatasetError, match="train/"):
        ensure_data(tmp_path / "bad", 64)
    with pytest.raises(DatasetError, match="does not exist"):  # an explicit root is never silently replaced
        ensure_data(tmp_path / "typo", 64)
    root, generated = ensure_data(None, 64, scenes={"train": 2, "test": 1}, tmp_parent=tmp_path,
                                  default_root=tmp_path / "absent")
    assert generated and (root / "train").is_dir() and (root / "test").is_dir()
    assert len([p for p in (root / "train").iterdir() if p.is_dir()]) == 2


def test_bad_options_are_clean_errors(data_root):
    from gflab.bench.ablation import run_ablation

    with pytest.raises(GflabError, match="--size"):
        run_ablation(budget_batches=2, size=50, root=data_root)
    with pytest.raises(GflabError, match="--model"):
        run_ablation(budget_batches=2, size=64, root=data_root, model="ggcnn_test")
