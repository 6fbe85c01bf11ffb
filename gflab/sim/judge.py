"""Whether a replayed grasp succeeded, judged in one place: :class:`ReplayConfig`, :class:`GraspEvidence`,
:func:`judge_grasp` and the outcome names every report uses.

The replay (:func:`gflab.sim.replay.replay_plan`) measures; this module decides. The planner's shortest acceptable
lift (:class:`gflab.robot.planning.PlannerSettings` ``min_lift_m``) is the same :attr:`ReplayConfig.min_lift_m`: the
pipeline passes it on, so a plan never lifts less than what counts as a success.

Outcomes (checked in this order, :data:`REPLAY_OUTCOMES`):

- ``"unstable"`` – the simulation produced a non-finite state;
- ``"ok"`` – the target rose at least ``min_lift_m`` and both fingers still touch it after the hold;
- ``"wrong object"`` – at the end of the close both fingers touch another object, not the target;
- ``"missed"`` – the two fingers are not both on the target at the end of the close, or the jaw closed to less than
  ``min_grip_gap_m`` (closed on nothing, or pushed the target away);
- ``"slipped"`` – gripped and raised at least ``min_lift_m`` at some time, then dropped or lost by the end of the hold;
- ``"not lifted"`` – gripped but never raised ``min_lift_m`` (too heavy for the grip, slid out).

Only the standard library is imported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, get_args

ReplayOutcome = Literal["ok", "unstable", "wrong object", "missed", "slipped", "not lifted"]
#: Every outcome of a replay, in the order the judge checks them.
REPLAY_OUTCOMES: tuple[str, ...] = get_args(ReplayOutcome)
#: The replay outcomes that are failures.
REPLAY_FAILURES: tuple[str, ...] = tuple(o for o in REPLAY_OUTCOMES if o != "ok")


@dataclass(frozen=True)
class ReplayConfig:
    """How a grasp plan is simulated and judged (SI units). Named presets: :data:`PHYSICS` (``nominal``, the default,
    and ``lenient``, the settings before 2026-12-15, kept for comparison).

    Attributes:
        timestep: physics step, s (1/500 s: at 1/100 s clearly bad grasps come out as successes).
        settle_s: the objects settle this long before the trajectory starts (not recorded), s.
        hold_s: hold after the lift before the verdict, s.
        min_lift_m: height gain of the target needed for a success, m (also the planner's shortest lift).
        contact_separation_m: a contact point closer than this counts as touching, m.
        min_grip_gap_m: a jaw closed to less than this at the end of the close holds nothing between its pads, m.
        grip_force_n: force limit of the driven finger, N (None: the robot URDF's effort).
        pose_noise_m: std of a random xy shift of every object before the trial (yaw std = pose_noise_m / 0.05 rad).
        record_every: physics steps between recorded frames.
        robot_friction: static = dynamic friction of the robot's links (the finger pads).
        object_friction: friction of every object, or None to keep each object's own.
        retreat: also track the plan's hold and retreat (carrying the object home) before the verdict; else the
            verdict follows ``hold_s`` at the top of the lift.
        max_speed_m_s: a target faster than this, or any object more than ``max_sink_m`` below the table, ends the
            trial as "unstable" (a finite explosion of the solver).
    """

    timestep: float = 1.0 / 500.0
    settle_s: float = 0.2
    hold_s: float = 1.0
    min_lift_m: float = 0.05
    contact_separation_m: float = 1e-3
    min_grip_gap_m: float = 1e-3
    grip_force_n: float | None = None
    pose_noise_m: float = 0.0
    record_every: int = 5
    robot_friction: float = 0.5
    object_friction: float | None = 0.5
    retreat: bool = True
    max_speed_m_s: float = 5.0
    max_sink_m: float = 0.02


#: Named physics presets. ``nominal``: μ 0.5 on the pads and the objects (PhysX averages the two materials: the
#: labels' μ), the gripper's force from the robot URDF (40 N), object masses from the scene (``scene.json``) or the
#: reconstruction's volume × density, the hold and the retreat carried out, 1 s hold at the end. ``lenient``: μ 0.8,
#: no retreat (the verdict 1 s after the lift) — what gflab used before.
PHYSICS: dict[str, ReplayConfig] = {
    "nominal": ReplayConfig(),
    "lenient": ReplayConfig(robot_friction=0.8, object_friction=0.8, retreat=False),
}


def physics_preset(name: str) -> ReplayConfig:
    """The :data:`PHYSICS` preset ``name``."""
    if name not in PHYSICS:
        from gflab.errors import GflabError

        raise GflabError(f"unknown physics preset {name!r}; use one of {', '.join(PHYSICS)}")
    return PHYSICS[name]


@dataclass(frozen=True)
class GraspEvidence:
    """What the replay measured, for :func:`judge_grasp`.

    Attributes:
        unstable: the state became non-finite.
        lift_m: the target's height gain at the end of the hold, m.
        max_lift_m: its largest height gain during the trial, m.
        touching_at_close: finger links touching the target at the end of the close.
        touching_at_end: finger links touching the target at the end of the hold.
        gap_at_close_m: the jaw opening at the end of the close, m (NaN when the close was never reached).
        gripped_other: other objects both fingers touched at the end of the close.
    """

    unstable: bool
    lift_m: float
    max_lift_m: float
    touching_at_close: frozenset[str] = field(default_factory=frozenset)
    touching_at_end: frozenset[str] = field(default_factory=frozenset)
    gap_at_close_m: float = math.nan
    gripped_other: tuple[str, ...] = ()


def judge_grasp(ev: GraspEvidence, config: ReplayConfig = ReplayConfig()) -> tuple[bool, ReplayOutcome]:
    """The verdict on a replayed grasp: (success, outcome), see the module docstring for the rules."""
    jaw_holds = bool(ev.gap_at_close_m > config.min_grip_gap_m)  # NaN (never closed) -> False
    if ev.unstable:
        return False, "unstable"
    if ev.lift_m >= config.min_lift_m and len(ev.touching_at_end) == 2:
        return True, "ok"
    if len(ev.touching_at_close) < 2 or not jaw_holds:
        return False, "wrong object" if (jaw_holds and ev.gripped_other) else "missed"
    if ev.max_lift_m >= config.min_lift_m:
        return False, "slipped"
    return False, "not lifted"
