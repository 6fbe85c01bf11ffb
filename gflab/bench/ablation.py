"""Ablations: `gflab bench ablation` — the paper's DCM variants (its Table 4) and HIGSA against a plain softmax
attention block (its Table 1), each trained with the same budget on the same synthetic data.

Protocol (identical for every variant; only the constructor options of
:class:`gflab.grasp.graspformer.GraspFormer` differ, see :data:`VARIANTS`):

- data: a gflab synthetic root with ``train/`` and ``test/`` (default ``data/synth``; when no root is given and it is
  absent, a small one is generated into a temporary folder with :func:`gflab.data.synth.generate.generate_dataset`). Training and its
  validation carve-out use ``train/`` only (:func:`gflab.data.make_dataset`); the test split is ``test/``, whose
  objects never appear in ``train/`` (object-wise);
- training: :func:`gflab.train.train` with ``budget_batches`` batches of ``batch_size`` (two "epochs" of half the
  budget — an odd budget is rounded up to even — the learning rate halved for the second), AdamW, smooth-L1 on the four maps, the same seed, so every
  variant sees the same batches in the same order (initial weights differ where the architectures differ); the final
  weights of each variant are kept (no selection inside a run);
- selection on validation, test touched once: every variant is scored (:func:`gflab.eval.evaluate_model`, top-1
  rectangle metric) on the validation images carved from ``train/`` (the same images for every variant); the variant
  with the best validation accuracy is then evaluated once on the object-wise test split (or its first ``max_test``
  images). The table reports validation accuracies; only the selected variant has a test figure;
- parameters: the whole model, the attention modules (HIGSA or MSA, every GTB), the Grasp Transformer blocks and the
  DCMs.

Wall time (measured with ``graspformer_s``, batches of 16 at 128 px, one thread of this 2-core AMD EPYC while other
jobs were running): about 0.5 s per training batch and 2 s per 100 test images, so the CLI default (600 batches) takes
about 5–6 min per variant and 30 min for the five. A single seed's accuracy on the 300-image test split has a
binomial standard error of about 2.5 points; repeat with other ``--seed`` values before reading small differences.

The paper's Table 1 reports HIGSA at about 2 % of a transformer block's parameters. gflab's HIGSA uses per-head
d_k×d_k projections (paper Eq. 7) and a depthwise positional term; its MSA is ViT's (C×3C QKV + C×C output), so the
attention parameter ratio reported here is ``attn_params(higsa) / attn_params(msa)`` for the same widths.

JSON (``--json``, written atomically)::

    {"variants": [{"name", "description", "model_kwargs", "params", "attn_params", "gtb_params", "dcm_params",
                   "val_accuracy", "val_correct", "n_val", "train_batches", "final_train_loss", "train_s", "eval_s",
                   "checkpoint"}, ...],
     "selected": {"name", "val_accuracy", "test_accuracy", "test_correct", "n_test"},
     "attn_param_ratio_higsa_msa", "model", "budget_batches", "batch_size", "size", "lr", "seed", "root",
     "generated_data", "n_train_images", "n_test_images", "machine", "date", "command"}
"""

from __future__ import annotations

import csv
import os
import shutil
import tempfile
import time
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gflab.report import machine_info, report_console, utc_now, write_report
from gflab.errors import DatasetError, GflabError


@dataclass(frozen=True)
class Variant:
    """One ablation row: a name, what it changes, and the GraspFormer constructor options that make it."""

    name: str
    description: str
    model_kwargs: dict[str, Any] = field(default_factory=dict)


VARIANTS: tuple[Variant, ...] = (
    Variant("baseline", "GraspFormer: HIGSA, DCM with L2 norm, relative importance and skip", {}),
    Variant("dcm_l1", "DCM: L1 instead of L2 norm over space", {"dcm_norm": "l1"}),
    Variant("dcm_no_relative", "DCM: no relative importance (same normaliser for every channel)",
            {"dcm_relative": False}),
    Variant("dcm_no_skip", "DCM: no skip connection", {"dcm_skip": False}),
    Variant("msa", "plain softmax multi-head self-attention over pixels instead of HIGSA", {"attn": "msa"}),
)
VARIANT_NAMES = tuple(v.name for v in VARIANTS)

DEFAULT_ROOT = Path("data/synth")
# A small dataset for when no root is given and data/synth is absent (about a minute to generate on one core).
FALLBACK_SCENES = {"train": 160, "test": 40}


def select_variants(names: str | list[str] | None) -> list[Variant]:
    """The variants named in ``names`` (comma-separated or a list), in :data:`VARIANTS` order; all when None."""
    if names is None:
        return list(VARIANTS)
    want = [s.strip() for s in (names.split(",") if isinstance(names, str) else names) if s.strip()]
    bad = [w for w in want if w not in VARIANT_NAMES]
    if bad or not want:
        raise GflabError(f"unknown ablation variant(s) {bad or want}; choose from {', '.join(VARIANT_NAMES)}")
    return [v for v in VARIANTS if v.name in want]


def param_counts(model) -> dict[str, int]:
    """Parameter counts of a GraspFormer: ``params`` (all), ``attn_params`` (HIGSA/MSA modules), ``gtb_params``
    (Grasp Transformer blocks, attention included) and ``dcm_params`` (deep channel modulators)."""
    from gflab.grasp.attention import HIGSA, MSA
    from gflab.grasp.graspformer import DCM, GraspTransformerBlock

    def count(types) -> int:
        return sum(p.numel() for m in model.modules() if isinstance(m, types) for p in m.parameters())

    return {"params": sum(p.numel() for p in model.parameters()), "attn_params": count((HIGSA, MSA)),
            "gtb_params": count(GraspTransformerBlock), "dcm_params": count(DCM)}


def ensure_data(root: str | Path | None, size: int, seed: int = 0, scenes: dict[str, int] | None = None,
                tmp_parent: str | Path | None = None, default_root: str | Path = DEFAULT_ROOT) -> tuple[Path, bool]:
    """(data root with ``train/`` and ``test/``, generated?).

    ``root`` given: it must hold both folders. ``root`` None: ``default_root`` (``data/synth``) when it holds both,
    else a small synthetic dataset (``scenes`` per split, default :data:`FALLBACK_SCENES`, at ``size`` px) generated
    into a new folder under ``tmp_parent`` (the caller removes it).

    Raises:
        DatasetError: ``root`` is missing or lacks ``train/`` or ``test/``.
    """
    from gflab.data.factory import synth_roots

    if root is not None:
        if not Path(root).exists():
            raise DatasetError(f"{root}: dataset root does not exist (leave --root out to use {default_root} or a "
                               f"generated dataset)")
        if synth_roots(root) is None:
            raise DatasetError(f"{root}: not a gflab synthetic root (needs train/ and test/ folders; make them with "
                               f"`gflab synth {root}/train --split train` and `gflab synth {root}/test --split test`)")
        return Path(root), False
    if synth_roots(default_root) is not None:
        return Path(default_root), False
    from gflab.data.synth.generate import generate_dataset

    scenes = dict(FALLBACK_SCENES, **(scenes or {}))
    out = Path(tempfile.mkdtemp(prefix="gflab-ablation-data-", dir=tmp_parent))
    for split, n in scenes.items():
        generate_dataset(out / split, n_scenes=n, split=split, seed=seed + (0 if split == "train" else 1),
                         size=size, progress=False)
    return out, True


def _final_loss(run_dir: Path) -> float | None:
    rows = list(csv.DictReader((run_dir / "metrics.csv").open())) if (run_dir / "metrics.csv").exists() else []
    return float(rows[-1]["train_loss"]) if rows else None


def run_variant(variant: Variant, data_root: Path, run_dir: Path, *, model: str = "graspformer_s",
                budget_batches: int = 600, batch_size: int = 16, size: int = 128, lr: float = 5e-4, seed: int = 0,
                threads: int = 0, depth: str = "perfect", val=None) -> dict[str, Any]:
    """Train one variant with the shared budget and score it on the validation split; returns its table row.

    ``val``: the validation :class:`gflab.data.factory.Subset` (default: the one training carves from ``train/``).
    """
    from gflab.data.factory import DatasetConfig, make_dataset
    from gflab.eval import evaluate_model
    from gflab.grasp.checkpoint import load_checkpoint
    from gflab.train import TrainConfig, train

    epochs = 2 if budget_batches >= 2 else 1
    data = DatasetConfig(kind="synth", root=str(data_root), depth=depth, seed=seed, max_val_items=0)
    cfg = TrainConfig(model=model, data=data, out=str(run_dir), epochs=epochs,
                      batches_per_epoch=-(-budget_batches // epochs), batch_size=batch_size, lr=lr, lr_step=1,
                      size=size, threads=threads, model_kwargs=dict(variant.model_kwargs))
    t0 = time.perf_counter()
    res = train(cfg)
    train_s = time.perf_counter() - t0
    net, config = load_checkpoint(res["last"])
    if val is None:
        val = make_dataset(replace(cfg.data, max_val_items=300)).val
    t1 = time.perf_counter()
    ev = evaluate_model(net, config, val.base, val.indices, progress=False)
    row = {"name": variant.name, "description": variant.description, "model_kwargs": dict(variant.model_kwargs)}
    row.update(param_counts(net))
    row.update({"val_accuracy": float(ev["accuracy"]), "val_correct": int(ev["correct"]), "n_val": int(ev["n"]),
                "train_batches": int(sum(r["batches"] for r in res["epochs"])),
                "final_train_loss": _final_loss(run_dir), "train_s": round(train_s, 2),
                "eval_s": round(time.perf_counter() - t1, 2), "checkpoint": str(res["last"])})
    return row


def evaluate_selected(rows: list[dict[str, Any]], test_base, max_test: int = 0) -> dict[str, Any]:
    """Evaluate the variant with the best validation accuracy (first on ties) once on the test split."""
    from gflab.eval import evaluate_model
    from gflab.grasp.checkpoint import load_checkpoint

    best = max(rows, key=lambda r: r["val_accuracy"])
    net, config = load_checkpoint(best["checkpoint"])
    idx = list(range(len(test_base)))[: max_test or None]
    ev = evaluate_model(net, config, test_base, idx, progress=False)
    return {"name": best["name"], "val_accuracy": best["val_accuracy"], "test_accuracy": float(ev["accuracy"]),
            "test_correct": int(ev["correct"]), "n_test": int(ev["n"])}


def run_ablation(budget_batches: int = 600, size: int = 128, root: str | Path | None = None,
                 model: str = "graspformer_s", batch_size: int = 16, lr: float = 5e-4,
                 variants: str | list[str] | None = None, max_test: int = 0, seed: int = 0, threads: int = 0,
                 keep: str | Path | None = None, progress: bool | None = None,
                 fallback_scenes: dict[str, int] | None = None, depth: str = "perfect") -> dict[str, Any]:
    """Train and evaluate every variant (see the module docstring); returns the JSON document.

    Args:
        budget_batches: training batches per variant. size: input size (multiple of 32). root: synthetic data
            root (``train/`` + ``test/``); None: ``data/synth`` if present, else a small generated one
            (:func:`ensure_data`).
        model: the GraspFormer builder (``graspformer_s``; ``graspformer_test`` for smoke tests).
        variants: subset of :data:`VARIANT_NAMES`. max_test: cap on test images (0 = all).
        keep: keep each variant's run folder (checkpoints, metrics.csv) under ``keep/<variant>``.
        fallback_scenes: scene counts of the generated dataset (default :data:`FALLBACK_SCENES`).
    """
    import sys

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from gflab.data.factory import open_dataset, synth_roots
    from gflab.grasp.registry import is_model

    if budget_batches < 1:
        raise GflabError(f"--budget-batches {budget_batches}: need at least 1")
    if size < 32 or size % 32:
        raise GflabError(f"--size {size}: must be a positive multiple of 32")
    if not is_model(model) or not model.startswith("graspformer"):
        raise GflabError(f"--model {model!r}: the ablation needs a GraspFormer (graspformer, graspformer_s, "
                         f"graspformer_test)")
    chosen = select_variants(variants)
    if progress is None:
        progress = sys.stderr.isatty() and os.environ.get("GFLAB_NO_PROGRESS") is None
    con = Console(stderr=True, highlight=False)
    work = Path(tempfile.mkdtemp(prefix="gflab-ablation-"))
    try:
        with con.status("preparing data", spinner="dots") if progress else nullcontext():
            data_root, generated = ensure_data(root, size, seed=seed, scenes=fallback_scenes, tmp_parent=work)
        from gflab.data.factory import DatasetConfig, make_dataset

        tr_root, te_root = synth_roots(data_root)
        test_base = open_dataset("synth", te_root, depth)
        n_train = len(open_dataset("synth", tr_root, depth))
        val = make_dataset(DatasetConfig(kind="synth", root=str(data_root), depth=depth, seed=seed,
                                         max_val_items=300)).val
        rows = []
        runs_root = Path(keep) if keep is not None else work / "runs"
        with Progress(TextColumn("[bold]bench ablation"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[stage]}"), TimeElapsedColumn(), console=con,
                      disable=not progress) as prog:
            task = prog.add_task("ablation", total=len(chosen), stage="")
            for v in chosen:
                prog.update(task, stage=f"{v.name}: training {budget_batches} batches, then validation")
                row = run_variant(v, data_root, runs_root / v.name, model=model, budget_batches=budget_batches,
                                  batch_size=batch_size, size=size, lr=lr, seed=seed, threads=threads,
                                  depth=depth, val=val)
                rows.append(row)
                con.print(f"[green]✓[/] {v.name:<16} val acc {100 * row['val_accuracy']:.1f} % ({row['val_correct']}/"
                          f"{row['n_val']})  params {row['params']:,}  train {row['train_s']:.0f} s")
                prog.update(task, advance=1)
            prog.update(task, stage="the best on validation, once on test")
            selected = evaluate_selected(rows, test_base, max_test)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    by = {r["name"]: r for r in rows}
    ratio = (by["baseline"]["attn_params"] / by["msa"]["attn_params"]) if {"baseline", "msa"} <= set(by) else None
    cmd = f"gflab bench ablation --budget-batches {budget_batches} --size {size}"
    if model != "graspformer_s":
        cmd += f" --model {model}"
    if generated:
        cmd += " (data generated: " + ", ".join(f"{k} {v} scenes" for k, v in
                                                 dict(FALLBACK_SCENES, **(fallback_scenes or {})).items()) + ")"
    return {
        "variants": rows, "selected": selected,
        "attn_param_ratio_higsa_msa": None if ratio is None else round(ratio, 4),
        "model": model, "budget_batches": budget_batches, "batch_size": batch_size, "size": size, "lr": lr,
        "seed": seed, "depth": depth, "root": None if generated else str(data_root), "generated_data": generated,
        "n_train_images": n_train, "n_test_images": len(test_base), "max_test": max_test,
        "machine": machine_info(), "date": utc_now(), "command": cmd,
    }


def print_ablation_table(doc: dict[str, Any], console=None) -> None:
    """The ablation table (rich): accuracy, parameters (model, attention, GTBs, DCMs), train/eval time."""
    from rich.table import Table

    con = console or report_console()
    tab = Table(title=f"gflab bench ablation — {doc['model']}, {doc['budget_batches']} batches × {doc['batch_size']} "
                      f"at {doc['size']} px, top-1 on {doc['variants'][0]['n_val'] if doc['variants'] else 0} "
                      f"validation images")
    for c in ("variant", "val top-1", "params", "attention params", "GTB params", "DCM params", "train s", "eval s",
              "final loss"):
        tab.add_column(c, justify="left" if c == "variant" else "right")
    for r in doc["variants"]:
        loss = "" if r["final_train_loss"] is None else f"{r['final_train_loss']:.4f}"
        tab.add_row(r["name"], f"{100 * r['val_accuracy']:.1f} %", f"{r['params']:,}", f"{r['attn_params']:,}",
                    f"{r['gtb_params']:,}", f"{r['dcm_params']:,}", f"{r['train_s']:.0f}", f"{r['eval_s']:.0f}", loss)
    con.print(tab)
    sel = doc.get("selected")
    if sel:
        con.print(f"selected on validation: {sel['name']}; its test top-1 (the test split's only use): "
                  f"{100 * sel['test_accuracy']:.1f} % ({sel['test_correct']}/{sel['n_test']} unseen-object images)")
    if doc.get("attn_param_ratio_higsa_msa") is not None:
        con.print(f"HIGSA / MSA attention parameters: {100 * doc['attn_param_ratio_higsa_msa']:.1f} % "
                  f"(paper Table 1: about 2 % of a transformer block)")


def run_ablation_cli(budget_batches: int, size: int, json_out: Path | None, root: Path | None,
                     model: str = "graspformer_s", batch_size: int = 16, lr: float = 5e-4, variants: str | None = None,
                     max_test: int = 0, seed: int = 0, threads: int = 0, keep: Path | None = None) -> dict[str, Any]:
    """`gflab bench ablation`: run, print the table, optionally write the JSON."""
    doc = run_ablation(budget_batches=budget_batches, size=size, root=root, model=model, batch_size=batch_size,
                       lr=lr, variants=variants, max_test=max_test, seed=seed, threads=threads, keep=keep)
    con = report_console()
    print_ablation_table(doc, con)
    if json_out is not None:
        con.print(f"wrote {write_report(doc, json_out)}")
    return doc
