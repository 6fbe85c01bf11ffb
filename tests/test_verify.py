"""``gflab grasp --verify K`` (gflab.verify): the best candidates replayed perturbed in the scene rebuilt from the
capture, the most robust executed, and what was tried written to grasp.json and the console."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gflab.errors import GflabError

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "samples" / "scene01"


@pytest.fixture(scope="module")
def verified_run(tmp_path_factory):
    """scene01 with --verify 2 --verify-trials 2; every objects_for_replay call is recorded."""
    import gflab.sim.objects as objects
    from gflab.pipeline import run_grasp

    calls: list = []
    real = objects.objects_for_replay

    def spy(geometry, capture_dir=None, **kw):
        scene = real(geometry, capture_dir, **kw)
        calls.append((capture_dir, scene.source))
        return scene

    mp = pytest.MonkeyPatch()
    mp.setattr(objects, "objects_for_replay", spy)
    try:
        out = tmp_path_factory.mktemp("verify") / "run"
        run = run_grasp(SCENE, out=out, verbose=False, render=False, verify=2, verify_trials=2)
    finally:
        mp.undo()
    return run, out, calls


def test_the_most_robust_verified_candidate_is_executed(verified_run) -> None:
    run, _, _ = verified_run
    v = run.verification
    assert v is not None and v.k == 2 and v.trials == 2
    ranks = [c.rank for c in v.candidates]
    assert 1 <= len(ranks) <= 2 and ranks == sorted(set(ranks))
    assert all(0 <= c.successes <= 2 for c in v.candidates)
    best = max(v.candidates, key=lambda c: (c.successes, -c.rank))
    assert v.chosen_rank == best.rank == run.chosen_rank
    assert run.plan is v.plan


def test_verification_uses_the_rebuilt_scene_only(verified_run) -> None:
    """scene01 is a calibrated synthetic capture with true meshes: the verification's replays use the objects rebuilt
    from its cloud, the final replay the true meshes (so that judge stays independent)."""
    run, _, calls = verified_run
    sources = [s for _, s in calls]
    assert sources.count("clusters") == len(run.verification.candidates)
    assert sources[-1] == "scene.json"


def test_grasp_json_and_console_say_what_was_verified(verified_run) -> None:
    from gflab.console import summary_dict

    run, out, _ = verified_run
    doc = json.loads((out / "grasp.json").read_text())
    v = run.verification
    assert doc["verify"]["k"] == 2 and doc["verify"]["trials"] == 2
    assert doc["verify"]["candidates"] == [{"rank": c.rank, "successes": c.successes} for c in v.candidates]
    assert doc["verify"]["chosen_rank"] == doc["chosen"]["rank"] == v.chosen_rank
    assert doc["sim"]["verified"] is True and doc["sim"]["judged_in"] == "scene.json"
    assert "true meshes judged" in summary_dict(run)["verified"]
    for g in doc["grasps"]:
        assert g["source"] in ("network", "analytic") and g["robustness"] is not None
        assert 0.0 <= g["robustness"]["perturbation_share"] <= 1.0


def test_perturbed_trials_without_the_nominal_are_the_same_trials(verified_run) -> None:
    """``nominal=False`` gives the perturbed trials that follow the nominal one with the same seed."""
    from gflab.sim.objects import objects_for_replay
    from gflab.sim.trials import perturbed_trials

    run, _, _ = verified_run
    scene = objects_for_replay(run.detect.geometry(), None)
    a = perturbed_trials(run.plan, scene.objects, 2, 5, table_z=scene.table_z)
    b = perturbed_trials(run.plan, scene.objects, 1, 5, table_z=scene.table_z, nominal=False)
    assert len(b) == 1 and b[0].lift_height_m == pytest.approx(a[1].lift_height_m, abs=1e-9)
    assert b[0].reason == a[1].reason


def test_bad_counts_are_refused(verified_run) -> None:
    from gflab.verify import verify_candidates

    det = verified_run[0].detect
    with pytest.raises(GflabError, match="--verify 0"):
        verify_candidates(det, 0)
    with pytest.raises(GflabError, match="--verify-trials 0"):
        verify_candidates(det, 1, trials=0)
