"""Grasp planning for the arm of :mod:`gflab.robot.spec` (the RM65-B): a recipe of pre-grasp, approach, close, lift, hold and retreat.

``plan_grasp(grasp, scene, q_start)`` reads like the recipe it runs:

1. **reach** – the wrist centre (for the RM65-B joint 5, 0.274 m behind the tcp along its z) must lie within the
   shoulder's reach band (0.183–0.466 m from joint 2; :class:`~gflab.robot.spec.ReachModel`); the grasp width must
   fit the stroke.
2. **grasp IK** – damped-least-squares IK of the tcp pose (several seeds, the gripper's 180° twin
   included), candidates sorted by distance to ``q_start``; the first that yields a full plan wins.
3. **approach** – a straight line along the tcp z axis ending at the grasp, up to ``approach_m`` long;
   walked back from the grasp in 5 mm IK steps and shortened where IK, the joint limits or a collision
   stop it (never below ``min_approach_m``). The fingers are open; the pads may touch the target.
4. **pre-grasp** – a joint-space move from ``q_start`` to the start of the approach (a via point
   15 cm higher if the straight joint path collides), collision-checked every 0.025 rad.
5. **close** – a dwell while the gripper command ramps from the approach opening to 0 (closed; the
   object stops the fingers), then a short settle.
6. **lift** – straight up along the base z axis, up to ``lift_m`` (shortened like the approach); the
   target is held and ignored by the collision checks from here on.
7. **hold** – a dwell; **retreat** – a joint-space move back to ``q_start`` holding the object.

The finger pads reach 20 mm below the tcp (pad mid-height), so a top-down tcp must stay more than
20 mm above the table plane or the grasp is rejected as a table collision.

Every motion is timed from rest to rest by TOPP-RA (:mod:`gflab.robot.timing`) under V_MAX/A_MAX; the
approach and lift also cap the tcp speed (0.10 m/s). The result is a 100 Hz
:class:`~gflab.types.JointTrajectory` with the gripper command (jaw opening, metres) and the phases.
Failures raise :class:`~gflab.errors.PlanningError` with ``reason`` "reach", "ik" or "collision".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gflab.errors import IKError, PlanningError
from gflab.robot.collision import CollisionChecker, PlanningScene
from gflab.robot.ik import ik_step_track, solve_ik
from gflab.robot.kinematics import RobotModel, get_robot
from gflab.robot.spec import RobotSpec
from gflab.robot.timing import Segment, dwell, make_path, sample_segments, time_path
from gflab.types import GraspPlan, GraspPose, JointTrajectory

@dataclass(frozen=True)
class PlannerSettings:
    """Tunable numbers of the grasp recipe (metres, seconds, rad).

    Attributes:
        approach_m / min_approach_m: desired and shortest acceptable straight approach.
        lift_m / min_lift_m: desired and shortest acceptable straight lift; ``min_lift_m`` is the replay judge's
            success height (:attr:`gflab.sim.judge.ReplayConfig.min_lift_m`; the pipeline passes that value).
        cart_step_m: spacing of the IK waypoints along the straight lines.
        tcp_speed / tcp_acc: tcp speed (m/s) and acceleration (m/s²) caps on the approach and lift.
        settle_s: dwell after the gripper command reaches 0; hold_s: dwell after the lift.
        via_up_m: height of the pre-grasp via point above the pre-grasp pose when the direct move collides.
        check_step_rad: largest joint step between collision checks along joint-space moves.
        max_jump_rad: largest joint change between two Cartesian waypoints (larger = branch flip).
        max_candidates: grasp IK solutions tried.
    """

    approach_m: float = 0.10
    min_approach_m: float = 0.03
    lift_m: float = 0.10
    min_lift_m: float = 0.05
    cart_step_m: float = 0.005
    tcp_speed: float = 0.10
    tcp_acc: float = 0.5
    settle_s: float = 0.4
    hold_s: float = 0.5
    via_up_m: float = 0.15
    check_step_rad: float = 0.025
    max_jump_rad: float = 0.25
    max_candidates: int = 4


DEFAULT_SETTINGS = PlannerSettings()


# ---------------------------------------------------------------------------------------------------
def _check_reach(spec: RobotSpec, T: np.ndarray, width: float) -> None:
    """Raise PlanningError("reach") when the wrist centre lies outside the arm's reach band or the grasp is wider
    than the stroke."""
    r = spec.reach
    p_wrist = T[:3, 3] - (spec.tcp_offset_m + r.wrist_to_flange_m) * T[:3, 2]
    d = float(np.linalg.norm(p_wrist - np.array([0.0, 0.0, r.shoulder_z_m])))
    d_min = math.sqrt(r.upper_arm_m**2 + r.forearm_m**2 + 2 * r.upper_arm_m * r.forearm_m * math.cos(r.elbow_limit_rad))
    d_max = r.upper_arm_m + r.forearm_m
    p = T[:3, 3]
    radius = float(np.hypot(p[0], p[1]))
    if d > d_max - 1e-4 or d < d_min + 1e-4:
        raise PlanningError(
            f"reach: the grasp at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m (base frame, {radius:.3f} m from the base "
            f"axis) puts the wrist centre {d:.3f} m from the shoulder; the arm reaches {d_min:.3f}–{d_max:.3f} m",
            reason="reach")
    if not spec.gripper.fits(width):
        raise PlanningError(f"reach: grasp width {width * 1000:.1f} mm exceeds the gripper stroke "
                            f"{spec.gripper.stroke_m * 1000:.0f} mm", reason="reach")


def _cartesian_line(robot: RobotModel, checker: CollisionChecker, q0: np.ndarray, pose_at, length: float,
                    step: float, opening: float, max_jump: float) -> tuple[np.ndarray, np.ndarray, str, str]:
    """Walk a straight tcp line from q0 (distance 0) up to ``length`` metres in IK steps.

    ``pose_at(d)`` gives the 4×4 tcp pose at distance d. Returns (distances (M,), configurations (M, 6),
    stop cause ("" if the full length was reached, else "ik", "reach" or "collision"), detail text).
    """
    n = max(1, int(math.ceil(length / step - 1e-9)))
    ds = np.linspace(0.0, length, n + 1)
    qs = [np.asarray(q0, float)]
    for d in ds[1:]:
        q, ok = ik_step_track(robot, pose_at(d), qs[-1])
        if not ok or not robot.within_limits(q):
            return ds[: len(qs)], np.array(qs), "reach", f"IK fails {d * 1000:.0f} mm along the line"
        if np.max(np.abs(q - qs[-1])) > max_jump:
            return ds[: len(qs)], np.array(qs), "ik", f"the arm would flip its configuration {d * 1000:.0f} mm along"
        hit = checker.first_collision(q, opening)
        if hit is not None:
            return ds[: len(qs)], np.array(qs), "collision", f"{hit[0]} hits {hit[1]} {d * 1000:.0f} mm along"
        qs.append(q)
    return ds, np.array(qs), "", ""


def _joint_path_collision(checker: CollisionChecker, qs: np.ndarray, opening: float, step: float
                          ) -> tuple[str, str] | None:
    """First collision along the spline through joint waypoints qs (M, 6), checked every ``step`` rad."""
    if len(qs) == 2:
        span = float(np.max(np.abs(qs[1] - qs[0])))
        n = max(2, int(math.ceil(span / step)) + 1)
        samples = qs[0] + np.linspace(0.0, 1.0, n)[:, None] * (qs[1] - qs[0])
    else:
        ss = _joint_arclength(qs)
        path = make_path(qs, ss)
        span = float(np.max(np.abs(np.diff(qs, axis=0)).sum(axis=0)))
        samples = path(np.linspace(0.0, ss[-1], max(3, int(math.ceil(1.5 * span / step)) + 1)))
    hit = checker.path_collision(samples, opening)
    return None if hit is None else hit[1]


def _joint_arclength(qs: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(np.diff(qs, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(np.maximum(d, 1e-9))])


def _joint_move(name: str, checker: CollisionChecker, robot: RobotModel, q_from: np.ndarray, q_to: np.ndarray,
                opening: float, settings: PlannerSettings, T_via: np.ndarray | None = None) -> np.ndarray:
    """Waypoints (M, 6) of a collision-free joint-space move, via ``T_via`` if the direct move collides."""
    direct = np.stack([q_from, q_to])
    hit = _joint_path_collision(checker, direct, opening, settings.check_step_rad)
    if hit is None:
        return direct
    if T_via is not None:
        try:
            q_via = solve_ik(T_via, q_to, robot=robot)
        except IKError:
            q_via = None
        if q_via is not None and not checker.collides(q_via, opening):
            via = np.stack([q_from, q_via, q_to])
            if _joint_path_collision(checker, via, opening, settings.check_step_rad) is None:
                return via
    raise PlanningError(f"collision: the {name} move collides ({hit[0]} hits {hit[1]})", reason="collision")


def _time_joint_move(name: str, qs: np.ndarray) -> Segment:
    return time_path(name, qs, _joint_arclength(qs) if len(qs) > 2 else None)


# ---------------------------------------------------------------------------------------------------
def plan_grasp(
    grasp: GraspPose,
    scene: PlanningScene | None = None,
    q_start: np.ndarray | None = None,
    *,
    settings: PlannerSettings = DEFAULT_SETTINGS,
    robot: RobotModel | None = None,
) -> GraspPlan:
    """Plan home → pre-grasp → approach → close → lift → hold → retreat for a 6-DoF grasp.

    Args:
        grasp: the grasp; ``grasp.T_base_tcp`` (4×4, base frame) and ``grasp.width_m`` (m) are used.
        scene: table and object proxies in the base frame (default: the table plane z = 0 only).
        q_start: (6,) current arm configuration, rad (default the robot's ``q_home``); the retreat returns there.
        settings: recipe numbers (:class:`PlannerSettings`).

    Returns:
        A :class:`~gflab.types.GraspPlan`; its ``T_base_tcp`` is the pose actually used (possibly the
        grasp turned by 180° about the tcp z axis, which is the same parallel-jaw grasp).

    Raises:
        PlanningError: ``reason`` "reach" (out of the workspace or the stroke), "ik" (no IK solution or
        a branch flip on the way) or "collision" (every candidate collides; the message names the pair).
    """
    robot = robot or get_robot()
    scene = scene if scene is not None else PlanningScene()
    spec = robot.spec
    q_start = np.asarray(spec.q_home if q_start is None else q_start, float).reshape(spec.dof)
    T = np.asarray(grasp.T_base_tcp, float)
    rigid = T.shape == (4, 4) and np.all(np.isfinite(T)) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)
    if not rigid:
        raise PlanningError("ik: grasp.T_base_tcp must be a finite rigid 4×4 transform", reason="ik")
    if not robot.within_limits(q_start):
        raise PlanningError(f"ik: q_start {np.round(q_start, 3).tolist()} is outside the joint limits", reason="ik")
    width = float(grasp.width_m)
    _check_reach(spec, T, width)
    opening = spec.gripper.opening(width)

    checker = CollisionChecker(scene, robot)
    checker.set_mode("free")
    hit = checker.first_collision(q_start, opening)
    if hit is not None:
        raise PlanningError(f"collision: the start configuration is in collision ({hit[0]} hits {hit[1]})",
                            reason="collision")

    try:
        candidates = solve_ik(T, q_start, robot=robot, all_solutions=True)
    except IKError as e:
        raise PlanningError(f"ik: no IK solution for the grasp pose (residual {e.residual:.2e})", reason="ik") from e

    failures: list[PlanningError] = []
    for q_grasp in candidates[: settings.max_candidates]:
        try:
            return _plan_from(robot, checker, grasp, q_grasp, q_start, opening, width, settings)
        except PlanningError as e:
            failures.append(e)
    # report the most informative failure: collision beats reach beats ik
    order = {"collision": 0, "reach": 1, "ik": 2}
    best = min(failures, key=lambda e: order.get(e.reason, 3))
    raise PlanningError(f"{best} (tried {len(failures)} IK solution(s))", reason=best.reason)


def _plan_from(robot: RobotModel, checker: CollisionChecker, grasp: GraspPose, q_grasp: np.ndarray,
               q_start: np.ndarray, opening: float, width: float, s: PlannerSettings) -> GraspPlan:
    T_grasp = robot.fk(q_grasp)
    z_tcp = T_grasp[:3, 2].copy()

    checker.set_mode("grasp")
    hit = checker.first_collision(q_grasp, opening)
    if hit is not None:
        raise PlanningError(f"collision: at the grasp pose {hit[0]} hits {hit[1]}", reason="collision")

    # approach: walk back from the grasp along -z_tcp
    def approach_pose(d: float) -> np.ndarray:
        P = T_grasp.copy()
        P[:3, 3] -= d * z_tcp
        return P

    d_app, q_app, cause, why = _cartesian_line(robot, checker, q_grasp, approach_pose, s.approach_m,
                                               s.cart_step_m, opening, s.max_jump_rad)
    if d_app[-1] < s.min_approach_m - 1e-9:
        raise PlanningError(f"{cause}: the approach is only {d_app[-1] * 1000:.0f} mm long ({why})", reason=cause)
    approach_m = float(d_app[-1])
    q_pre = q_app[-1]

    # lift: straight up in base z, holding the target (ignored by the checks)
    checker.set_mode("carry")

    def lift_pose(h: float) -> np.ndarray:
        P = T_grasp.copy()
        P[2, 3] += h
        return P

    closed = max(min(width, robot.spec.gripper.stroke_m), 0.0)
    d_lift, q_lift, cause, why = _cartesian_line(robot, checker, q_grasp, lift_pose, s.lift_m, s.cart_step_m,
                                                 closed, s.max_jump_rad)
    if d_lift[-1] < s.min_lift_m - 1e-9:
        raise PlanningError(f"{cause}: the lift is only {d_lift[-1] * 1000:.0f} mm long ({why})", reason=cause)
    lift_m = float(d_lift[-1])

    # pre-grasp: joint-space move from the start (fingers open, everything counts)
    checker.set_mode("free")
    T_pre = approach_pose(approach_m)
    T_via = T_pre.copy()
    T_via[2, 3] += s.via_up_m
    pre_wps = _joint_move("pre-grasp", checker, robot, q_start, q_pre, opening, s, T_via)

    # retreat: back to the start, holding the object
    checker.set_mode("carry")
    T_ret_via = lift_pose(lift_m)
    T_ret_via[2, 3] += s.via_up_m
    ret_wps = _joint_move("retreat", checker, robot, q_lift[-1], q_start, closed, s, T_ret_via)

    # timing
    close_s = max(0.2, opening / robot.spec.gripper.speed_mps)
    segments = [
        _time_joint_move("pregrasp", pre_wps),
        time_path("approach", q_app[::-1], approach_m - d_app[::-1], path_vel=s.tcp_speed, path_acc=s.tcp_acc),
        dwell("close", q_grasp, close_s + s.settle_s),
        time_path("lift", q_lift, d_lift, path_vel=s.tcp_speed, path_acc=s.tcp_acc),
        dwell("hold", q_lift[-1], s.hold_s),
        _time_joint_move("retreat", ret_wps),
    ]
    t, q, qd, qdd, phases = sample_segments(segments)
    gripper = np.full(len(t), opening)
    t_close0 = phases["close"][0]
    in_close = (t >= t_close0) & (t < t_close0 + close_s)
    gripper[in_close] = opening * (1.0 - (t[in_close] - t_close0) / close_s)
    gripper[t >= t_close0 + close_s] = 0.0
    traj = JointTrajectory(t=t, q=q, qd=qd, qdd=qdd, gripper=gripper, phases=phases)
    return GraspPlan(trajectory=traj, q_grasp=q_grasp.copy(), T_base_tcp=T_grasp, width_m=opening,
                     approach_m=approach_m, lift_m=lift_m)
