"""The names of the parameter-free baselines (:mod:`gflab.grasp.baselines`), without importing PyTorch: the CLI
checks a ``--weights`` value against them before anything heavy is loaded."""

from __future__ import annotations

from pathlib import Path

#: names of the parameter-free models of :mod:`gflab.grasp.baselines`
BASELINES = ("geometric", "center_guess")


def is_baseline_name(weights: object) -> bool:
    """True when ``weights`` (a ``--weights`` value) names a baseline and no such file exists."""
    return str(weights) in BASELINES and not Path(str(weights)).exists()
