"""Replay a :class:`gflab.types.GraspPlan` in a headless SAPIEN scene and judge the grasp.

The recipe (one fresh scene per trial, so a replay is deterministic):

1. build the scene (table plane z = 0, robot at the trajectory's first sample, objects), let the objects
   settle for ``settle_s`` with the robot held still;
2. track the trajectory up to the end of its ``lift`` phase: every physics step the arm drives get the
   position AND velocity targets interpolated at the sim time, plus gravity/Coriolis compensation through
   ``qf``; the gripper leader gets ``opening / 2`` (the follower is a ``<mimic>``); closing on an object
   saturates at the leader's force limit;
3. hold the last lift configuration for ``hold_s``;
4. the measurements (:class:`gflab.sim.judge.GraspEvidence`) go to :func:`gflab.sim.judge.judge_grasp`, which gives
   the verdict and its reason (the outcomes are listed there).

The retreat after the lift is not simulated (the verdict is taken at the end of the hold). The physics settings and
the success threshold are one :class:`gflab.sim.judge.ReplayConfig`.

The target is the object flagged ``is_target``, else the object whose convex hull is nearest the plan's
grasp pose ``plan.T_base_tcp``.

Determinism: the same plan, objects and seed give bit-identical results in any process (the scene is built fresh;
PhysX runs on the calling thread: SAPIEN's default ``cpu_workers=0``; convex decompositions are seeded and cached,
see :func:`gflab.sim.scene.convex_pieces`). A grasp whose approach knocks the target is chaotic, though: inputs that
differ by micrometres (e.g. a grasp pose from a slightly different table plane) can end differently.
``extra["approach_contact"]`` and ``extra["target_shift_before_close_m"]`` flag such plans.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from gflab.errors import GflabError
from gflab.geometry import make_T, pq_wxyz_to_T, quat_wxyz_to_R
from gflab.sim.judge import GraspEvidence, ReplayConfig, judge_grasp
from gflab.sim.objects import SimObject
from gflab.sim.scene import SimRobot, SimScene, build_scene, vulkan_available
from gflab.types import GraspPlan, JointTrajectory, ReplayFrames, ReplayResult


def _phase(traj: JointTrajectory, *keys: str) -> tuple[float, float] | None:
    """The first phase whose name contains one of ``keys`` (names starting with "pre" excluded)."""
    for name, span in traj.phases.items():
        low = name.lower()
        if not low.startswith("pre") and any(k in low for k in keys):
            return float(span[0]), float(span[1])
    return None


def plan_times(traj: JointTrajectory) -> tuple[float, float]:
    """(t_close_end, t_lift_end) in trajectory seconds.

    From the phases named like ``close``/``grip``/``grasp`` (not ``pregrasp``) and ``lift``; without a
    close phase, the close ends when the gripper command first reaches its minimum (or when the lift
    starts, if later); without a lift phase, the lift ends with the trajectory.
    """
    lift = _phase(traj, "lift")
    t_lift_end = lift[1] if lift else traj.duration
    close = _phase(traj, "close", "grip", "grasp")
    if close:
        t_close_end = close[1]
    else:
        g = np.asarray(traj.gripper, float)
        i_min = int(np.flatnonzero(g <= g.min() + 1e-6)[0]) if len(g) else 0
        t_close_end = float(traj.t[i_min]) if len(g) else 0.0
        if lift:
            t_close_end = max(t_close_end, lift[0])
    if lift and close and lift[0] < t_close_end:
        t_close_end = lift[0]
    return t_close_end, min(t_lift_end, traj.duration)


def _signed_distance_to_hull(p: np.ndarray, pts: np.ndarray) -> float:
    """Signed distance (m, < 0 inside; outside: a lower bound via the hull facets' planes) of p to conv(pts)."""
    from scipy.spatial import ConvexHull

    h = ConvexHull(pts)
    return float(np.max(h.equations[:, :3] @ p + h.equations[:, 3]))


def pick_target(objects: list[SimObject], T_base_tcp: np.ndarray) -> int:
    """Index of the object to grasp: the one flagged ``is_target``, else the one whose convex hull is nearest
    the grasp tcp position (``T_base_tcp[:3, 3]``, base frame)."""
    flagged = [i for i, o in enumerate(objects) if o.is_target]
    if flagged:
        return flagged[0]
    p = np.asarray(T_base_tcp, float)[:3, 3]
    d = [_signed_distance_to_hull(p, o.vertices_base()) for o in objects]
    return int(np.argmin(d))


def _finger_contacts(sim: SimScene, separation_m: float) -> dict[str, set[str]]:
    """Entity name -> the finger links touching it now (contact points closer than ``separation_m``)."""
    fingers = {lk.name for lk in sim.finger_links}
    out: dict[str, set[str]] = {}
    for c in sim.scene.get_contacts():
        a, b = c.bodies[0].entity.name, c.bodies[1].entity.name
        if (a in fingers) == (b in fingers):
            continue
        finger, other = (a, b) if a in fingers else (b, a)
        if any(pt.separation < separation_m for pt in c.points):
            out.setdefault(other, set()).add(finger)
    return out


def _finger_gap(sim: SimScene, qpos: np.ndarray) -> float:
    """Jaw opening (m): the sum of both fingers' travel (2× the leader when there is no follower)."""
    gl = float(qpos[sim.joint_names.index(sim.gripper_joint.name)])
    gr = float(qpos[sim.joint_names.index(sim.follower_joint.name)]) if sim.follower_joint is not None else gl
    return gl + gr


def _interp(t_query: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Linear interpolation of samples y (N,) or (N, k) at t_query (S,), clamped at the ends."""
    y = np.asarray(y, float)
    if y.ndim == 1:
        return np.interp(t_query, t, y)
    return np.stack([np.interp(t_query, t, y[:, k]) for k in range(y.shape[1])], axis=1)


def replay_plan(plan: GraspPlan, objects: list[SimObject], *, config: ReplayConfig = ReplayConfig(), seed: int = 0,
                render: bool = False, robot: SimRobot | None = None, table_z: float = 0.0,
                image_every: int = 10, image_size: tuple[int, int] = (160, 120)) -> ReplayResult:
    """Simulate a grasp plan and say whether the object was lifted and held.

    Args:
        plan: the planned grasp; ``plan.trajectory`` (100 Hz samples, q (N, 6) rad, gripper (N,) opening m)
            is tracked up to the end of its lift phase; ``plan.T_base_tcp`` picks the target object.
        objects: bodies on the table (base frame; the table top is z = ``table_z``).
        config: physics settings and the success threshold (:class:`gflab.sim.judge.ReplayConfig`).
        seed: seeds the object pose perturbation (only used when ``config.pose_noise_m`` > 0); the same seed
            gives bit-identical results.
        render: also render RGB frames (uint8, ``image_size``) every ``image_every`` records into
            ``frames.images`` when a Vulkan device exists (``extra["render_error"]`` says why not).
        robot: URDF and joint names (default: :meth:`SimRobot.default`, the robot declaration).

    Returns:
        ReplayResult: ``t`` (M,) trajectory time of the recorded frames (0 = trajectory start), the
        target's centre-of-mass height gain ``object_height`` (M,) m, ``finger_gap`` (M,) m, the recorded poses
        ``frames`` (:class:`gflab.types.ReplayFrames`). ``extra``: scalars ``steps``,
        ``wall_s``, ``steps_per_s``, ``max_lift_m``, ``gap_at_close_m``, ``touching_at_close``,
        ``touching_at_end``, ``object_mass_kg``, ``grip_force_n``, ``arm_tracking_err_max_rad``,
        ``tcp_err_at_grasp_m``, ``phase_t`` (t_close_end, t_lift_end); ``approach_contact`` (None, or
        ``{"t": s, "link": name}``: the first robot link found touching the target, checked every
        ``record_every`` steps, before the close starts — the approach knocked it) and
        ``target_shift_before_close_m`` (how far the target's centre of mass moved between the trajectory start
        and the start of the close, m).
    """
    if not objects:
        raise GflabError("replay_plan needs at least one object")
    timestep, hold_s, settle_s = config.timestep, config.hold_s, config.settle_s
    record_every, pose_noise_m, sep = config.record_every, config.pose_noise_m, config.contact_separation_m
    if record_every < 1:
        raise GflabError(f"record_every must be >= 1, got {record_every}")
    traj = plan.trajectory
    t_traj = np.asarray(traj.t, float)
    q_traj = np.asarray(traj.q, float)
    if t_traj.ndim != 1 or len(t_traj) < 2 or q_traj.shape != (len(t_traj), 6):
        raise GflabError(f"trajectory must have t (N>=2,) and q (N, 6), got {t_traj.shape} and {q_traj.shape}")
    if not (np.all(np.isfinite(q_traj)) and np.all(np.diff(t_traj) > 0)):
        raise GflabError("trajectory has non-finite joint positions or non-increasing times")
    qd_traj = np.asarray(traj.qd, float) if np.shape(traj.qd) == q_traj.shape else np.gradient(q_traj, t_traj, axis=0)
    g_traj = np.asarray(traj.gripper, float)
    if g_traj.shape != t_traj.shape:
        raise GflabError(f"trajectory gripper must be (N,) = {t_traj.shape}, got {g_traj.shape}")
    robot = robot or SimRobot.default()

    wall0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    if pose_noise_m > 0:
        noisy = []
        for o in objects:
            dx, dy = rng.normal(0.0, pose_noise_m, 2)
            yaw = rng.normal(0.0, pose_noise_m / 0.05)
            c, s = np.cos(yaw), np.sin(yaw)
            D = make_T(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), [dx, dy, 0.0])
            Tn = o.T_base_object.copy()
            Tn[:3, :3] = D[:3, :3] @ Tn[:3, :3]
            Tn[:3, 3] += D[:3, 3]
            noisy.append(_replace_pose(o, Tn))
        objects = noisy
    if config.object_friction is not None:
        objects = [replace(o, friction=float(config.object_friction)) for o in objects]
    i_target = pick_target(objects, plan.T_base_tcp)

    render_error = None
    if render and not vulkan_available():
        render, render_error = False, "no Vulkan device"
    sim = build_scene(objects, robot, q_traj[0], float(g_traj[0]), timestep=timestep, table_z=table_z,
                      render=render, camera_target=np.asarray(plan.T_base_tcp)[:3, 3],
                      image_size=image_size, grip_force_n=config.grip_force_n, robot_friction=config.robot_friction)
    scene, art = sim.scene, sim.robot
    target_body = sim.object_bodies[i_target]
    target_name = objects[i_target].name

    t_close_end, t_lift_end = plan_times(traj)
    t_track_end = float(t_traj[-1]) if config.retreat else t_lift_end  # the verdict follows the retreat, or the lift
    n_settle = int(round(settle_s / timestep))
    n_track = int(np.floor(t_track_end / timestep + 1e-9)) + 1
    n_hold = int(round(hold_s / timestep))
    t_steps = np.minimum(np.arange(n_track + n_hold) * timestep, t_track_end)  # trajectory time per step
    q_des = _interp(t_steps, t_traj, q_traj)
    qd_des = _interp(t_steps, t_traj, qd_traj)
    qd_des[n_track:] = 0.0
    qd_des[t_steps >= t_traj[-1]] = 0.0
    upper = sim.gripper_upper
    g_des = np.clip(_interp(t_steps, t_traj, g_traj) / 2.0, 0.0, upper)
    i_close = min(int(round(t_close_end / timestep)), len(t_steps) - 1)
    i_grasp_tcp = i_close
    close = _phase(traj, "close", "grip", "grasp")
    if close is not None:
        i_close_start = int(round(close[0] / timestep))
    else:
        closing = np.flatnonzero(g_des < g_des[0] - 1e-4)
        i_close_start = int(closing[0]) if len(closing) else i_close
    i_close_start = min(max(i_close_start, 0), i_close)
    robot_links = set(sim.link_names)

    arm = sim.arm_joints
    grip = sim.gripper_joint
    arm_idx = [sim.joint_names.index(j.name) for j in arm]

    def drive(i: int) -> None:
        for k, j in enumerate(arm):
            j.set_drive_target(float(q_des[i, k]))
            j.set_drive_velocity_target(float(qd_des[i, k]))
        grip.set_drive_target(float(g_des[i]))
        art.set_qf(art.compute_passive_force(gravity=True, coriolis_and_centrifugal=True))

    # settle with the robot held at the first sample
    for _ in range(n_settle):
        drive(0)
        scene.step()

    def com() -> np.ndarray:
        return np.asarray((target_body.entity_pose * target_body.cmass_local_pose).p, float)

    def com_z() -> float:
        return float(com()[2])

    def robot_contact() -> str | None:
        """The first (sorted) robot link touching the target now, or None."""
        hits = []
        for c in scene.get_contacts():
            a, b = c.bodies[0].entity.name, c.bodies[1].entity.name
            if target_name in (a, b):
                other = b if a == target_name else a
                if other in robot_links and any(pt.separation < sep for pt in c.points):
                    hits.append(other)
        return min(hits) if hits else None

    p_com0 = com()
    z0 = float(p_com0[2])
    p_com_close_start = p_com0
    approach_contact: dict[str, Any] | None = None
    n_rec = (len(t_steps) + record_every - 1) // record_every + 1
    L, K = len(sim.links), len(sim.object_bodies)
    rec_t = np.zeros(n_rec)
    rec_q = np.zeros((n_rec, len(sim.joint_names)))
    rec_lp = np.zeros((n_rec, L, 3))
    rec_lq = np.zeros((n_rec, L, 4))
    rec_op = np.zeros((n_rec, K, 3))
    rec_oq = np.zeros((n_rec, K, 4))
    rec_h = np.zeros(n_rec)
    rec_gap = np.zeros(n_rec)
    images: list[np.ndarray] = []
    image_t: list[float] = []
    max_err = 0.0
    contacts_close: dict[str, set[str]] = {}
    gap_close = float("nan")
    T_tcp_grasp = None
    unstable = False
    r = 0
    for i in range(len(t_steps)):
        drive(i)
        scene.step()
        qpos = art.get_qpos()
        if i < i_close_start and approach_contact is None and i % record_every == 0:
            link = robot_contact()
            if link is not None:
                approach_contact = {"t": i * timestep, "link": link}
        if i == i_close_start:
            p_com_close_start = com()
        if i == i_close:
            contacts_close = _finger_contacts(sim, sep)
            gap_close = _finger_gap(sim, qpos)
        if i == i_grasp_tcp:
            T_tcp_grasp = pq_wxyz_to_T(sim.tcp_link.entity_pose.p, sim.tcp_link.entity_pose.q)
        if i % record_every == 0 or i == len(t_steps) - 1:
            rec_t[r] = i * timestep
            rec_q[r] = qpos
            for k, lk in enumerate(sim.links):
                pose = lk.entity_pose
                rec_lp[r, k], rec_lq[r, k] = pose.p, pose.q
            for k, b in enumerate(sim.object_bodies):
                pose = b.entity_pose
                rec_op[r, k], rec_oq[r, k] = pose.p, pose.q
            rec_h[r] = com_z() - z0
            rec_gap[r] = _finger_gap(sim, qpos)
            max_err = max(max_err, float(np.max(np.abs(qpos[arm_idx] - q_des[i]))))
            speed = float(np.linalg.norm(target_body.linear_velocity))
            sunk = min(float(b.entity_pose.p[2]) for b in sim.object_bodies) < table_z - config.max_sink_m
            if (not np.isfinite(rec_h[r]) or not np.all(np.isfinite(qpos)) or not np.isfinite(speed)
                    or speed > config.max_speed_m_s or sunk):
                unstable = True
                r += 1
                break
            if render and sim.camera is not None and r % image_every == 0:
                scene.update_render()
                sim.camera.take_picture()
                rgba = sim.camera.get_picture("Color")
                images.append((np.clip(rgba[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8))
                image_t.append(i * timestep)
            r += 1
    n_steps_total = n_settle + i + 1
    rec = slice(0, r)
    touching_close = contacts_close.get(target_name, set())
    touching_end = _finger_contacts(sim, sep).get(target_name, set()) if not unstable else set()
    jaw_holds = bool(gap_close > config.min_grip_gap_m)  # NaN (never reached the close) -> False
    gripped_other = sorted(n for n, f in contacts_close.items() if n != target_name and len(f) == 2
                           and n in {o.name for o in objects}) if jaw_holds else []
    lift = float(rec_h[r - 1]) if r else 0.0
    max_lift = float(np.nanmax(rec_h[rec])) if r else 0.0
    success, reason = judge_grasp(GraspEvidence(
        unstable=unstable, lift_m=lift, max_lift_m=max_lift, touching_at_close=frozenset(touching_close),
        touching_at_end=frozenset(touching_end), gap_at_close_m=gap_close, gripped_other=tuple(gripped_other)), config)

    wall = time.perf_counter() - wall0
    link_T = _to_T(rec_lp[rec], rec_lq[rec])
    tcp_k = sim.link_names.index(sim.tcp_link.name)
    frames = ReplayFrames(
        t=rec_t[rec].copy(), q=rec_q[rec].copy(), joint_names=tuple(sim.joint_names),
        link_names=tuple(sim.link_names), link_T=link_T, object_names=tuple(o.name for o in objects),
        object_T=_to_T(rec_op[rec], rec_oq[rec]), tcp_T=link_T[:, tcp_k].copy(),
        images=tuple(images) if render else (), image_t=np.asarray(image_t if render else [], float))
    tcp_err = (float(np.linalg.norm(T_tcp_grasp[:3, 3] - np.asarray(plan.T_base_tcp)[:3, 3]))
               if T_tcp_grasp is not None else float("nan"))
    extra: dict[str, Any] = {
        "steps": n_steps_total, "wall_s": wall, "steps_per_s": n_steps_total / max(wall, 1e-9),
        "max_lift_m": max_lift, "gap_at_close_m": gap_close, "touching_at_close": sorted(touching_close),
        "touching_at_end": sorted(touching_end), "gripped_other_at_close": gripped_other, "object_mass_kg": float(target_body.mass),
        "grip_force_n": sim.grip_force_n, "arm_tracking_err_max_rad": max_err, "tcp_err_at_grasp_m": tcp_err,
        "phase_t": (t_close_end, t_lift_end), "t_verdict": float(t_steps[-1]), "seed": seed, "timestep": timestep, "urdf": sim.info["urdf"],
        "object_masses_kg": sim.info["object_masses_kg"], "approach_contact": approach_contact,
        "target_shift_before_close_m": float(np.linalg.norm(p_com_close_start - p_com0)),
    }
    if render_error:
        extra["render_error"] = render_error
    return ReplayResult(success=success, lift_height_m=lift, t=rec_t[rec].copy(), object_height=rec_h[rec].copy(),
                        finger_gap=rec_gap[rec].copy(), reason=reason, object_id=target_name, frames=frames,
                        extra=extra)


def _to_T(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """(…, 3) positions and (…, 4) wxyz quaternions to (…, 4, 4) transforms."""
    lead = p.shape[:-1]
    T = np.zeros((*lead, 4, 4))
    if p.size:
        T[..., :3, :3] = quat_wxyz_to_R(q_wxyz.reshape(-1, 4)).reshape(*lead, 3, 3)
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def _replace_pose(o: SimObject, T: np.ndarray) -> SimObject:
    from dataclasses import replace

    return replace(o, T_base_object=T)


__all__ = ["replay_plan", "pick_target", "plan_times"]
