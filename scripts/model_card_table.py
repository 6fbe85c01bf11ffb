#!/usr/bin/env python
"""Print MODEL_CARD.md's comparison table (markdown) from the evaluation and benchmark JSON files.

    .venv/bin/python scripts/model_card_table.py --runs runs/ship --bench runs/ship/bench_models.json
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

NAMES = {"graspformer_s": "GraspFormer-S", "ggcnn": "GG-CNN", "grconvnet": "GR-ConvNet", "graspformer": "GraspFormer"}


def _acc(p: Path) -> str:
    if not p.exists():
        return "—"
    d = json.loads(p.read_text())
    return f"{100 * d['accuracy']:.1f} % ({d['correct']}/{d['n']})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=Path, default=Path("runs/ship"))
    ap.add_argument("--bench", type=Path, default=Path("runs/ship/bench_models.json"))
    ap.add_argument("--models", default="graspformer_s,ggcnn,grconvnet")
    a = ap.parse_args()
    bench = json.loads(a.bench.read_text())["models"] if a.bench.exists() else {}
    print("| model | synthetic object-wise test | synthetic image-wise test | Jacquard samples (13, never trained on) "
          "| params | GFLOPs (224²) | CPU latency (ms, batch 1) | epochs / images seen | best val acc |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in a.models.split(","):
        r = a.runs / m
        rows = list(csv.DictReader((r / "metrics.csv").open())) if (r / "metrics.csv").exists() else []
        bs = json.loads((r / "config.json").read_text())["train"]["batch_size"] if (r / "config.json").exists() else 0
        seen = sum(int(x["batches"]) for x in rows) * bs
        best = max((float(x["val_acc"]) for x in rows), default=float("nan"))
        b = bench.get(m, {})
        print(f"| {NAMES.get(m, m)} | {_acc(r / 'eval_synth_object.json')} | {_acc(r / 'eval_synth_image.json')} | "
              f"{_acc(r / 'eval_jacquard_samples.json')} | {b.get('params', '—'):,} | {b.get('gflops', float('nan')):.2f} | "
              f"{b.get('latency_ms', float('nan')):.1f} | {len(rows)} / {seen:,} | {100 * best:.1f} % |")


if __name__ == "__main__":
    main()
