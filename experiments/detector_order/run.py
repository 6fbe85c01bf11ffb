"""The shipped chain with the candidates ranked by the detector's quality alone (the order before the robust rank
score), for a paired comparison with the shipped ranking: ``python experiments/detector_order/run.py bench sim ...``
takes the arguments of ``gflab`` and runs it with ``rank_score`` reduced to the quality term.

Everything else is the shipped code: the closing line through the estimated centre of mass, the analytic
candidates, the perturbation share (computed, then given no weight), the shortlist spread over places and objects.
So the comparison isolates the score, not the whole change of 2026-12-21 (whose code, 18aad24, predates the dense
scene kind). Not part of the package: an experiment's record (see README.md here).
"""

from __future__ import annotations

import math
import sys

import gflab.lift.refine as refine
import gflab.lift.robustness as robustness


def detector_order_score(quality: float, share: float, com_share: float, pads: float = 1.0) -> float:
    """The rank score of the detector's order: the quality alone (non-finite → 0)."""
    q = float(quality)
    return q if math.isfinite(q) else 0.0


def main() -> None:
    robustness.rank_score = detector_order_score
    refine.rank_score = detector_order_score  # refine imported the name
    refine.QUALITY_WEIGHT = 1.0  # poses without a robustness record: the quality alone too
    from gflab.cli import main as gflab_main

    sys.argv = ["gflab", *sys.argv[1:]]
    gflab_main()


if __name__ == "__main__":
    main()
