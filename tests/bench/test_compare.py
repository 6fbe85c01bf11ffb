"""Paired comparisons of benchmark runs (gflab.bench.compare, gflab.stats): the statistics against scipy and a textbook case, the
pairing of bench sim, bench captures and eval documents, the refusals, and the gate through the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import binomtest

from gflab.bench.compare import check_gate, compare_runs, paired_items
from gflab.stats import mcnemar_exact_p, newcombe_paired_interval, wilson_interval
from gflab.errors import GflabError

GFLAB = [sys.executable, "-m", "gflab"]


def sim_doc(outcomes: dict[int, bool], command: str = "gflab bench sim --n 4 --objects test --seed 1000") -> dict:
    return {"n": len(outcomes), "success": sum(outcomes.values()), "command": command,
            "scenes": [{"seed": s, "success": ok} for s, ok in outcomes.items()]}


def test_wilson_interval_matches_scipy():
    for n in (1, 5, 13, 50, 200):
        for k in range(n + 1):
            ci = binomtest(k, n).proportion_ci(0.95, method="wilson")
            assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_mcnemar_exact_p_matches_scipy():
    for a_only in range(0, 12):
        for b_only in range(0, 12):
            if a_only + b_only:
                assert mcnemar_exact_p(a_only, b_only) == pytest.approx(
                    binomtest(a_only, a_only + b_only, 0.5).pvalue, rel=1e-12)
    assert mcnemar_exact_p(0, 0) == 1.0


def test_newcombe_interval_known_cases():
    # Agresti's presidential-approval table (794 both, 150 only first, 86 only second, 570 neither; n = 1600): at
    # this size the interval agrees with the Wald interval of the paired difference, -0.04 +- 0.0177
    lo, hi = newcombe_paired_interval(794, 150, 86, 570)
    n, d = 1600, (86 - 150) / 1600
    se = np.sqrt((150 + 86) / n - d * d) / np.sqrt(n)
    assert (lo, hi) == pytest.approx((d - 1.96 * se, d + 1.96 * se), abs=0.002)
    # identical runs: symmetric about 0; a clear gain: the interval excludes 0 and holds the estimate
    lo, hi = newcombe_paired_interval(19, 0, 0, 1)
    assert lo == pytest.approx(-hi) and lo < 0 < hi
    lo, hi = newcombe_paired_interval(100, 2, 30, 68)
    assert 0 < lo < (30 - 2) / 200 < hi


def test_newcombe_interval_agrees_with_a_bootstrap():
    rng = np.random.default_rng(0)
    pairs = np.array([(1, 1)] * 60 + [(1, 0)] * 8 + [(0, 1)] * 17 + [(0, 0)] * 115)
    diffs = []
    for _ in range(4000):
        s = pairs[rng.integers(0, len(pairs), len(pairs))]
        diffs.append(s[:, 1].mean() - s[:, 0].mean())
    boot = np.percentile(diffs, [2.5, 97.5])
    assert newcombe_paired_interval(60, 8, 17, 115) == pytest.approx(tuple(boot), abs=0.012)


def test_compare_pairs_bench_sim_runs_by_seed():
    a = sim_doc({1: True, 2: True, 3: False, 4: False})
    b = sim_doc({4: True, 3: False, 2: True, 1: False})  # another order, the same seeds
    r = compare_runs(a, b)
    assert (r["n"], r["both"], r["a_only"], r["b_only"], r["neither"]) == (4, 1, 1, 1, 1)
    assert r["difference_items"] == 0 and r["a"]["successes"] == r["b"]["successes"] == 2
    assert r["discordant"] == {"a_only": ["seed 1"], "b_only": ["seed 4"]}
    with pytest.raises(GflabError, match="'seed 4' is only in A"):
        compare_runs(a, sim_doc({1: True, 2: True, 3: False, 5: False}))


def test_compare_refuses_bench_sim_runs_of_other_scenes_from_the_same_seeds():
    """The same seeds with another scene kind, object count, object set or noise are other scenes: refused, naming
    the field; a document from before the kind field is a standard run."""
    a = {**sim_doc({1: True, 2: False}), "kind": "standard", "n_objects": 3, "objects": "test-dev", "noise": True}
    for field, value in (("kind", "dense"), ("n_objects", 5), ("objects", "test-report"), ("noise", False)):
        with pytest.raises(GflabError, match=f"{field} is"):
            compare_runs(a, {**a, field: value})
    old = {k: v for k, v in a.items() if k != "kind"}
    assert compare_runs(old, {**a, "kind": "standard"})["n"] == 2


def test_compare_pairs_captures_by_content_and_trials():
    def doc(rows):
        return {"captures": [{"name": f"c{i}", "content_sha256": h * 64, "sim": sim} for i, (h, sim) in
                             enumerate(rows)], "command": "gflab bench captures"}

    a = doc([("a", {"success": True, "trial_successes": [True, True, False]}), ("b", None)])
    b = doc([("b", {"success": True, "trial_successes": [True]}), ("a", {"success": True, "trial_successes": [True]})])
    kind, items = paired_items(a)
    assert kind == "bench captures" and len(items) == 4  # 3 trials of one capture, 1 row without a replay
    with pytest.raises(GflabError, match="item sets differ"):  # B replayed capture a once, A three times
        compare_runs(a, b)
    b["captures"][1]["sim"]["trial_successes"] = [True, True, True]
    r = compare_runs(a, b)  # paired by content, whatever the order of the rows
    assert (r["both"], r["a_only"], r["b_only"], r["neither"]) == (2, 0, 2, 0)  # b now lifts, and a's third trial
    with pytest.raises(GflabError, match="content_sha256"):
        paired_items({"captures": [{"name": "old"}]}, "old.json")


def test_compare_refuses_mixed_benchmarks_and_unknown_documents():
    evald = {"accuracy": 0.5, "items": [{"image": "i1", "correct": True}, {"image": "i2", "correct": False}]}
    assert paired_items(evald) == ("eval", {"i1": True, "i2": False})
    with pytest.raises(GflabError, match="one benchmark"):
        compare_runs(sim_doc({1: True}), evald)
    with pytest.raises(GflabError, match="not a bench sim"):
        paired_items({"n": 3}, "x.json")


def test_gate_rules_and_refusals():
    a = sim_doc({s: s < 10 for s in range(40)})
    b = sim_doc({s: s < 14 for s in range(40)})
    r = compare_runs(a, b)
    gate = {"benchmark": "bench sim", "command": a["command"], "rule": {"min_difference_items": 2, "max_p": 0.2}}
    assert check_gate(r, gate, a, b) == (True, [])
    passed, why = check_gate(r, dict(gate, rule={"min_difference_items": 2, "max_p": 0.1}), a, b)
    assert not passed and "McNemar p 0.125" in why[0]  # 4 discordant pairs all one way: p = 2 / 16
    passed, why = check_gate(r, dict(gate, rule={"max_discordant_items": 3}), a, b)  # a no-effect change: 4 changed
    assert not passed and why == ["4 items changed outcome > 3"]
    assert check_gate(compare_runs(a, a), dict(gate, rule={"max_discordant_items": 0}), a, a) == (True, [])
    with pytest.raises(GflabError, match="the gate asks for"):
        check_gate(r, dict(gate, command="gflab bench sim --n 200 --seed 1000"), a, b)
    with pytest.raises(GflabError, match="gate is for bench captures"):
        check_gate(r, dict(gate, benchmark="bench captures"), a, b)


def test_a_gate_names_its_command_with_the_options_in_any_order():
    from gflab.bench.compare import same_command

    ran = "gflab bench sim --n 60 --objects test-dev --seed 60 --kind dense --physics nominal"
    assert same_command(ran, "gflab bench sim --kind dense --n 60 --objects test-dev --seed 60 --physics nominal")
    assert not same_command(ran, "gflab bench sim --kind dense --n 60 --objects test-dev --seed 61 --physics nominal")
    assert not same_command(ran, ran + " --verify 3")  # verified runs are other runs
    assert not same_command(ran, ran.replace("bench sim", "bench captures"))
    flags = "gflab bench sim --n 40 --seed 0 --no-analytic"
    assert same_command(flags, "gflab bench sim --no-analytic --n 40 --seed 0")
    assert not same_command(flags, "gflab bench sim --n 40 --seed 0")
    a = sim_doc({s: s < 10 for s in range(40)})
    b = sim_doc({s: s < 14 for s in range(40)})
    words = a["command"].split()
    k = next(i for i, w in enumerate(words) if w.startswith("--"))
    pairs = [words[i:i + 2] for i in range(k, len(words), 2)]
    reordered = " ".join(words[:k] + [w for pair in reversed(pairs) for w in pair])
    gate = {"benchmark": "bench sim", "command": reordered, "rule": {"min_difference_items": 2}}
    assert check_gate(compare_runs(a, b), gate, a, b) == (True, [])


def test_bench_compare_command_line(tmp_path):
    a = sim_doc({s: s < 10 for s in range(40)})
    b = sim_doc({s: s < 14 for s in range(40)})
    pa, pb, gate, out = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "gate.json", tmp_path / "cmp.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    gate.write_text(json.dumps({"benchmark": "bench sim", "command": a["command"],
                                "rule": {"min_difference_items": 2, "max_p": 0.2}}))
    r = subprocess.run([*GFLAB, "bench", "compare", str(pa), str(pb), "--gate", str(gate), "--json", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "10/40 = 25.0 %" in r.stdout and "14/40 = 35.0 %" in r.stdout and "McNemar exact p = 0.125" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["gate"]["passed"] and doc["b_only"] == 4 and doc["schema"] == 3
    gate.write_text(json.dumps({"benchmark": "bench sim", "command": a["command"], "rule": {"max_p": 0.05}}))
    r = subprocess.run([*GFLAB, "bench", "compare", str(pa), str(pb), "--gate", str(gate)], capture_output=True,
                       text=True)
    assert r.returncode == 1 and "gate" in r.stderr and "Traceback" not in r.stderr
    pb.write_text(json.dumps(sim_doc({s: True for s in range(1, 41)})))
    r = subprocess.run([*GFLAB, "bench", "compare", str(pa), str(pb)], capture_output=True, text=True)
    assert r.returncode == 1 and "'seed 0' is only in" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_provenance_names_the_commit_of_the_checkout(tmp_path):
    """``provenance.commit`` is the checkout's HEAD (gflab/report.py lives one folder below the checkout's root), with
    ``+dirty`` exactly when a tracked file differs; outside a git checkout it is None."""
    import shutil
    import subprocess

    from gflab.report import git_commit
    from tests.conftest import REPO

    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, check=True).stdout.strip()
    assert git_commit() == head + ("+dirty" if dirty else "")
    assert git_commit(tmp_path) is None


def test_every_committed_gate_is_well_formed():
    """Each gate under benchmarks/gates names a benchmark compare knows, a command of that benchmark, a rule of the
    known keys, and what it decides; its command's --seed is a development seed (gates choose, reporting seeds never
    do)."""
    import json
    import re

    from tests.conftest import REPO

    gates = sorted((REPO / "benchmarks" / "gates").glob("*.json"))
    assert len(gates) >= 5
    for path in gates:
        gate = json.loads(path.read_text())
        assert set(gate) >= {"benchmark", "command", "items", "rule", "decides"}, path.name
        assert gate["benchmark"] in ("bench sim", "bench captures", "eval"), path.name
        assert gate["command"].startswith(f"gflab {gate['benchmark']} "), path.name
        assert gate["rule"] and set(gate["rule"]) <= {"min_difference_items", "max_p", "max_discordant_items"}, \
            path.name
        seed = re.search(r"--seed (\d+)", gate["command"])
        assert seed is None or int(seed.group(1)) < 1000, f"{path.name}: a reporting seed in a gate"
