"""The success criterion, in one place: known evidence gives known verdicts."""

from __future__ import annotations

import math

from gflab.sim.judge import REPLAY_OUTCOMES, GraspEvidence, ReplayConfig, judge_grasp

BOTH = frozenset({"finger_left", "finger_right"})


#: a pinch's centre of mass, the jaw open 3 cm at the end of the hold
PINCH = dict(com_in_tcp_m=(0.001, -0.002, 0.004), gap_at_end_m=0.03)


def test_verdicts():
    cfg = ReplayConfig()
    ok = GraspEvidence(False, 0.08, 0.08, BOTH, BOTH, 0.03, **PINCH)
    assert judge_grasp(ok) == (True, "ok")
    assert judge_grasp(GraspEvidence(True, 0.08, 0.08, BOTH, BOTH, 0.03, **PINCH)) == (False, "unstable")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, frozenset({"finger_left"}), frozenset(), 0.03)) == (False, "missed")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, BOTH, frozenset(), 0.0)) == (False, "missed")  # closed on nothing
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, frozenset(), frozenset(), 0.03, ("other",))) == (False, "wrong object")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.07, BOTH, frozenset(), 0.03)) == (False, "slipped")
    assert judge_grasp(GraspEvidence(False, 0.01, 0.02, BOTH, BOTH, 0.03)) == (False, "not lifted")
    assert judge_grasp(GraspEvidence(False, 0.0, 0.0, BOTH, BOTH, math.nan)) == (False, "missed")  # never closed
    # the threshold is the config's
    assert judge_grasp(GraspEvidence(False, 0.04, 0.04, BOTH, BOTH, 0.03, **PINCH),
                       ReplayConfig(min_lift_m=0.03)) == (True, "ok")
    assert judge_grasp(GraspEvidence(False, 0.04, 0.04, BOTH, BOTH, 0.03, **PINCH), cfg) == (False, "not lifted")
    assert set(REPLAY_OUTCOMES) == {"ok", "unstable", "off centre", "hooked", "resting on the fingers",
                                    "wrong object", "missed", "slipped", "not lifted"}


def test_a_lift_without_a_pinch_is_no_success():
    """What the judge before 2026-12-18 called "ok": raised 5 cm with both fingers touching at the end."""
    # the jaw never closed on the object (nothing touched at the close, the gap is unknown), yet it was carried up
    never_closed = GraspEvidence(False, 0.051, 0.3, frozenset(), BOTH, math.nan, **PINCH)
    assert judge_grasp(never_closed) == (False, "resting on the fingers")
    # a ring hooked over the closed jaw: the jaw closed to 0.5 mm (on nothing), the ring's centre of mass 2 cm to
    # the side of the fingers
    ring = GraspEvidence(False, 0.06, 0.06, BOTH, BOTH, 0.0005, com_in_tcp_m=(0.0, 0.02, 0.01), gap_at_end_m=0.0005)
    assert judge_grasp(ring) == (False, "hooked")
    # a plate lying across both open fingers: the pads closed on nothing (gap 0.2 mm) and the plate rests on top of
    # them, its centre of mass between the pad planes (x) and over the pads (y) but no pinch
    plate = GraspEvidence(False, 0.07, 0.07, frozenset({"finger_left"}), BOTH, 0.0002,
                          com_in_tcp_m=(0.0, 0.004, -0.03), gap_at_end_m=0.0002)
    assert judge_grasp(plate) == (False, "resting on the fingers")
    # held by one finger only at the end, centre of mass off the pads: hooked
    one = GraspEvidence(False, 0.07, 0.07, BOTH, frozenset({"finger_left"}), 0.03, com_in_tcp_m=(0.03, 0.0, 0.0),
                        gap_at_end_m=0.03)
    assert judge_grasp(one) == (False, "hooked")
    # a pinch whose centre of mass is beyond a pad plane (x) or far along the jaw (y) is off centre; the margins are
    # the config's
    for com in ((0.03, 0.0, 0.0), (0.0, 0.009 + 0.011, 0.0)):
        assert judge_grasp(GraspEvidence(False, 0.08, 0.08, BOTH, BOTH, 0.03, com_in_tcp_m=com,
                                         gap_at_end_m=0.03)) == (False, "off centre")
    assert judge_grasp(GraspEvidence(False, 0.08, 0.08, BOTH, BOTH, 0.03, com_in_tcp_m=(0.0, 0.02, 0.0),
                                     gap_at_end_m=0.03), ReplayConfig(pad_band_margin_m=0.012)) == (True, "ok")
    # without a measured centre of mass there is no pinch
    assert not judge_grasp(GraspEvidence(False, 0.08, 0.08, BOTH, BOTH, 0.03))[0]
