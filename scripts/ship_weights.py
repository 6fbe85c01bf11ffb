#!/usr/bin/env python
"""Copy a trained checkpoint into the package as the shipped default weights (fp16, config kept).

    .venv/bin/python scripts/ship_weights.py runs/ship/graspformer_s/best.pt

Writes gflab/weights/graspformer_synth.pt (state dict in float16 + the JSON config of the run).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gflab.grasp.checkpoint import load_checkpoint, save_checkpoint
from gflab.weights import DEFAULT_WEIGHTS, WEIGHTS_DIR


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--out", type=Path, default=WEIGHTS_DIR / DEFAULT_WEIGHTS)
    a = ap.parse_args()
    model, cfg = load_checkpoint(a.checkpoint)
    cfg = dict(cfg, shipped_from=str(a.checkpoint))
    cfg.pop("train_state", None)
    save_checkpoint(a.out, model, cfg, half=True)
    a.out.chmod(0o644)
    print(f"wrote {a.out} ({a.out.stat().st_size / 1e6:.2f} MB) from {a.checkpoint} (epoch {cfg.get('epoch')})")


if __name__ == "__main__":
    main()
