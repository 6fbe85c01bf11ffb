"""Evaluation with the rectangle metric: `gflab eval`.

Top-1 protocol: the whole image is resized deterministically to the model size (never a crop placed using the
ground truth), the best decoded grasp (threshold 0: there is always one) is mapped back to the ORIGINAL image's
pixels and matched against every ground-truth rectangle there (angle ≤ 30° mod 180°, IoU > 0.25). Reported
image-wise over the chosen split, plus per object folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from gflab.errors import GflabError


def predict_top1(model, config: dict[str, Any], x) -> "list":
    """Decode the top-1 grasp of a batch of model inputs (B×4×S×S tensor); returns one Grasp2D per image."""
    import torch

    from gflab.grasp.maps import decode_maps

    with torch.inference_mode():
        out = model(x)
    res = []
    for b in range(x.shape[0]):
        m = {k: out[k][b, 0].float().cpu().numpy() for k in ("quality", "cos", "sin", "width")}
        g = decode_maps(m["quality"], m["cos"], m["sin"], m["width"], width_norm=float(config["width_norm"]),
                        top_k=1, threshold=0.0)
        res.append((g[0], m))
    return res


def evaluate_model(model, config: dict[str, Any], base, indices: list[int], progress: bool = True,
                   overlay_dir: Path | None = None, mode: str = "polygon") -> dict[str, Any]:
    """Top-1 accuracy of ``model`` on ``base[indices]``; returns {"accuracy", "n", "correct", "per_object", "items"}."""
    import torch

    from gflab.data.dataset import eval_view
    from gflab.grasp.metric import grasp_matches

    was_training = model.training
    model.eval()
    size = int(config.get("size", 224))
    device = next(model.parameters()).device
    per_obj: dict[str, list[int]] = {}
    items = []
    it = indices
    if progress:
        from rich.progress import track

        it = track(indices, description="evaluating", disable=not os.isatty(1))
    skipped = 0
    for i in it:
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

            cv2.imwrite(str(overlay_dir / f"{sample.object_id}_{sample.image_id}.png"), img[..., ::-1])
    model.train(was_training)
    correct = sum(it["correct"] for it in items)
    n = len(items)
    return {"accuracy": correct / n if n else float("nan"), "n": n, "correct": int(correct),
            "per_object": {k: float(np.mean(v)) for k, v in sorted(per_obj.items())}, "items": items,
            "skipped_no_ground_truth": skipped}


def evaluate_cli(weights: Path | None, dataset: str, root: Path, split: str = "test", split_kind: str = "object",
                 json_out: Path | None = None, save_overlays: Path | None = None, depth: str = "perfect",
                 seed: int = 0) -> dict[str, Any]:
    """`gflab eval`: load a checkpoint (default: shipped), pick the split, evaluate, print and optionally save JSON."""
    from rich.console import Console
    from rich.table import Table

    from gflab.grasp.checkpoint import load_checkpoint
    from gflab.train import open_dataset, split_indices, synth_imagewise_test, synth_roots
    from gflab.weights import default_weights

    wpath = Path(weights) if weights is not None else default_weights()
    model, config = load_checkpoint(wpath)
    if split not in ("test", "all"):
        raise GflabError(f"unknown split {split!r}; use test or all")
    roots = synth_roots(root) if dataset == "synth" else None
    if roots is not None:
        # object-wise: the test/ root (unseen objects); image-wise: held-out scenes of the train/ root
        if split == "test" and split_kind == "object":
            base = open_dataset(dataset, roots[1], depth)
            indices = list(range(len(base)))
        elif split == "test" and split_kind == "image":
            base = open_dataset(dataset, roots[0], depth)
            indices = synth_imagewise_test(base, 0.1, seed)
        else:
            base = open_dataset(dataset, roots[1], depth)
            indices = list(range(len(base)))
            tr = open_dataset(dataset, roots[0], depth)
            res_tr = evaluate_model(model, config, tr, list(range(len(tr))), overlay_dir=save_overlays)
    else:
        base = open_dataset(dataset, root, depth)
        _, indices = split_indices(base, "all" if split == "all" else split_kind, 0.1, seed)
    res = evaluate_model(model, config, base, indices, overlay_dir=save_overlays)
    if roots is not None and split == "all":
        n = res["n"] + res_tr["n"]
        c = res["correct"] + res_tr["correct"]
        res = {"accuracy": c / n if n else float("nan"), "n": n, "correct": c,
               "per_object": {**res_tr["per_object"], **res["per_object"]}, "items": res_tr["items"] + res["items"],
               "skipped_no_ground_truth": res["skipped_no_ground_truth"] + res_tr["skipped_no_ground_truth"]}
    con = Console()
    tab = Table(title=f"top-1 rectangle metric — {dataset} {split} ({wpath.name})")
    tab.add_column("object")
    tab.add_column("accuracy", justify="right")
    for k, v in res["per_object"].items():
        tab.add_row(k, f"{100 * v:.1f} %")
    if len(res["per_object"]) <= 40:
        con.print(tab)
    con.print(f"accuracy {100 * res['accuracy']:.2f} %  ({res['correct']}/{res['n']})  weights {wpath}")
    if json_out is not None:
        payload = {"accuracy": res["accuracy"], "n": res["n"], "correct": res["correct"],
                   "per_object": res["per_object"], "weights": str(wpath), "dataset": dataset, "root": str(root),
                   "split": split, "split_kind": split_kind,
                   "skipped_no_ground_truth": res["skipped_no_ground_truth"]}
        tmp = Path(str(json_out) + ".tmp")
        tmp.write_text(json.dumps(payload, indent=2))
        os.replace(tmp, json_out)
    return res
