"""Test-only grasp plans for the SAPIEN replay tests (independent of gflab.robot.planning).

``rm65_topdown_plan`` composes pre-grasp -> straight approach -> close -> straight lift for the real
RM65-B URDF, with Pinocchio damped-least-squares IK on the tcp frame along the Cartesian path and a
min-jerk time law, sampled at 100 Hz.
"""

from __future__ import annotations

import numpy as np

from gflab.geometry import make_T, rot_z
from gflab.types import GraspPlan, JointTrajectory

HZ = 100.0


def minjerk(s: np.ndarray) -> np.ndarray:
    """Min-jerk time law on [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def topdown_R(yaw: float) -> np.ndarray:
    """tcp rotation for a top-down grasp: z = -z_base (approach down), x = closing direction at ``yaw``."""
    return rot_z(yaw) @ np.diag([1.0, -1.0, -1.0])


def _assemble(segments: list[tuple[str, np.ndarray, np.ndarray]]) -> JointTrajectory:
    """Concatenate (phase, q (n, 6), gripper (n,)) segments sampled at HZ into a JointTrajectory."""
    qs, gs, phases, t0 = [], [], {}, 0.0
    for name, q, g in segments:
        n = len(q)
        phases[name] = (t0, t0 + n / HZ)
        qs.append(q)
        gs.append(g)
        t0 += n / HZ
    q = np.concatenate(qs)
    g = np.concatenate(gs)
    t = np.arange(len(q)) / HZ
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    return JointTrajectory(t=t, q=q, qd=qd, qdd=qdd, gripper=g, phases=phases)


def _segment(n: int) -> np.ndarray:
    return minjerk(np.arange(1, n + 1) / n)


class _IK:
    """Damped least-squares IK on the tcp frame of a URDF (Pinocchio)."""

    def __init__(self, urdf: str, tcp: str, arm_joints: tuple[str, ...]) -> None:
        import pinocchio as pin

        self.pin = pin
        self.model = pin.buildModelFromUrdf(urdf)
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(tcp)
        self.idx_q = [self.model.joints[self.model.getJointId(j)].idx_q for j in arm_joints]
        self.idx_v = [self.model.joints[self.model.getJointId(j)].idx_v for j in arm_joints]

    def solve(self, T_target: np.ndarray, q_arm0: np.ndarray, iters: int = 200) -> np.ndarray:
        pin = self.pin
        q = pin.neutral(self.model)
        q[self.idx_q] = q_arm0
        target = pin.SE3(T_target[:3, :3], T_target[:3, 3])
        for _ in range(iters):
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateFramePlacement(self.model, self.data, self.fid)
            err = pin.log6(self.data.oMf[self.fid].actInv(target)).vector
            if np.linalg.norm(err) < 1e-9:
                break
            J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL)[:, self.idx_v]
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), err)
            q[self.idx_q] += dq
        if np.linalg.norm(err) > 1e-6:
            raise RuntimeError(f"IK did not converge (|err| = {np.linalg.norm(err):.2e})")
        return q[self.idx_q].copy()

    def line(self, T0: np.ndarray, T1: np.ndarray, q0: np.ndarray, n: int) -> np.ndarray:
        """q (n, 6) along the straight tcp line T0 -> T1 (same rotation), min-jerk in time."""
        out, q = [], q0
        for s in _segment(n):
            T = T0.copy()
            T[:3, 3] = (1 - s) * T0[:3, 3] + s * T1[:3, 3]
            q = self.solve(T, q, iters=50)
            out.append(q)
        return np.array(out)


def _plan(T_grasp: np.ndarray, width: float, q_home: np.ndarray, ik_line, ik_solve, *, approach: float = 0.10,
          lift: float = 0.10, t_pre: float = 1.5, t_app: float = 1.0, t_close: float = 0.6,
          t_lift: float = 1.0) -> GraspPlan:
    T_pre = T_grasp.copy()
    T_pre[2, 3] += approach
    T_lift = T_grasp.copy()
    T_lift[2, 3] += lift
    q_pre = ik_solve(T_pre, q_home)
    n = int(t_pre * HZ)
    q_seg1 = q_home + _segment(n)[:, None] * (q_pre - q_home)
    q_seg2 = ik_line(T_pre, T_grasp, q_pre, int(t_app * HZ))
    q_grasp = q_seg2[-1]
    nc = int(t_close * HZ)
    q_seg3 = np.repeat(q_grasp[None], nc, axis=0)
    g_close = width * (1 - minjerk(np.arange(1, nc + 1) / (0.6 * nc)))
    q_seg4 = ik_line(T_grasp, T_lift, q_grasp, int(t_lift * HZ))
    traj = _assemble([
        ("pregrasp", q_seg1, np.full(n, width)),
        ("approach", q_seg2, np.full(len(q_seg2), width)),
        ("close", q_seg3, g_close),
        ("lift", q_seg4, np.zeros(len(q_seg4))),
    ])
    return GraspPlan(trajectory=traj, q_grasp=q_grasp, T_base_tcp=T_grasp, width_m=width, approach_m=approach,
                     lift_m=lift)


def rm65_topdown_plan(p_grasp: np.ndarray, yaw: float = 0.0, width: float = 0.06, **kw) -> GraspPlan:
    """A top-down grasp plan for the project's RM65-B URDF: tcp at ``p_grasp`` (base frame, m)."""
    from gflab.robot import rm65b as d

    ik = _IK(str(d.robot_urdf_path(visual=False)), d.TCP_LINK, d.ARM_JOINTS)
    T_grasp = make_T(topdown_R(yaw), p_grasp)
    return _plan(T_grasp, width, np.asarray(d.Q_HOME, float), ik.line, ik.solve, **kw)


def cube_vertices(size: float) -> np.ndarray:
    """(8, 3) corners of a cube of edge ``size`` centred at the origin."""
    h = size / 2.0
    return np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])


def replay_digest(result, objects) -> dict:
    """A JSON-able fingerprint of a replay: outcome, key figures (exact floats) and SHA-256 digests of the
    recorded trajectories and of every object's convex collision pieces (identical digests = bit-identical)."""
    import hashlib

    from gflab.sim.scene import convex_pieces

    def sha(*arrays) -> str:
        h = hashlib.sha256()
        for a in arrays:
            h.update(np.ascontiguousarray(a, np.float64).tobytes())
        return h.hexdigest()[:16]

    x, f = result.extra, result.frames
    return {
        "success": bool(result.success), "reason": result.reason, "object_id": result.object_id,
        "lift_height_m": float(result.lift_height_m), "gap_at_close_m": float(x["gap_at_close_m"]),
        "approach_contact": x["approach_contact"],
        "frames": sha(f.q, f.link_T, f.object_T, result.object_height, result.finger_gap),
        "shapes": {o.name: sha(*convex_pieces(o)) for o in objects},
    }
