"""Evaluation with the rectangle metric: `gflab eval`.

Top-1 protocol: the whole image is resized deterministically to the model size (never a crop placed using the
ground truth), the best decoded grasp (threshold 0: there is always one) is mapped back to the ORIGINAL image's
pixels and matched against every ground-truth rectangle there (angle ≤ 30° mod 180°, IoU > 0.25). Reported
image-wise over the chosen split, plus per object folder.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from gflab.stats import wilson_interval
from gflab.report import machine_info, provenance, utc_now, write_report
from gflab.data.factory import DatasetConfig, make_dataset, synth_roots
from gflab.errors import GflabError
from gflab.grasp.maps import decode_maps
from gflab.grasp.metric import grasp_matches
from gflab.grasp.predictor import outputs_to_maps
from gflab.weights import default_weights


def predict_top1(model, config: dict[str, Any], x) -> "list":
    """Decode the top-1 grasp of a batch of model inputs (B×4×S×S tensor); returns one Grasp2D per image."""
    import torch

    with torch.inference_mode():
        out = model(x)
    res = []
    for b in range(x.shape[0]):
        m = outputs_to_maps({k: v[b:b + 1] for k, v in out.items()})
        g = decode_maps(m["quality"], m["cos"], m["sin"], m["width"], width_norm=float(config["width_norm"]),
                        top_k=1, threshold=0.0)
        res.append((g[0], m))
    return res


def progress_enabled() -> bool:
    """Progress bars only when stderr is a terminal and ``GFLAB_NO_PROGRESS`` is unset."""
    import sys

    return sys.stderr.isatty() and os.environ.get("GFLAB_NO_PROGRESS") is None


@contextmanager
def eval_progress(total: int, enabled: bool | None = None) -> Iterator[Callable[[], None]]:
    """A rich progress bar on stderr for ``total`` images; yields ``advance()`` (call once per image).

    ``enabled=None`` shows it when :func:`progress_enabled`; a disabled bar draws nothing.
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    show = progress_enabled() if enabled is None else bool(enabled)
    with Progress(TextColumn("evaluating"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=Console(stderr=True), disable=not show, transient=False) as prog:
        task = prog.add_task("eval", total=total)
        yield lambda: prog.advance(task)


def evaluate_model(model, config: dict[str, Any], base, indices: list[int],
                   progress: bool | Callable[[], None] = True, overlay_dir: Path | None = None,
                   mode: str = "polygon") -> dict[str, Any]:
    """Top-1 accuracy of ``model`` on ``base[indices]``; returns {"accuracy", "n", "correct", "per_object", "items"}.

    Args:
        model: a grasp network (B×4×S×S → dict of four B×1×S×S maps); evaluated in eval mode on its device.
        config: its checkpoint config ("size", "width_norm").
        base: a base dataset of :class:`gflab.data.common.GraspSample`; ``indices``: which of its images.
        progress: True = a progress bar on stderr (when :func:`progress_enabled`), False = none, or a callable
            called once per image (a caller's shared bar, see :func:`eval_progress`).
        overlay_dir: write one overlay PNG per image there.
        mode: IoU mode of :func:`gflab.grasp.metric.grasp_matches` ("polygon" or "raster").
    """
    if progress is True:
        with eval_progress(len(indices)) as advance:
            return evaluate_model(model, config, base, indices, progress=advance, overlay_dir=overlay_dir, mode=mode)
    import torch

    from gflab.data.dataset import eval_view

    was_training = model.training
    model.eval()
    size = int(config.get("size", 224))
    device = next(model.parameters(), torch.empty(0)).device  # parameter-free baselines run on the CPU
    per_obj: dict[str, list[int]] = {}
    items = []
    advance = progress if callable(progress) else None
    skipped = 0
    for i in indices:
        if advance is not None:
            advance()
        sample = base[i]
        if not sample.grasps:  # nothing to match against: not counted (reported as "skipped")
            skipped += 1
            continue
        x, _, tf = eval_view(sample, size)
        (g_model, maps), = predict_top1(model, config, torch.as_tensor(x)[None].to(device))
        g = tf.to_original(g_model)
        ok = bool(grasp_matches(g, sample.grasps, mode=mode))
        per_obj.setdefault(sample.object_id, []).append(int(ok))
        items.append({"object": sample.object_id, "image": sample.image_id, "correct": ok,
                      "pred": [g.center[0], g.center[1], float(np.degrees(g.angle)), g.width, g.jaw, g.quality]})
        if overlay_dir is not None:
            from gflab.viz import draw_grasps

            overlay_dir.mkdir(parents=True, exist_ok=True)
            img = draw_grasps(sample.rgb, gt=sample.grasps, pred=[g], correct=ok)
            import cv2

            name = f"{sample.object_id}_{sample.image_id}".replace("/", "_")  # combined roots prefix "root/"
            cv2.imwrite(str(overlay_dir / f"{name}.png"), img[..., ::-1])
    model.train(was_training)
    correct = sum(item["correct"] for item in items)
    n = len(items)
    return {"accuracy": correct / n if n else float("nan"), "n": n, "correct": int(correct),
            "per_object": {k: float(np.mean(v)) for k, v in sorted(per_obj.items())}, "items": items,
            "skipped_no_ground_truth": skipped}


def _combine(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Pool the results of :func:`evaluate_model` on several subsets into one (image-wise accuracy)."""
    if len(results) == 1:
        return results[0]
    n = sum(r["n"] for r in results)
    c = sum(r["correct"] for r in results)
    per_obj: dict[str, float] = {}
    for r in results:
        per_obj.update(r["per_object"])
    return {"accuracy": c / n if n else float("nan"), "n": n, "correct": c, "per_object": dict(sorted(per_obj.items())),
            "items": [it for r in results for it in r["items"]],
            "skipped_no_ground_truth": sum(r["skipped_no_ground_truth"] for r in results)}


def split_config(config: dict[str, Any], dataset: str, root: Path | Sequence[Path], depth: str = "perfect",
                 split_kind: str | None = None, seed: int | None = None, split: str = "test") -> "DatasetConfig":
    """The :class:`gflab.data.DatasetConfig` an evaluation rebuilds its splits from.

    ``root``: one dataset root or several (read as one, as ``gflab train --root A --root B`` does). When they are the
    dataset the checkpoint was trained on (its config's ``dataset``: same kind and folders, in order), the split
    kind, seed and fractions are the checkpoint's, so the test split is the one training held out; a different
    ``split_kind`` or ``seed`` given by the user is an error (it would test on training images). For any other
    dataset the user's values (default: object-wise, seed 0) are used. Roots that overlap the training roots
    without being the same list (a part of them, or another order) cannot rebuild the held-out split: for
    ``split="test"`` that is an error, except object-wise on synthetic roots (their ``test/`` folders are never
    trained on).

    Raises:
        GflabError: a split option contradicts the checkpoint's training split, or the roots overlap the training
            roots without being them.
    """
    roots = [Path(root)] if isinstance(root, (str, Path)) else [Path(r) for r in root]
    if not roots:
        raise GflabError("give at least one dataset root")
    extra = tuple(str(r) for r in roots[1:])
    record = config.get("dataset") or {}
    trained = DatasetConfig.from_record(record) if record.get("kind") and record.get("root") else None
    trained_roots = list(trained.roots) if trained is not None else []

    def resolved(paths: Sequence[str | Path]) -> list[Path]:
        return [Path(p).expanduser().resolve() for p in paths]

    by_kind = trained is not None and trained.kind == dataset
    same = by_kind and resolved(trained_roots) == resolved(roots)
    overlap = by_kind and set(resolved(trained_roots)) & set(resolved(roots))
    if not same and overlap and split == "test":
        synth_objects = (dataset == "synth" and (split_kind or "object") == "object"
                         and all(synth_roots(r) is not None for r in roots))
        if not synth_objects:
            raise GflabError(f"{' + '.join(map(str, roots))}: the checkpoint was trained on "
                             f"{' + '.join(trained_roots)}; its held-out split is rebuilt only from the same --root(s) "
                             "in the same order (other roots would test on images it trained on)")
    if not same:
        return DatasetConfig(kind=dataset, root=str(roots[0]), depth=depth, split=split_kind or "object",
                             seed=0 if seed is None else int(seed), extra_roots=extra)
    for name, given, want in (("--split-kind", split_kind, trained.split), ("--seed", seed, int(trained.seed))):
        if given is not None and given != want:
            raise GflabError(f"{roots[0]}: the checkpoint was trained on this dataset with {name} {want}; evaluating "
                             f"with {given} would test on images it trained on (leave {name} out)")
    # the checkpoint's split (kind, seed, fractions) over the roots as given here, read with the depth asked for
    return replace(trained, root=str(roots[0]), extra_roots=extra, depth=depth, seed=int(trained.seed))


def load_evaluated(weights: Path | None, model_name: str | None = None) -> tuple[Any, dict[str, Any], str]:
    """The model to evaluate: a parameter-free baseline by name, else a checkpoint (default: the shipped weights).

    Returns (model, config, label for tables).
    """
    if model_name is not None:
        from gflab.grasp.baselines import load_baseline

        if weights is not None:
            raise GflabError("give either --weights (a checkpoint) or --model (a parameter-free baseline), not both")
        return (*load_baseline(model_name), model_name)
    from gflab.grasp.checkpoint import load_checkpoint

    wpath = Path(weights) if weights is not None else default_weights()
    model, config = load_checkpoint(wpath)
    return model, config, str(wpath)


def evaluate_cli(weights: Path | None, dataset: str, root: Path | Sequence[Path], split: str = "test",
                 split_kind: str | None = None,
                 json_out: Path | None = None, save_overlays: Path | None = None, depth: str = "perfect",
                 seed: int | None = None, model_name: str | None = None) -> dict[str, Any]:
    """`gflab eval`: load a checkpoint (default: shipped) or a baseline, pick the split, evaluate, print, save JSON.

    The split comes from :func:`gflab.data.make_dataset` with :func:`split_config`: on the training dataset the
    checkpoint's own split (kind, seed, fractions), elsewhere the given ``split_kind``/``seed``. ``split="test"`` is
    the held-out test split (for a synthetic root: ``test/`` object-wise, held-out scenes of ``train/`` image-wise),
    ``split="all"`` every image of the root(s).
    """
    from rich.console import Console
    from rich.table import Table

    if split not in ("test", "all"):
        raise GflabError(f"unknown split {split!r}; use test or all")
    started = time.perf_counter()
    model, config, label = load_evaluated(weights, model_name)
    splits = make_dataset(split_config(config, dataset, root, depth, split_kind, seed, split=split))
    subsets = splits.subsets(split)
    total = sum(len(s) for s in subsets)
    with eval_progress(total) as advance:
        res = _combine([evaluate_model(model, config, s.base, s.indices, overlay_dir=save_overlays,
                                       progress=advance) for s in subsets])
    con = Console()
    tab = Table(title=f"top-1 rectangle metric — {dataset} {split} ({Path(label).name})")
    tab.add_column("object")
    tab.add_column("accuracy", justify="right")
    for k, v in res["per_object"].items():
        tab.add_row(k, f"{100 * v:.1f} %")
    if len(res["per_object"]) <= 40:
        con.print(tab)
    lo, hi = wilson_interval(res["correct"], res["n"])
    con.print(f"accuracy {100 * res['accuracy']:.2f} %  ({res['correct']}/{res['n']}; 95 % Wilson "
              f"{100 * lo:.1f}–{100 * hi:.1f} %)  {label}")
    if json_out is not None:
        command = (f"gflab eval --dataset {dataset} " + " ".join(f"--root {r}" for r in splits.config.roots)
                   + f" --split {split} --split-kind {splits.config.split} --seed {splits.config.seed} --depth {depth}")
        payload = {"accuracy": res["accuracy"], "n": res["n"], "correct": res["correct"],
                   "wilson95": [lo, hi], "per_object": res["per_object"], "weights": label, "dataset": dataset,
                   "root": "+".join(splits.config.roots),
                   "split": split, "split_kind": splits.config.split, "seed": splits.config.seed,
                   "skipped_no_ground_truth": res["skipped_no_ground_truth"],
                   "items": [{"image": it["image"], "object": it["object"], "correct": bool(it["correct"])}
                             for it in res["items"]],
                   "command": command, "date": utc_now(), "machine": machine_info(),
                   "provenance": provenance(label if Path(str(label)).is_file() else None, None, started)}
        write_report(payload, json_out)
    return res
