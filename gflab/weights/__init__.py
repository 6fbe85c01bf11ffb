"""Shipped model weights (package data).

``graspformer_synth.pt`` is the GraspFormer checkpoint trained on gflab's own synthetic data (see MODEL_CARD.md);
it is the default of every command that needs a model (``--weights PATH`` overrides it).
"""

from __future__ import annotations

from pathlib import Path

from gflab.errors import CheckpointError

WEIGHTS_DIR = Path(__file__).resolve().parent
DEFAULT_WEIGHTS = "graspformer_synth.pt"


def default_weights() -> Path:
    """Path of the shipped default GraspFormer checkpoint; CheckpointError when it is not installed."""
    p = WEIGHTS_DIR / DEFAULT_WEIGHTS
    if not p.exists():
        raise CheckpointError(f"{p}: the shipped GraspFormer weights are missing from this install; "
                              "pass --weights PATH (a checkpoint written by `gflab train`)")
    return p
