"""Whether a replayed grasp succeeded, judged in one place: :class:`ReplayConfig`, :class:`GraspEvidence`,
:func:`judge_grasp` and the outcome names every report uses.

The replay (:func:`gflab.sim.replay.replay_plan`) measures; this module decides. The planner's shortest acceptable
lift (:class:`gflab.robot.planning.PlannerSettings` ``min_lift_m``) is the same :attr:`ReplayConfig.min_lift_m`: the
pipeline passes it on, so a plan never lifts less than what counts as a success.

Outcomes (checked in this order, :data:`REPLAY_OUTCOMES`):

- ``"unstable"`` – the simulation produced a non-finite state;
- ``"ok"`` – a pinch: the jaw closed on the target (both pads touch it at the end of the close and the jaw gap is
  above ``min_grip_gap_m``), the target rose at least ``min_lift_m``, both pads still touch it at the end of the
  hold, and its centre of mass then lies between the two pad planes (within ``pad_plane_margin_m``) and within the
  pads' width band across the jaw (the pad's half width plus ``pad_band_margin_m``), in the tcp frame;
- ``"off centre"`` – a pinch that lifted and held, but with the centre of mass outside the pads (grasped far from
  its centre: by an end, an edge or a rim; a real arm would see the object swing or twist out);
- ``"hooked"`` – raised at least ``min_lift_m`` and touched at the end without a pinch, its centre of mass outside
  the pads (it hangs on a finger);
- ``"resting on the fingers"`` – raised at least ``min_lift_m`` with its centre of mass between the pads, but the
  jaw never closed on it or both pads do not touch it at the end (carried, not pinched);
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

ReplayOutcome = Literal["ok", "unstable", "off centre", "hooked", "resting on the fingers", "wrong object", "missed",
                        "slipped", "not lifted"]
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
        pad_plane_margin_m: how far outside a pad's inner plane the target's centre of mass may lie for a pinch, m.
        pad_band_margin_m: how far beyond the pads' half width (across the jaw) it may lie for a pinch, m.
        static_beyond_m: objects farther than this from every robot link along the replayed trajectory, and touching
            no object nearer, are simulated as static bodies (:mod:`gflab.sim.reach`), m; None: every object is
            dynamic. Adopted by the gate ``benchmarks/gates/replay-static-unreached.json`` (the same verdict in all
            200 scenes of development trial set 30; a dense scene's replay 4–10× faster).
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
    pad_plane_margin_m: float = 0.002
    pad_band_margin_m: float = 0.01
    static_beyond_m: float | None = 0.05


#: Named physics presets. ``nominal``: μ 0.5 on the pads and the objects (PhysX averages the two materials: the
#: labels' μ), the gripper's force from the robot URDF (40 N), object masses from the scene (``scene.json``) or the
#: reconstruction's volume × density, the hold and the retreat carried out, 1 s hold at the end. ``lenient``: μ 0.8,
#: no retreat (the verdict 1 s after the lift) — what gflab used before.
PhysicsName = Literal["nominal", "lenient"]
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
        com_in_tcp_m: the target's centre of mass at the end of the hold in the tcp frame (x = closing direction,
            y across the jaw, origin between the pads), m; None when not measured (never a pinch).
        gap_at_end_m: the jaw opening at the end of the hold, m.
        pad_half_width_m: half the pads' width across the jaw (y), m.
    """

    unstable: bool
    lift_m: float
    max_lift_m: float
    touching_at_close: frozenset[str] = field(default_factory=frozenset)
    touching_at_end: frozenset[str] = field(default_factory=frozenset)
    gap_at_close_m: float = math.nan
    gripped_other: tuple[str, ...] = ()
    com_in_tcp_m: tuple[float, float, float] | None = None
    gap_at_end_m: float = math.nan
    pad_half_width_m: float = 0.009

    def com_between_pads(self, config: "ReplayConfig") -> bool:
        """Whether the centre of mass lies between the pad planes and within their width band (see the module)."""
        if self.com_in_tcp_m is None or not math.isfinite(self.gap_at_end_m):
            return False
        x, y, _ = self.com_in_tcp_m
        return bool(abs(x) <= self.gap_at_end_m / 2 + config.pad_plane_margin_m
                    and abs(y) <= self.pad_half_width_m + config.pad_band_margin_m)


def judge_grasp(ev: GraspEvidence, config: ReplayConfig = ReplayConfig()) -> tuple[bool, ReplayOutcome]:
    """The verdict on a replayed grasp: (success, outcome), see the module docstring for the rules."""
    jaw_holds = bool(ev.gap_at_close_m > config.min_grip_gap_m)  # NaN (never closed) -> False
    closed_on_target = jaw_holds and len(ev.touching_at_close) == 2
    if ev.unstable:
        return False, "unstable"
    if ev.lift_m >= config.min_lift_m and ev.touching_at_end:
        between = ev.com_between_pads(config)
        pinch = closed_on_target and len(ev.touching_at_end) == 2
        if pinch:
            return (True, "ok") if between else (False, "off centre")
        return False, "resting on the fingers" if between else "hooked"
    if len(ev.touching_at_close) < 2 or not jaw_holds:
        return False, "wrong object" if (jaw_holds and ev.gripped_other) else "missed"
    if ev.max_lift_m >= config.min_lift_m:
        return False, "slipped"
    return False, "not lifted"
