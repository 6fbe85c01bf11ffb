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
from dataclasses import dataclass, replace
from typing import Any, Callable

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
    """Index of the object to grasp: the one flagged ``is_target``, else the one (not a static obstacle) whose convex
    hull is nearest the grasp tcp position (``T_base_tcp[:3, 3]``, base frame)."""
    flagged = [i for i, o in enumerate(objects) if o.is_target]
    if flagged:
        return flagged[0]
    p = np.asarray(T_base_tcp, float)[:3, 3]
    d = [np.inf if o.meta.get("static") else _signed_distance_to_hull(p, o.vertices_base()) for o in objects]
    if not np.isfinite(d).any():
        raise GflabError("replay_plan needs at least one object that is not a static obstacle")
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
            is tracked up to the end of its lift phase (with ``config.retreat``, to its end); ``plan.T_base_tcp``
            picks the target object.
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
        and the start of the close, m); ``static_unreached``: the objects simulated static because the robot cannot
        reach them (``config.static_beyond_m``, :mod:`gflab.sim.reach`).
    """
    if not objects:
        raise GflabError("replay_plan needs at least one object")
    if config.record_every < 1:
        raise GflabError(f"record_every must be >= 1, got {config.record_every}")
    checked = _checked_trajectory(plan.trajectory)
    wall0 = time.perf_counter()
    objects = _trial_objects(objects, config, seed)
    i_target = pick_target(objects, plan.T_base_tcp)
    if config.static_beyond_m is not None:  # what the robot cannot reach is simulated static (gflab.sim.reach)
        from gflab.sim.reach import freeze_unreached, swept_link_boxes

        until = None if config.retreat else plan_times(plan.trajectory)[1]
        objects = freeze_unreached(objects, i_target, swept_link_boxes(plan.trajectory, until),
                                   margin_m=config.static_beyond_m)
    trial = _Trial(plan, objects, i_target, checked, config, robot or SimRobot.default(), table_z, render,
                   image_every, image_size)
    trial.settle()
    for phase in (trial.approach, trial.close, trial.lift, trial.carry):
        if not phase():
            break
    return trial.measure(seed, wall0)


def _checked_trajectory(traj: JointTrajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t (N,), q (N, 6), qd (N, 6), gripper (N,)) of a trajectory, checked (qd from finite differences when the
    trajectory has none)."""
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
    return t_traj, q_traj, qd_traj, g_traj


def _trial_objects(objects: list[SimObject], config: ReplayConfig, seed: int) -> list[SimObject]:
    """The objects of one trial: each shifted and turned at random in the table plane when ``config.pose_noise_m``
    > 0 (std ``pose_noise_m`` in x and y, ``pose_noise_m / 0.05`` rad in yaw), with the trial's friction."""
    rng = np.random.default_rng(seed)
    if config.pose_noise_m > 0:
        noisy = []
        for o in objects:
            dx, dy = rng.normal(0.0, config.pose_noise_m, 2)
            yaw = rng.normal(0.0, config.pose_noise_m / 0.05)
            if o.meta.get("static"):  # a wall stays where it was seen (its draws are kept: the rest do not shift)
                noisy.append(o)
                continue
            c, s = np.cos(yaw), np.sin(yaw)
            D = make_T(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), [dx, dy, 0.0])
            Tn = o.T_base_object.copy()
            Tn[:3, :3] = D[:3, :3] @ Tn[:3, :3]
            Tn[:3, 3] += D[:3, 3]
            noisy.append(replace(o, T_base_object=Tn))
        objects = noisy
    if config.object_friction is not None:
        objects = [replace(o, friction=float(config.object_friction)) for o in objects]
    return objects


@dataclass(frozen=True)
class _Schedule:
    """Per physics step (S steps after the settle): the trajectory time ``t`` (S,) s, the arm's position and velocity
    targets (S, 6), the gripper leader's target (S,) m, and the step indices where the phases end."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    g: np.ndarray
    n_settle: int
    i_close_start: int
    i_close: int
    i_lift_end: int
    t_close_end: float
    t_lift_end: float


def _schedule(traj: JointTrajectory, checked: tuple[np.ndarray, ...], config: ReplayConfig,
              gripper_upper: float) -> _Schedule:
    """The targets of every physics step: the trajectory interpolated at the step times up to the end of the lift
    (with ``config.retreat``: of the trajectory), then ``config.hold_s`` held still; the gripper leader's target is
    half the opening within [0, ``gripper_upper``] m."""
    t_traj, q_traj, qd_traj, g_traj = checked
    dt = config.timestep
    t_close_end, t_lift_end = plan_times(traj)
    t_track_end = float(t_traj[-1]) if config.retreat else t_lift_end  # the verdict follows the retreat, or the lift
    n_track = int(np.floor(t_track_end / dt + 1e-9)) + 1
    t_steps = np.minimum(np.arange(n_track + int(round(config.hold_s / dt))) * dt, t_track_end)
    qd_des = _interp(t_steps, t_traj, qd_traj)
    qd_des[n_track:] = 0.0
    qd_des[t_steps >= t_traj[-1]] = 0.0
    g_des = np.clip(_interp(t_steps, t_traj, g_traj) / 2.0, 0.0, gripper_upper)
    i_close = min(int(round(t_close_end / dt)), len(t_steps) - 1)
    close = _phase(traj, "close", "grip", "grasp")
    if close is not None:
        i_close_start = int(round(close[0] / dt))
    else:
        closing = np.flatnonzero(g_des < g_des[0] - 1e-4)
        i_close_start = int(closing[0]) if len(closing) else i_close
    i_lift_end = min(max(int(np.floor(t_lift_end / dt + 1e-9)), i_close), len(t_steps) - 1)
    return _Schedule(t=t_steps, q=_interp(t_steps, t_traj, q_traj), qd=qd_des, g=g_des,
                     n_settle=int(round(config.settle_s / dt)), i_close_start=min(max(i_close_start, 0), i_close),
                     i_close=i_close, i_lift_end=i_lift_end, t_close_end=t_close_end, t_lift_end=t_lift_end)


class _Trial:
    """One replay in a fresh scene, run phase by phase; every phase steps the physics with the scheduled targets and
    records a frame every ``config.record_every`` steps. A phase returns False when the simulation became unstable
    (the trial then ends)."""

    def __init__(self, plan: GraspPlan, objects: list[SimObject], i_target: int, checked: tuple[np.ndarray, ...],
                 config: ReplayConfig, robot: SimRobot, table_z: float, render: bool, image_every: int,
                 image_size: tuple[int, int]) -> None:
        self.plan, self.objects, self.config, self.table_z = plan, objects, config, table_z
        self.render_error = None
        if render and not vulkan_available():
            render, self.render_error = False, "no Vulkan device"
        self.render, self.image_every = render, image_every
        _, q_traj, _, g_traj = checked
        self.sim = build_scene(objects, robot, q_traj[0], float(g_traj[0]), timestep=config.timestep,
                               table_z=table_z, render=render, camera_target=np.asarray(plan.T_base_tcp)[:3, 3],
                               image_size=image_size, grip_force_n=config.grip_force_n,
                               robot_friction=config.robot_friction)
        self.s = schedule = _schedule(plan.trajectory, checked, config, self.sim.gripper_upper)
        # the drive targets of every step as Python floats, once (the same values as float() of each entry)
        self._targets = list(zip(schedule.q.tolist(), schedule.qd.tolist(), schedule.g.tolist()))
        self.target_body = self.sim.object_bodies[i_target]
        self.target_name = objects[i_target].name
        self._link_names = frozenset(self.sim.link_names)
        self.arm_idx = [self.sim.joint_names.index(j.name) for j in self.sim.arm_joints]
        self.rec = _Recording(len(schedule.t), config.record_every, len(self.sim.links), len(self.sim.object_bodies),
                              len(self.sim.joint_names))
        self.pad_width_m = robot.pad_width_m
        self.unstable = False
        self.i_last = -1
        self.approach_contact: dict[str, Any] | None = None
        self.contacts_close: dict[str, set[str]] = {}
        self.gap_close = float("nan")
        self.T_tcp_grasp: np.ndarray | None = None
        self.p_com0 = self.p_com_close_start = np.zeros(3)

    # -- the phases, in order
    def settle(self) -> None:
        """The objects settle with the robot held at the first sample (not recorded)."""
        for _ in range(self.s.n_settle):
            self._drive(0)
            self.sim.scene.step()
        self.p_com0 = self.p_com_close_start = self._com()

    def approach(self) -> bool:
        """From the trajectory start to the start of the close; watches for the robot knocking the target."""
        def watch(i: int) -> None:
            if self.approach_contact is None and i % self.config.record_every == 0:
                link = self._robot_contact()
                if link is not None:
                    self.approach_contact = {"t": i * self.config.timestep, "link": link}
        return self._steps(0, self.s.i_close_start, watch)

    def close(self) -> bool:
        """The jaw closes; at its end the finger contacts, the jaw gap and the tcp pose are measured."""
        def measure(i: int) -> None:
            if i == self.s.i_close_start:
                self.p_com_close_start = self._com()
            if i == self.s.i_close:
                self.contacts_close = _finger_contacts(self.sim, self.config.contact_separation_m)
                self.gap_close = _finger_gap(self.sim, self.sim.robot.get_qpos())
                tcp = self.sim.tcp_link.entity_pose
                self.T_tcp_grasp = pq_wxyz_to_T(tcp.p, tcp.q)
        return self._steps(self.s.i_close_start, self.s.i_close + 1, measure)

    def lift(self) -> bool:
        """The lift, to the end of the plan's lift phase."""
        return self._steps(self.s.i_close + 1, self.s.i_lift_end + 1)

    def carry(self) -> bool:
        """With ``config.retreat``: the plan's hold and retreat, then the final hold; else the hold at the top."""
        return self._steps(self.s.i_lift_end + 1, len(self.s.t))

    def measure(self, seed: int, wall0: float) -> ReplayResult:
        """The evidence, the judge's verdict and the recorded frames."""
        return _result(self, seed, wall0)

    # -- one step
    def _steps(self, lo: int, hi: int, hook: Callable[[int], None] | None = None) -> bool:
        for i in range(lo, hi):
            self._drive(i)
            self.sim.scene.step()
            self.i_last = i
            if hook is not None:
                hook(i)
            if (i % self.config.record_every == 0 or i == len(self.s.t) - 1) and not self._record(i):
                self.unstable = True
                return False
        return True

    def _drive(self, i: int) -> None:
        art = self.sim.robot
        q, qd, g = self._targets[i]
        for k, j in enumerate(self.sim.arm_joints):
            j.set_drive_target(q[k])
            j.set_drive_velocity_target(qd[k])
        self.sim.gripper_joint.set_drive_target(g)
        art.set_qf(art.compute_passive_force(gravity=True, coriolis_and_centrifugal=True))

    def _record(self, i: int) -> bool:
        """Record frame ``i``; False when the state is unstable (non-finite, too fast, or sunk into the table)."""
        sim, qpos = self.sim, self.sim.robot.get_qpos()
        h = float(self._com()[2]) - float(self.p_com0[2])
        object_poses = [b.entity_pose for b in sim.object_bodies]
        self.rec.add(i * self.config.timestep, qpos, [lk.entity_pose for lk in sim.links], object_poses, h,
                     _finger_gap(sim, qpos), float(np.max(np.abs(qpos[self.arm_idx] - self.s.q[i]))))
        speed = float(np.linalg.norm(self.target_body.linear_velocity))
        sunk = min(float(pose.p[2]) for pose in object_poses) < self.table_z - self.config.max_sink_m
        if (not np.isfinite(h) or not np.all(np.isfinite(qpos)) or not np.isfinite(speed)
                or speed > self.config.max_speed_m_s or sunk):
            return False
        if self.render and sim.camera is not None and (self.rec.n - 1) % self.image_every == 0:
            sim.scene.update_render()
            sim.camera.take_picture()
            rgba = sim.camera.get_picture("Color")
            self.rec.images.append((np.clip(rgba[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8))
            self.rec.image_t.append(i * self.config.timestep)
        return True

    def com_in_tcp(self) -> tuple[tuple[float, float, float], float]:
        """The target's centre of mass in the tcp frame now (m) and the jaw opening now (m)."""
        tcp = self.sim.tcp_link.entity_pose
        T = pq_wxyz_to_T(tcp.p, tcp.q)
        c = T[:3, :3].T @ (self._com() - T[:3, 3])
        return (float(c[0]), float(c[1]), float(c[2])), _finger_gap(self.sim, self.sim.robot.get_qpos())

    def _com(self) -> np.ndarray:
        return np.asarray((self.target_body.entity_pose * self.target_body.cmass_local_pose).p, float)

    def _robot_contact(self) -> str | None:
        """The first (sorted) robot link touching the target now, or None."""
        hits, links, sep, target = [], self._link_names, self.config.contact_separation_m, self.target_body
        for c in self.sim.scene.get_contacts():
            b0, b1 = c.bodies  # SAPIEN hands back the same component objects: compare them, not their names
            if b0 is not target and b1 is not target:
                continue
            other = (b1 if b0 is target else b0).entity.name
            if other in links and any(pt.separation < sep for pt in c.points):
                hits.append(other)
        return min(hits) if hits else None


class _Recording:
    """Preallocated frames of a trial: time, joint positions, link and object poses, target height, jaw gap."""

    def __init__(self, n_steps: int, every: int, n_links: int, n_objects: int, n_joints: int) -> None:
        n = (n_steps + every - 1) // every + 1
        self.t, self.q, self.h, self.gap = np.zeros(n), np.zeros((n, n_joints)), np.zeros(n), np.zeros(n)
        self.lp, self.lq = np.zeros((n, n_links, 3)), np.zeros((n, n_links, 4))
        self.op, self.oq = np.zeros((n, n_objects, 3)), np.zeros((n, n_objects, 4))
        self.n, self.max_err = 0, 0.0
        self.images: list[np.ndarray] = []
        self.image_t: list[float] = []

    def add(self, t: float, qpos: np.ndarray, link_poses: list, object_poses: list, h: float, gap: float,
            err: float) -> None:
        r = self.n
        self.t[r], self.q[r], self.h[r], self.gap[r] = t, qpos, h, gap
        for k, pose in enumerate(link_poses):
            self.lp[r, k], self.lq[r, k] = pose.p, pose.q
        for k, pose in enumerate(object_poses):
            self.op[r, k], self.oq[r, k] = pose.p, pose.q
        self.max_err = max(self.max_err, err)
        self.n += 1


def _result(trial: _Trial, seed: int, wall0: float) -> ReplayResult:
    """Judge a finished trial and pack its frames and measurements (see :func:`replay_plan`)."""
    sim, rec, s, config, objects = trial.sim, trial.rec, trial.s, trial.config, trial.objects
    name, sep, r = trial.target_name, config.contact_separation_m, rec.n
    touching_close = trial.contacts_close.get(name, set())
    touching_end = _finger_contacts(sim, sep).get(name, set()) if not trial.unstable else set()
    com_tcp, gap_end = trial.com_in_tcp() if not trial.unstable else (None, float("nan"))
    jaw_holds = bool(trial.gap_close > config.min_grip_gap_m)  # NaN (never reached the close) -> False
    gripped_other = sorted(n for n, f in trial.contacts_close.items() if n != name and len(f) == 2
                           and n in {o.name for o in objects}) if jaw_holds else []
    lift = float(rec.h[r - 1]) if r else 0.0
    max_lift = float(np.nanmax(rec.h[:r])) if r else 0.0
    success, reason = judge_grasp(GraspEvidence(
        unstable=trial.unstable, lift_m=lift, max_lift_m=max_lift, touching_at_close=frozenset(touching_close),
        touching_at_end=frozenset(touching_end), gap_at_close_m=trial.gap_close,
        gripped_other=tuple(gripped_other), com_in_tcp_m=com_tcp, gap_at_end_m=gap_end,
        pad_half_width_m=trial.pad_width_m / 2), config)
    wall = time.perf_counter() - wall0
    link_T = _to_T(rec.lp[:r], rec.lq[:r])
    frames = ReplayFrames(
        t=rec.t[:r].copy(), q=rec.q[:r].copy(), joint_names=tuple(sim.joint_names),
        link_names=tuple(sim.link_names), link_T=link_T, object_names=tuple(o.name for o in objects),
        object_T=_to_T(rec.op[:r], rec.oq[:r]), tcp_T=link_T[:, sim.link_names.index(sim.tcp_link.name)].copy(),
        images=tuple(rec.images) if trial.render else (),
        image_t=np.asarray(rec.image_t if trial.render else [], float))
    T_grasp = trial.T_tcp_grasp
    tcp_err = (float(np.linalg.norm(T_grasp[:3, 3] - np.asarray(trial.plan.T_base_tcp)[:3, 3]))
               if T_grasp is not None else float("nan"))
    n_steps = s.n_settle + trial.i_last + 1
    extra: dict[str, Any] = {
        "steps": n_steps, "wall_s": wall, "steps_per_s": n_steps / max(wall, 1e-9),
        "max_lift_m": max_lift, "gap_at_close_m": trial.gap_close, "touching_at_close": sorted(touching_close),
        "touching_at_end": sorted(touching_end), "gripped_other_at_close": gripped_other,
        "object_mass_kg": float(trial.target_body.mass), "grip_force_n": sim.grip_force_n,
        "arm_tracking_err_max_rad": rec.max_err, "tcp_err_at_grasp_m": tcp_err,
        "phase_t": (s.t_close_end, s.t_lift_end), "t_verdict": float(s.t[-1]), "seed": seed,
        "timestep": config.timestep, "urdf": sim.info["urdf"], "object_masses_kg": sim.info["object_masses_kg"],
        "approach_contact": trial.approach_contact, "gap_at_end_m": gap_end,
        "com_in_tcp_at_end_m": None if com_tcp is None else [round(float(c), 5) for c in com_tcp],
        "target_shift_before_close_m": float(np.linalg.norm(trial.p_com_close_start - trial.p_com0)),
        "static_unreached": sorted(o.name for o in objects if o.meta.get("frozen")),
    }
    if trial.render_error:
        extra["render_error"] = trial.render_error
    return ReplayResult(success=success, lift_height_m=lift, t=rec.t[:r].copy(), object_height=rec.h[:r].copy(),
                        finger_gap=rec.gap[:r].copy(), reason=reason, object_id=name, frames=frames, extra=extra)


def _to_T(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """(…, 3) positions and (…, 4) wxyz quaternions to (…, 4, 4) transforms."""
    lead = p.shape[:-1]
    T = np.zeros((*lead, 4, 4))
    if p.size:
        T[..., :3, :3] = quat_wxyz_to_R(q_wxyz.reshape(-1, 4)).reshape(*lead, 3, 3)
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


__all__ = ["replay_plan", "pick_target", "plan_times"]
