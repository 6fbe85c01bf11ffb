"""The planning benchmark runs, prints and writes its figures (on a reduced grid)."""

import json

from gflab.bench import plan as bench


def test_plan_bench_small_grid(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "grasp_grid", lambda: [(0.22, 0.0, 0.0), (0.36, 0.5, 1.0), (0.60, 0.0, 0.0)])
    out = tmp_path / "plan.json"
    res = bench.run_plan_bench(out)
    data = json.loads(out.read_text())
    assert data["n"] == res["n"] == 3
    assert data["success"] == 2 and data["failures"] == {"reach": 1}
    assert data["median_ms"] > 0 and data["max_vel_ratio"] <= 1.0 and data["max_acc_ratio"] <= 1.02
    assert set(data["per_radius"]) == {"0.22", "0.36", "0.60"}
