"""Benchmarks behind ``gflab bench``: one module per benchmark, one shared report helper.

- :mod:`gflab.bench.models` – parameters, FLOPs, CPU/CUDA latency of the grasp models; HIGSA vs softmax attention.
- :mod:`gflab.bench.plan` – RM65-B planning time and success over a grid of top-down grasps.
- :mod:`gflab.bench.sim` – the full ``gflab grasp`` chain on fresh synthetic scenes, simulated success rate.
- :mod:`gflab.bench.ablation` – DCM variants and HIGSA vs MSA under one training budget.
- :mod:`gflab.bench.synth` – throughput of the synthetic grasp-data generator.
- :mod:`gflab.bench.compare` – paired comparisons of two runs and decision gates.

What they share (machine info, provenance, console, JSON with its schema) is :mod:`gflab.report`.

Nothing heavy is imported here.
"""
