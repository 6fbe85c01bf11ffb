#!/usr/bin/env python
"""Print MODEL_CARD.md's comparison table (markdown) from the JSON files of scripts/evaluate_all.sh.

    .venv/bin/python scripts/model_card_table.py --evals runs/eval [--bench runs/eval/bench_models.json]

One row per sub-folder of ``--evals`` (a contender: a checkpoint or a parameter-free baseline), the floors first.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

COLUMNS = (("eval_workspace.json", "workspace test (unseen objects, stereo depth)"),
           ("eval_topdown.json", "top-down test (unseen objects)"),
           ("eval_jacquard_perfect.json", "Jacquard samples, perfect depth"),
           ("eval_jacquard_stereo.json", "Jacquard samples, stereo depth"))
FLOORS = ("center_guess", "geometric")


def _acc(p: Path) -> str:
    if not p.exists():
        return "—"
    d = json.loads(p.read_text())
    return f"{100 * d['accuracy']:.1f} % ({d['correct']}/{d['n']})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--evals", type=Path, default=Path("runs/eval"))
    a = ap.parse_args()
    rows = sorted((p for p in a.evals.iterdir() if p.is_dir()),
                  key=lambda p: (FLOORS.index(p.name) if p.name in FLOORS else len(FLOORS), p.name))
    print("| contender | " + " | ".join(c for _, c in COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    for r in rows:
        name = r.name + (" (floor)" if r.name in FLOORS else "")
        print(f"| {name} | " + " | ".join(_acc(r / f) for f, _ in COLUMNS) + " |")


if __name__ == "__main__":
    main()
