"""Perturbed trials (gflab.sim.trials): trial 0 is the exact replay; the seed picks the perturbations."""

from __future__ import annotations

import numpy as np

from gflab.geometry import make_T
from gflab.sim import SimObject, replay_plan
from gflab.sim.trials import perturbed_trials
from tests.sim.sim_plans import cube_vertices, rm65_topdown_plan

CUBE_AT = np.array([0.30, 0.0, 0.02])


def _final_poses(results):
    return np.stack([r.frames.object_T[-1] for r in results])


def test_trials_repeat_for_a_seed_and_differ_between_seeds():
    plan = rm65_topdown_plan(CUBE_AT + [0.0, 0.0, 0.01], yaw=0.0, width=0.06)
    cube = SimObject("cube", make_T(p=CUBE_AT), vertices=cube_vertices(0.04))
    a = perturbed_trials(plan, [cube], 3, seed=1)
    b = perturbed_trials(plan, [cube], 3, seed=1)
    c = perturbed_trials(plan, [cube], 3, seed=2)
    exact = replay_plan(plan, [cube])
    np.testing.assert_array_equal(a[0].frames.object_T, exact.frames.object_T)  # trial 0: the exact replay
    np.testing.assert_array_equal(_final_poses(a), _final_poses(b))
    assert not np.allclose(_final_poses(a)[1:], _final_poses(c)[1:])
    assert not np.allclose(a[1].frames.object_T[0], exact.frames.object_T[0])  # the start pose was perturbed
    assert [r.object_id for r in a] == ["cube"] * 3
