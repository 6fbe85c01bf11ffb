"""Paired comparison of two runs of one benchmark: ``gflab bench compare A.json B.json [--gate FILE]``.

Two variants measured on the same items (``bench sim``: the same scene seeds; ``bench captures``: the same captures,
matched by the SHA-256 of their files, trial by trial with ``--trials``; ``gflab eval``: the same image ids) are
compared item by item, so the test sees only the items on which they disagree:

- both success rates with their 95 % Wilson score intervals;
- the discordant counts (``a_only``: A succeeded and B failed; ``b_only``: the reverse);
- the difference B − A with Newcombe's paired interval (his method 10: Wilson intervals of both rates combined with
  the correlation of the pairs, continuity-corrected as he gives it; Newcombe 1998, Stat. Med. 17:2635);
- McNemar's exact two-sided p (the discordant pairs under a fair coin).

A gate (``benchmarks/gates/*.json``, committed before the runs it judges) fixes the benchmark, its command, its item
set and the rule::

    {"benchmark": "bench sim", "command": "gflab bench sim --n 200 --objects test --seed 1000 --physics nominal",
     "items": "seeds of the trial set 1000 (see gflab.bench.sim.scene_seeds)",
     "rule": {"min_difference_items": 2, "max_p": 0.1}, "decides": "what is adopted when it passes"}

``min_difference_items``: b_only − a_only must reach it; ``max_p``: McNemar's p must not exceed it;
``max_discordant_items``: a_only + b_only must not exceed it (0: a change that claims no effect, e.g. a faster way to
the same answer, changes no item's outcome). Only the standard library is used (the binomial tail is summed exactly).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from gflab.errors import GflabError
from gflab.stats import mcnemar_exact_p, newcombe_paired_interval, wilson_interval

def paired_items(doc: dict[str, Any], where: str = "run") -> tuple[str, dict[str, bool]]:
    """(benchmark name, item id -> success) of a ``bench sim``, ``bench captures`` or ``gflab eval`` JSON document."""
    if isinstance(doc.get("scenes"), list):
        return "bench sim", {f"seed {s['seed']}": bool(s["success"]) for s in doc["scenes"]}
    if isinstance(doc.get("captures"), list):
        items: dict[str, bool] = {}
        for row in doc["captures"]:
            key = row.get("content_sha256")
            if not key:
                raise GflabError(f"{where}: capture row {row.get('name')!r} has no content_sha256 (made before "
                                 "2026-12-18: rerun gflab bench captures)")
            sim = row.get("sim") or {}
            trials = sim.get("trial_successes") or [bool(sim.get("success", False))]
            for i, ok in enumerate(trials):
                items[f"{key[:16]} trial {i}"] = bool(ok)
        return "bench captures", items
    if isinstance(doc.get("items"), list) and "accuracy" in doc:
        return "eval", {str(it["image"]): bool(it["correct"]) for it in doc["items"]}
    raise GflabError(f"{where}: not a bench sim, bench captures or gflab eval JSON document with per-item results")


SCENE_FIELDS = ("kind", "n_objects", "objects", "noise")
"""The fields of a ``bench sim`` document that, with the seed, make its scenes: two runs differing in one of them
are refused (the same seed then names another scene)."""

SCENE_DEFAULTS = {"kind": "standard"}
"""What a document made before the field existed means by it."""


def compare_runs(a: dict[str, Any], b: dict[str, Any], names: tuple[str, str] = ("A", "B")) -> dict[str, Any]:
    """The paired comparison of two runs (see the module docstring); refuses different benchmarks or item sets."""
    kind_a, ia = paired_items(a, names[0])
    kind_b, ib = paired_items(b, names[1])
    if kind_a != kind_b:
        raise GflabError(f"{names[0]} is a {kind_a} run, {names[1]} a {kind_b} run: compare runs of one benchmark")
    if kind_a == "bench sim":  # seeds name scenes only within one scene recipe
        for field in SCENE_FIELDS:
            va, vb = a.get(field, SCENE_DEFAULTS.get(field)), b.get(field, SCENE_DEFAULTS.get(field))
            if va != vb:
                raise GflabError(f"{names[0]} and {names[1]} made other scenes from the same seeds: {field} is "
                                 f"{va!r} and {vb!r}")
    if set(ia) != set(ib):
        only = sorted(set(ia) - set(ib)) or sorted(set(ib) - set(ia))
        side = names[0] if set(ia) - set(ib) else names[1]
        raise GflabError(f"the item sets differ ({len(ia)} and {len(ib)} items): {only[0]!r} is only in {side}")
    keys = sorted(ia)
    both = sum(ia[k] and ib[k] for k in keys)
    a_only = sum(ia[k] and not ib[k] for k in keys)
    b_only = sum(ib[k] and not ia[k] for k in keys)
    n = len(keys)
    ka, kb = both + a_only, both + b_only
    return {
        "benchmark": kind_a, "n": n, "runs": list(names),
        "a": {"successes": ka, "rate": ka / n if n else math.nan, "wilson95": list(wilson_interval(ka, n)),
              "command": a.get("command")},
        "b": {"successes": kb, "rate": kb / n if n else math.nan, "wilson95": list(wilson_interval(kb, n)),
              "command": b.get("command")},
        "both": both, "a_only": a_only, "b_only": b_only, "neither": n - both - a_only - b_only,
        "difference": (kb - ka) / n if n else math.nan, "difference_items": kb - ka,
        "difference_interval95": list(newcombe_paired_interval(both, a_only, b_only, n - both - a_only - b_only)),
        "interval_method": "Newcombe (1998) method 10, paired Wilson", "mcnemar_exact_p": mcnemar_exact_p(a_only,
                                                                                                          b_only),
        "discordant": {"a_only": [k for k in keys if ia[k] and not ib[k]],
                       "b_only": [k for k in keys if ib[k] and not ia[k]]},
    }


def same_command(a: str | None, b: str | None) -> bool:
    """Whether two recorded command lines name the same run: the same words before the first option, and the same
    options with the same values in any order (``--n 60 --seed 70`` is ``--seed 70 --n 60``). An option takes the
    next word as its value unless that word is an option too; a flag whose next word differs reads as another value,
    so a doubtful pair is refused, never accepted."""
    import shlex

    def canonical(cmd: str) -> tuple[tuple[str, ...], tuple[tuple[str, str | None], ...]]:
        words = shlex.split(cmd)
        k = next((i for i, w in enumerate(words) if w.startswith("--")), len(words))
        head, options, i = tuple(words[:k]), [], k
        while i < len(words):
            value = words[i + 1] if i + 1 < len(words) and not words[i + 1].startswith("--") else None
            options.append((words[i], value))
            i += 1 if value is None else 2
        return head, tuple(sorted(options, key=lambda kv: (kv[0], kv[1] or "")))

    if a is None or b is None:
        return a == b
    try:
        return canonical(a) == canonical(b)
    except ValueError:  # unbalanced quotes: only the same string is the same command
        return a == b


def check_gate(result: dict[str, Any], gate: dict[str, Any], a: dict[str, Any], b: dict[str, Any],
               where: str = "gate") -> tuple[bool, list[str]]:
    """(passed, reasons) of a paired ``result`` against a gate; refuses runs of another benchmark or command."""
    for key in ("benchmark", "command", "rule"):
        if key not in gate:
            raise GflabError(f"{where}: the gate has no {key!r}")
    if gate["benchmark"] != result["benchmark"]:
        raise GflabError(f"{where}: the gate is for {gate['benchmark']}, these are {result['benchmark']} runs")
    for name, doc in zip(result["runs"], (a, b)):
        if not same_command(doc.get("command"), gate["command"]):
            raise GflabError(f"{where}: {name} was made with {doc.get('command')!r}, the gate asks for "
                             f"{gate['command']!r}")
    rule, reasons = gate["rule"], []
    if "min_difference_items" in rule and result["difference_items"] < rule["min_difference_items"]:
        reasons.append(f"difference {result['difference_items']:+d} items < {rule['min_difference_items']:+d}")
    if "max_p" in rule and result["mcnemar_exact_p"] > rule["max_p"]:
        reasons.append(f"McNemar p {result['mcnemar_exact_p']:.3g} > {rule['max_p']}")
    discordant = result["a_only"] + result["b_only"]
    if "max_discordant_items" in rule and discordant > rule["max_discordant_items"]:
        reasons.append(f"{discordant} items changed outcome > {rule['max_discordant_items']}")
    return not reasons, reasons


def _read(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise GflabError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise GflabError(f"{path}: not a readable JSON file ({e})") from None
    if not isinstance(doc, dict):
        raise GflabError(f"{path}: holds {type(doc).__name__}, not a benchmark document")
    return doc


def pct(rate: float) -> str:
    """A rate as a percentage with one decimal."""
    return f"{100 * rate:.1f} %"


def run_compare_cli(a_path: Path, b_path: Path, json_out: Path | None = None, gate_path: Path | None = None) -> bool:
    """`gflab bench compare`: print the comparison, write it, check the gate; returns whether the gate passed (True
    without a gate)."""
    from gflab.report import report_console, write_report

    a, b = _read(a_path), _read(b_path)
    gate = _read(gate_path) if gate_path is not None else None
    res = compare_runs(a, b, (str(a_path), str(b_path)))
    con = report_console()
    for side, path in (("a", a_path), ("b", b_path)):
        r = res[side]
        lo, hi = r["wilson95"]
        con.print(f"{side.upper()} {path}: {r['successes']}/{res['n']} = {pct(r['rate'])} "
                  f"(95 % Wilson {pct(lo)}–{pct(hi)})")
    lo, hi = res["difference_interval95"]
    con.print(f"paired over {res['n']} {res['benchmark']} items: both {res['both']}, only A {res['a_only']}, only B "
              f"{res['b_only']}, neither {res['neither']}")
    con.print(f"B − A = {res['difference_items']:+d} items = {100 * res['difference']:+.1f} points (95 % "
              f"{100 * lo:+.1f} to {100 * hi:+.1f}, {res['interval_method']}); McNemar exact p = "
              f"{res['mcnemar_exact_p']:.3g}")
    passed = True
    if gate is not None:
        passed, reasons = check_gate(res, gate, a, b, str(gate_path))
        res["gate"] = {"file": str(gate_path), "rule": gate["rule"], "passed": passed, "reasons": reasons}
        con.print(f"gate {gate_path}: " + ("[green]passed[/]" if passed else "[red]failed[/]: " + "; ".join(reasons)))
    if json_out is not None:
        con.print(f"wrote {write_report(res, json_out)}")
    return passed
