"""Model benchmark: parameters, GFLOPs and CPU latency of every registered model, and HIGSA vs MSA scaling.

``gflab bench models [--json out.json]`` calls :func:`run_model_bench`. What is measured:

- ``params``: number of parameters (all tensors of ``model.parameters()``).
- ``gflops``: FLOPs / 1e9 of one forward pass at 1×C×224×224, counted by ``torch.utils.flop_counter.FlopCounterMode``
  — these are FLOPs, not MACs (one multiply-add = 2 FLOPs) of convolutions (transposed included), matrix products
  and fused attention; element-wise ops, norms and softmax are not counted.
- ``latency_ms``: median wall time of a batch-1 224×224 forward pass on the CPU, eval mode,
  ``torch.inference_mode()``, after warm-up, with the process's current ``torch.get_num_threads()`` threads.
- ``attention_scaling``: one HIGSA module (C = 32, 1 head, as in GraspFormer's stage 1) against standard softmax
  MSA of the same width (the L×L matrix materialised, ``softmax(QKᵀ/√d)V``) on the stage-1 token grids (1/4 scale)
  of 224×224, 448×448 and 640×480 inputs (56×56, 112×112, 120×160 tokens). Peak memory is measured with
  ``torch.profiler`` (``profile_memory=True``): the running sum of the CPU allocator's allocation/free events
  during one forward pass, so it counts the tensors the operator creates (not the inputs, not Python or library
  pages; ``tracemalloc`` cannot see torch's allocations and RSS deltas are blurred by the allocator's caching).
  MSA is skipped (``null``) when its two L×L float32 buffers would exceed ``msa_limit_gb`` (default 8 GB).
  ``msa_sdpa_ms`` additionally times ``F.scaled_dot_product_attention`` (a fused kernel that never stores the
  whole matrix) — the same maths, so the quadratic time remains but the memory does not.

The whole run takes about a minute on two cores.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import torch
from torch import nn

from gflab.report import machine_info, write_report
from gflab.grasp.attention import HIGSA, MSA
from gflab.grasp.registry import create_model, list_models

#: (label, input H, input W); the token grid is (H/4, W/4).
ATTENTION_INPUTS: tuple[tuple[str, int, int], ...] = (("224x224", 224, 224), ("448x448", 448, 448),
                                                      ("640x480", 480, 640))


def count_params(model: nn.Module) -> int:
    """Number of parameters of ``model``."""
    return sum(p.numel() for p in model.parameters())


def count_flops(fn: Callable[[], Any]) -> int:
    """FLOPs (2 per multiply-add) of the matmul/conv/attention ops run by ``fn()``, by FlopCounterMode."""
    from torch.utils.flop_counter import FlopCounterMode

    with torch.inference_mode():
        with FlopCounterMode(display=False) as counter:
            fn()
    return int(counter.get_total_flops())


def median_ms(fn: Callable[[], Any], repeats: int, warmup: int = 2) -> float:
    """Median wall time of ``fn()`` in milliseconds under ``torch.inference_mode()``, after ``warmup`` calls."""
    times = []
    with torch.inference_mode():
        for _ in range(warmup):
            fn()
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) * 1e3)
    return float(statistics.median(times))


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Redirect the process's file descriptor 2 to /dev/null (C++ log lines); Python exceptions still propagate."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def peak_memory_mb(fn: Callable[[], Any]) -> float:
    """Peak CPU-allocator memory (MB, 1e6 bytes) allocated during one ``fn()`` call (torch.profiler events)."""
    from torch.profiler import ProfilerActivity, profile

    with torch.inference_mode(), _quiet_stderr():  # kineto prints profiler_start/stop lines on fd 2
        with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
            fn()
    events = sorted((e.start_ns(), e.nbytes()) for e in prof.profiler.kineto_results.events()
                    if e.name() == "[memory]")
    current = peak = 0
    for _, nbytes in events:
        current += nbytes
        peak = max(peak, current)
    return peak / 1e6


def cuda_median_ms(fn: Callable[[], Any], repeats: int = 50, warmup: int = 10) -> float:
    """Median GPU time of ``fn()`` in ms measured with CUDA events (after ``warmup`` calls), inference mode."""
    times = []
    with torch.inference_mode():
        for _ in range(warmup):
            fn()
        torch.cuda.synchronize()
        for _ in range(repeats):
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            fn()
            end.record()
            torch.cuda.synchronize()
            times.append(start.elapsed_time(end))
    return float(statistics.median(times))


def bench_models(names: Sequence[str], size: tuple[int, int] = (224, 224), repeats: int = 15,
                 in_chans: int = 4, batch: int = 8) -> dict[str, dict[str, float | int]]:
    """{name: {"params", "gflops", "latency_ms", "batch", "throughput_img_s"[, "cuda_latency_ms",
    "cuda_throughput_img_s"]}} for each model: latency at batch 1, throughput at ``batch`` (images/s), both on the
    CPU; CUDA figures (events, warm-up, median) when a GPU is present."""
    results: dict[str, dict[str, float | int]] = {}
    torch.manual_seed(0)
    x = torch.randn(1, in_chans, *size)
    xb = torch.randn(batch, in_chans, *size)
    for name in names:
        model = create_model(name, in_chans=in_chans).eval()
        flops = count_flops(lambda: model(x))
        latency = median_ms(lambda: model(x), repeats=repeats)
        batched = median_ms(lambda: model(xb), repeats=max(3, repeats // 3), warmup=1)
        r: dict[str, float | int] = {"params": count_params(model), "gflops": round(flops / 1e9, 4),
                                     "latency_ms": round(latency, 3), "batch": batch,
                                     "throughput_img_s": round(batch / (batched / 1e3), 2)}
        if torch.cuda.is_available():
            m, xc, xbc = model.cuda(), x.cuda(), xb.cuda()
            r["cuda_latency_ms"] = round(cuda_median_ms(lambda: m(xc)), 3)
            r["cuda_throughput_img_s"] = round(batch / (cuda_median_ms(lambda: m(xbc), repeats=20) / 1e3), 1)
            r["cuda_device"] = torch.cuda.get_device_name(0)
        results[name] = r
    return results


def bench_attention(inputs: Sequence[tuple[str, int, int]] = ATTENTION_INPUTS, dim: int = 32, heads: int = 1,
                    repeats: int = 5, msa_limit_gb: float = 8.0) -> list[dict[str, Any]]:
    """HIGSA vs materialised softmax MSA at stage-1 token grids (H/4 × W/4) of the given input sizes."""
    torch.manual_seed(0)
    higsa, msa = HIGSA(dim, heads).eval(), MSA(dim, heads, explicit=True).eval()
    msa_fused = MSA(dim, heads, explicit=False).eval()
    msa_fused.load_state_dict(msa.state_dict())
    rows = []
    for label, h_in, w_in in inputs:
        h, w = h_in // 4, w_in // 4
        pixels = h * w
        x, hf = torch.randn(1, dim, h, w), torch.randn(1, dim, h, w)
        n_rep = repeats if pixels <= 4096 else max(2, repeats // 2)
        row: dict[str, Any] = {"input": label, "grid": [h, w], "pixels": pixels}
        row["higsa_ms"] = round(median_ms(lambda: higsa(x, hf), n_rep), 3)
        row["higsa_peak_mb"] = round(peak_memory_mb(lambda: higsa(x, hf)), 2)
        row["higsa_gflops"] = round(count_flops(lambda: higsa(x, hf)) / 1e9, 4)
        need_gb = 2 * heads * pixels ** 2 * 4 / 1e9  # logits + softmax output, float32
        if need_gb > msa_limit_gb:
            row.update(msa_ms=None, msa_peak_mb=None, msa_gflops=None, msa_sdpa_ms=None,
                       msa_note=f"skipped: needs ~{need_gb:.1f} GB > {msa_limit_gb} GB (OOM)")
        else:
            row["msa_ms"] = round(median_ms(lambda: msa(x, hf), n_rep, warmup=1), 3)
            row["msa_peak_mb"] = round(peak_memory_mb(lambda: msa(x, hf)), 2)
            row["msa_gflops"] = round(count_flops(lambda: msa(x, hf)) / 1e9, 4)
            row["msa_sdpa_ms"] = round(median_ms(lambda: msa_fused(x, hf), n_rep, warmup=1), 3)
        rows.append(row)
    return rows


def _print_tables(result: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=max(Console().width, 100))
    t = Table(title="Grasp models (4×224×224; latency at batch 1, throughput batched, CPU; CUDA when present)")
    cols = ["model", "params", "GFLOPs", "latency ms", "img/s (batched)"]
    has_cuda = any("cuda_latency_ms" in r for r in result["models"].values())
    if has_cuda:
        cols += ["CUDA ms", "CUDA img/s"]
    for col in cols:
        t.add_column(col, justify="right" if col != "model" else "left")
    for name, r in result["models"].items():
        row = [name, f"{r['params']:,}", f"{r['gflops']:.3f}", f"{r['latency_ms']:.1f}",
               f"{r.get('throughput_img_s', float('nan')):.1f}"]
        if has_cuda:
            row += [f"{r.get('cuda_latency_ms', float('nan')):.2f}", f"{r.get('cuda_throughput_img_s', float('nan')):.0f}"]
        t.add_row(*row)
    console.print(t)
    a = Table(title="HIGSA vs softmax MSA (C=32, 1 head) on stage-1 token grids (1/4 of the input)")
    for col in ("input", "tokens", "HIGSA ms", "MSA ms", "SDPA ms", "HIGSA MB", "MSA MB", "HIGSA GF", "MSA GF"):
        a.add_column(col, justify="right")

    def fmt(v: Any, spec: str = ".1f") -> str:
        return "skip" if v is None else format(v, spec)

    for r in result["attention_scaling"]:
        a.add_row(r["input"], f"{r['pixels']:,}", fmt(r["higsa_ms"]), fmt(r["msa_ms"]), fmt(r["msa_sdpa_ms"]),
                  fmt(r["higsa_peak_mb"]), fmt(r["msa_peak_mb"], ".0f"), fmt(r["higsa_gflops"], ".2f"),
                  fmt(r["msa_gflops"], ".1f"))
    console.print(a)
    m = result["machine"]
    console.print(f"[dim]{m['cpu']} · {m['threads']} torch threads · torch {m['torch']} · "
                  f"GFLOPs = FLOPs/1e9 (2 per multiply-add) · MB = peak torch CPU-allocator bytes/1e6 "
                  f"(torch.profiler) · MSA materialises L×L, SDPA = fused kernel · skip = over the memory limit[/dim]")


def run_model_bench(json_path: Path | None = None, models: Sequence[str] | None = None,
                    attention_inputs: Sequence[tuple[str, int, int]] = ATTENTION_INPUTS,
                    repeats: int = 15, print_table: bool = True) -> dict[str, Any]:
    """Benchmark every non-test registered model and HIGSA vs MSA; print tables, optionally write JSON.

    Args:
        json_path: where to write the result (temp file + rename); None = don't write.
        models: names to benchmark (default: ``list_models()``, i.e. all non-test models).
        attention_inputs: (label, H, W) input sizes whose stage-1 grids (H/4×W/4) are timed.
        repeats: timed repetitions per model (median reported).
        print_table: print rich tables to the terminal.

    Returns: {"models": {name: {"params", "gflops", "latency_ms"}}, "attention_scaling": [{"input", "grid",
        "pixels", "higsa_ms", "msa_ms", "msa_sdpa_ms", "higsa_peak_mb", "msa_peak_mb", "higsa_gflops",
        "msa_gflops"}, ...], "machine": {...}, "notes": {...}}; MSA entries are None where skipped.
    """
    t0 = time.perf_counter()
    names = list(models) if models is not None else list_models()
    result: dict[str, Any] = {
        "models": bench_models(names, repeats=repeats),
        "attention_scaling": bench_attention(attention_inputs),
        "machine": machine_info(),
        "notes": {
            "gflops": "FLOPs/1e9 (not MACs) of conv/matmul/attention ops at 1x4x224x224, torch FlopCounterMode",
            "latency_ms": "median CPU wall time, batch 1, 224x224, eval + inference_mode, after warm-up",
            "peak_mb": "peak bytes allocated by torch's CPU allocator during one forward (torch.profiler)",
            "msa": "softmax(QK^T/sqrt(d))V with the LxL matrix materialised; msa_sdpa_ms: fused SDPA kernel",
        },
    }
    result["machine"]["bench_seconds"] = round(time.perf_counter() - t0, 1)
    if print_table:
        _print_tables(result)
    if json_path is not None:
        write_report(result, json_path)
    return result
