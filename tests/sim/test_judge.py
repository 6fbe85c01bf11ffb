"""The success criterion, in one place: known evidence gives known verdicts."""

from __future__ import annotations

import math

from gflab.sim.judge import REPLAY_OUTCOMES, GraspEvidence, ReplayConfig, judge_grasp

BOTH = frozenset({"finger_left", "finger_right"})


def test_verdicts():
    cfg = ReplayConfig()
    ok = GraspEvidence(False, 0.08, 0.08, BOTH, BOTH, 0.03)
    assert judge_grasp(ok) == (True, "ok")
    assert judge_grasp(GraspEvidence(True, 0.08, 0.08, BOTH, BOTH, 0.03)) == (False, "unstable")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, frozenset({"finger_left"}), frozenset(), 0.03)) == (False, "missed")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, BOTH, frozenset(), 0.0)) == (False, "missed")  # closed on nothing
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, frozenset(), frozenset(), 0.03, ("other",))) == (False, "wrong object")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.07, BOTH, frozenset(), 0.03)) == (False, "slipped")
    assert judge_grasp(GraspEvidence(False, 0.01, 0.02, BOTH, BOTH, 0.03)) == (False, "not lifted")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, BOTH, BOTH, math.nan)) == (False, "missed")  # never closed
    # the threshold is the config's
    assert judge_grasp(GraspEvidence(False, 0.04, 0.04, BOTH, BOTH, 0.03), ReplayConfig(min_lift_m=0.03)) == (True, "ok")
    assert judge_grasp(GraspEvidence(False, 0.04, 0.04, BOTH, BOTH, 0.03), cfg) == (False, "not lifted")
    assert set(REPLAY_OUTCOMES) == {"ok", "unstable", "wrong object", "missed", "slipped", "not lifted"}
