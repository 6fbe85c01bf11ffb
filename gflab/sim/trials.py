"""Perturbed replays of one grasp: how robust is it to what the capture and the model do not know exactly?

Trial 0 is the deterministic replay (as ``--trials 1``); trials 1..N-1 each draw, from ``seed``:

- the objects' poses: xy shift with std :attr:`Perturbation.pose_std_m` (5 mm) and yaw std
  ``pose_std_m / 0.05`` rad (0.1 rad), every object independently (:attr:`ReplayConfig.pose_noise_m`);
- the friction of the pads and the objects, each scaled by U(:attr:`Perturbation.friction_scale`) = U(0.8, 1.2);
- every object's mass scaled by U(:attr:`Perturbation.mass_scale`) = U(0.8, 1.25);
- the tcp's grasp position error: the objects also move together by a shift with std
  :attr:`Perturbation.tcp_std_m` (3 mm, a calibration / tracking error of the arm seen from the object).

The same seed gives the same trials; another seed, other ones.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gflab.sim.judge import ReplayConfig
from gflab.sim.objects import SimObject
from gflab.types import GraspPlan, ReplayResult


@dataclass(frozen=True)
class Perturbation:
    """Ranges of the perturbed trials (see the module docstring)."""

    pose_std_m: float = 0.005
    friction_scale: tuple[float, float] = (0.8, 1.2)
    mass_scale: tuple[float, float] = (0.8, 1.25)
    tcp_std_m: float = 0.003


def _perturbed_objects(objects: list[SimObject], rng: np.random.Generator, p: Perturbation,
                       friction: float | None) -> list[SimObject]:
    """The objects moved together by the tcp error, each with its mass and friction (``friction`` when given, else
    its own) scaled by a draw."""
    shift = np.r_[rng.normal(0.0, p.tcp_std_m, 2), 0.0]
    out = []
    for o in objects:
        T = o.T_base_object.copy()
        T[:3, 3] += shift
        k = float(rng.uniform(*p.mass_scale))
        kw = {"mass": o.mass * k} if o.mass is not None else {"density": o.density * k}
        mu = (o.friction if friction is None else friction) * float(rng.uniform(*p.friction_scale))
        out.append(replace(o, T_base_object=T, friction=mu, **kw))
    return out


def perturbed_trials(plan: GraspPlan, objects: list[SimObject], n: int, seed: int = 0,
                     config: ReplayConfig = ReplayConfig(), perturbation: Perturbation = Perturbation(),
                     table_z: float = 0.0, render: bool = False, nominal: bool = True) -> list[ReplayResult]:
    """``n`` replays of ``plan``: the deterministic one first (rendered when ``render``), then ``n - 1`` perturbed;
    with ``nominal=False``, ``n`` perturbed ones (the same as the first ``n`` perturbed ones after a nominal)."""
    from gflab.sim.replay import replay_plan

    if n < 1:
        from gflab.errors import GflabError

        raise GflabError(f"--trials {n}: need at least one trial")
    results = [replay_plan(plan, objects, config=config, seed=seed, table_z=table_z, render=render)] if nominal else []
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A1]))
    for k in range(1, n + (0 if nominal else 1)):
        objs = _perturbed_objects(objects, rng, perturbation, config.object_friction)
        fr = float(rng.uniform(*perturbation.friction_scale))
        cfg = replace(config, pose_noise_m=perturbation.pose_std_m, robot_friction=config.robot_friction * fr,
                      object_friction=None)  # each object carries its drawn friction
        results.append(replay_plan(plan, objs, config=cfg, seed=int(rng.integers(2**31)), table_z=table_z))
    return results
