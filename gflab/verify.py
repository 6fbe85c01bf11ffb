"""Verification of the best candidates before one is executed (``gflab grasp --verify K``).

The best ``k`` candidates that plan (in rank order, collision-free ones only) are each replayed ``trials`` times,
every trial perturbed (:func:`gflab.sim.trials.perturbed_trials`: object poses, friction, the arm's tracking), in the
scene **rebuilt from the capture** (:func:`gflab.sim.objects.objects_from_clusters`: what the camera saw, extruded
to the table) — never a synthetic scene's true meshes, so the choice uses only what a real run would have. The
candidate with the most successful trials is executed (ties: the better rank).

Because the choice then used the same rebuilt scene that judges a real capture's final replay, that replay is
marked ``verified``: its success is no independent check. On a synthetic capture (``gflab bench sim --verify K``)
the true meshes still judge the executed grasp.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

from gflab.results import DetectResult
from gflab.sim.judge import ReplayConfig
from gflab.types import GraspPlan, PlanAttempt


@dataclass(frozen=True)
class VerifiedCandidate:
    """One verified candidate: its 1-based rank in the detection and how many of the trials succeeded."""

    rank: int
    successes: int


@dataclass(frozen=True)
class Verification:
    """The outcome of :func:`verify_candidates`.

    Attributes:
        k, trials: as asked.
        candidates: the verified candidates, in rank order.
        chosen_rank: the executed candidate's rank (None when no candidate planned).
        plan: its plan; det: the detection it is expressed in (with a virtual mounting, the placement used).
        attempts: every planning attempt, in order.
        seconds: wall time of the planning and the trials.
    """

    k: int
    trials: int
    candidates: tuple[VerifiedCandidate, ...]
    chosen_rank: int | None
    plan: GraspPlan | None
    det: DetectResult
    attempts: tuple[PlanAttempt, ...]
    seconds: float

    def as_json(self) -> dict:
        """The ``verify`` block of ``grasp.json``."""
        return {"k": self.k, "trials": self.trials,
                "candidates": [{"rank": c.rank, "successes": c.successes} for c in self.candidates],
                "chosen_rank": self.chosen_rank, "seconds": round(self.seconds, 3)}


def judged_in(det: DetectResult) -> str:
    """Which scene judges the final replay of ``det``'s plan: ``"scene.json"`` (a synthetic capture's true meshes,
    calibrated) or ``"clusters"`` (the objects rebuilt from the capture, the scene the verification used), as
    :func:`gflab.sim.objects.objects_for_replay` decides for the pipeline's replay."""
    from gflab.sim.objects import has_true_meshes

    return "scene.json" if has_true_meshes(det.capture.path, det.mounting == "capture") else "clusters"


def verify_candidates(det: DetectResult, k: int, trials: int = 3, seed: int = 0,
                      replay_config: ReplayConfig = ReplayConfig()) -> Verification:
    """Plan the candidates in rank order until ``k`` have a plan, replay each ``trials`` times perturbed in the
    scene rebuilt from the capture, and choose the one with the most successes (ties: the better rank).

    Raises:
        GflabError: ``k`` or ``trials`` below 1.
    """
    from gflab.errors import GflabError
    from gflab.pipeline import plan_candidates
    from gflab.sim.objects import objects_for_replay
    from gflab.sim.trials import perturbed_trials

    if k < 1:
        raise GflabError(f"--verify {k}: verify at least one candidate (0 turns verification off)")
    if trials < 1:
        raise GflabError(f"--verify-trials {trials}: need at least one trial")
    t0 = time.perf_counter()
    attempts: list[PlanAttempt] = []
    verified: list[tuple[VerifiedCandidate, GraspPlan, DetectResult]] = []
    for i in range(len(det.poses)):
        if len(verified) >= k:
            break
        plan, _, tried, used = plan_candidates(det.reordered([i]), replay_config)
        attempts.extend(replace(a, rank=i + 1) for a in tried)
        if plan is None:
            continue
        # the whole detection, on the robot placement this candidate was planned from
        used = det if used.T_base_camera is det.T_base_camera else det.rebased(used.T_base_camera)
        scene = objects_for_replay(used.geometry(), None)  # the rebuilt objects, never a scene.json
        results = perturbed_trials(plan, scene.objects, trials, seed, config=replay_config, table_z=scene.table_z,
                                   nominal=False) if scene.objects else []
        verified.append((VerifiedCandidate(i + 1, sum(bool(r.success) for r in results)), plan, used))
    if not verified:
        return Verification(k, trials, (), None, None, det, tuple(attempts), time.perf_counter() - t0)
    best = max(verified, key=lambda v: (v[0].successes, -v[0].rank))
    return Verification(k, trials, tuple(v[0] for v in verified), best[0].rank, best[1], best[2], tuple(attempts),
                        time.perf_counter() - t0)
