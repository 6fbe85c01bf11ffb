#!/usr/bin/env python
"""Print docs/RESULTS.md table rows (markdown) from the JSON files gflab writes, each rate with its 95 % Wilson
interval, so published figures are copied from a run instead of typed by hand.

    .venv/bin/python scripts/results_tables.py runs/eval/*/eval_workspace.json bench_sim.json bench_captures.json

Each file is recognised by its content: ``gflab eval --json`` (``correct`` of ``n`` images), ``gflab bench sim
--json`` (``success`` of ``n`` scenes, failure classes) or ``gflab bench captures --json`` (captures lifted, and
perturbed trials when run with ``--trials``). One row per file, then the file's provenance (date and command) when
it records them. A file of another kind is a one-line error naming it (exit 1).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n (fractions in [0, 1]); (nan, nan) when n is 0."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


def rate(k: int, n: int) -> str:
    """``k/n = P % [lo, hi]`` with the Wilson interval, one decimal (``100 %`` written without one)."""
    lo, hi = wilson(k, n)

    def pct(x: float) -> str:
        return "100" if round(100 * x, 1) == 100 else f"{100 * x:.1f}"

    return f"{k}/{n} = {pct(k / n)} % [{pct(lo)}, {pct(hi)}]" if n else f"{k}/{n}"


def row(doc: dict[str, Any]) -> list[str]:
    """Markdown row cells for one gflab JSON document; ValueError when it is none of the known kinds."""
    if "captures" in doc:
        # a capture without an object ("no object to grasp", the right answer) is left out of the rate
        with_objects = [c for c in doc["captures"] if "no object to grasp" not in (c.get("error") or "")]
        cells = ["bench captures", doc.get("weights") or "", doc.get("physics") or "",
                 (f"lifted {rate(int(doc['lifted']), len(with_objects))} of the captures with objects "
                  f"({doc['n']} captures)")]
        trials = [c["sim"] for c in with_objects if c.get("sim") and "trials" in c["sim"]]
        if trials:
            cells.append("perturbed trials " + rate(sum(int(s["successes"]) for s in trials),
                                                    sum(int(s["trials"]) for s in trials)))
        return cells
    if "scenes" in doc and "classes" in doc:
        fails = ", ".join(f"{c} {k}" for c, k in doc["classes"].items() if c != "success" and k)
        return ["bench sim", doc.get("weights") or doc.get("predictor") or "", doc.get("physics") or "",
                rate(int(doc["success"]), int(doc["n"])), fails or "no failures"]
    if {"correct", "n", "accuracy"} <= doc.keys():
        return ["eval", str(doc.get("weights") or ""), f"{doc.get('dataset', '')} {doc.get('root', '')}".strip(),
                rate(int(doc["correct"]), int(doc["n"]))]
    raise ValueError("not a gflab eval, bench sim or bench captures JSON")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", type=Path, nargs="+", help="JSON files written with --json")
    a = ap.parse_args()
    for path in a.files:
        try:
            doc = json.loads(path.read_text())
            cells = row(doc)
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"{path}: {e}", file=sys.stderr)
            return 1
        print("| " + " | ".join(cells) + " |")
        if doc.get("date") or doc.get("command"):
            print(f"<!-- {path.name}: {doc.get('date', '')} `{doc.get('command', '')}` -->")
    return 0


if __name__ == "__main__":
    sys.exit(main())
