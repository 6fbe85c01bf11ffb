"""Model benchmark: JSON structure, FLOP counting against known answers, attention scaling fields."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from gflab.bench.models import count_flops, peak_memory_mb, run_model_bench


def test_count_flops_known_answer() -> None:
    conv = torch.nn.Conv2d(4, 8, 3, padding=1, bias=False)
    x = torch.randn(1, 4, 16, 16)
    assert count_flops(lambda: conv(x)) == 2 * 16 * 16 * 8 * 4 * 9  # FLOPs = 2 × MACs
    a, b = torch.randn(5, 7), torch.randn(7, 3)
    assert count_flops(lambda: a @ b) == 2 * 5 * 7 * 3


def test_peak_memory_sees_torch_allocations() -> None:
    mb = peak_memory_mb(lambda: torch.ones(1000, 1000) + 1)  # two 4 MB tensors alive at once
    assert 7.9 < mb < 12.0


def test_run_model_bench_small(tmp_path: Path) -> None:
    out = tmp_path / "bench" / "models.json"
    result = run_model_bench(out, models=["ggcnn_test", "graspformer_test"],
                             attention_inputs=[("64x64", 64, 64), ("128x96", 96, 128)], repeats=2,
                             print_table=True)
    on_disk = json.loads(out.read_text())
    assert on_disk["models"].keys() == {"ggcnn_test", "graspformer_test"}
    for r in on_disk["models"].values():
        assert isinstance(r["params"], int) and r["params"] > 0
        assert r["gflops"] > 0 and r["latency_ms"] > 0
        assert r["batch"] == 8 and r["throughput_img_s"] > 0
    assert on_disk["models"]["ggcnn_test"]["params"] == sum(
        p.numel() for p in __import__("gflab.grasp.registry", fromlist=["x"]).create_model("ggcnn_test").parameters())
    rows = on_disk["attention_scaling"]
    assert [r["pixels"] for r in rows] == [16 * 16, 24 * 32]
    for r in rows:
        assert r["higsa_ms"] > 0 and r["msa_ms"] > 0 and r["higsa_peak_mb"] > 0 and r["msa_peak_mb"] > 0
    # MSA FLOPs grow with L², HIGSA's with L
    ratio_l = rows[1]["pixels"] / rows[0]["pixels"]
    assert abs(rows[1]["higsa_gflops"] / rows[0]["higsa_gflops"] - ratio_l) < 0.35 * ratio_l
    assert rows[1]["msa_gflops"] / rows[0]["msa_gflops"] > 0.8 * ratio_l ** 2
    assert "threads" in on_disk["machine"]
    assert result["models"] == on_disk["models"]


def test_msa_skipped_over_memory_limit() -> None:
    from gflab.bench.models import bench_attention

    rows = bench_attention([("640x480", 480, 640)], msa_limit_gb=0.5, repeats=1)
    assert rows[0]["msa_ms"] is None and rows[0]["msa_peak_mb"] is None
    assert rows[0]["higsa_ms"] > 0
    assert "skipped" in rows[0]["msa_note"]
