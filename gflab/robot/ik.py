"""Damped-least-squares inverse kinematics of the RM65-B tcp (Pinocchio), with joint limits and seeds.

The pose error is ``log6(T_base_tcp(q)^-1 · T_target)`` (a twist in the tcp frame; metres and rad),
the update ``dq = Jᵀ (J Jᵀ + λ² I)^-1 e`` with the LOCAL tcp Jacobian, clipped to the joint limits.
Several seeds are tried (the reference configuration first); among the converged solutions the one
closest to the reference wins. The gripper is symmetric under a rotation by pi about the tcp z axis,
which lies on the joint-6 axis, so every solution also yields its twin ``q6 ± pi`` (and ``q6 ± 2 pi``,
joint 6 spans ±6.28 rad): these are added as candidates before choosing the closest.
"""

from __future__ import annotations

import math

import numpy as np

from gflab.errors import IKError
from gflab.robot.kinematics import RobotModel, get_robot



def _solve_from(robot: RobotModel, T_target, q0: np.ndarray, max_iter: int, tol_pos: float, tol_rot: float,
                damping: float, max_step: float) -> tuple[np.ndarray, float, float]:
    """One DLS run from q0; returns (q, position error m, rotation error rad)."""
    import pinocchio as pin

    q = np.clip(np.asarray(q0, float).copy(), robot.q_lower, robot.q_upper)
    lam2 = damping * damping
    eye6 = np.eye(6)
    ep = er = math.inf
    for _ in range(max_iter):
        T_cur, J = robot.fk_tcp_and_jacobian(q)
        e = pin.log6(T_cur.actInv(T_target)).vector
        ep = float(np.linalg.norm(e[:3]))
        er = float(np.linalg.norm(e[3:]))
        if ep < tol_pos and er < tol_rot:
            break
        dq = J.T @ np.linalg.solve(J @ J.T + lam2 * eye6, e)
        n = float(np.max(np.abs(dq)))
        if n > max_step:
            dq *= max_step / n
        q = np.clip(q + dq, robot.q_lower, robot.q_upper)
    return q, ep, er


def symmetric_twins(q: np.ndarray, robot: RobotModel | None = None) -> list[np.ndarray]:
    """``q`` and its copies with joint 6 shifted by ±pi, ±2 pi that stay within the limits.

    A shift by pi turns the gripper by 180° about the tcp z axis (the same grasp for a parallel jaw);
    a shift by 2 pi gives the identical pose.
    """
    robot = robot or get_robot()
    out = []
    for k in (0, -1, 1, -2, 2):
        qq = np.asarray(q, float).copy()
        qq[5] += k * math.pi
        if robot.within_limits(qq):
            out.append(qq)
    return out


def solve_ik(
    T_base_tcp: np.ndarray,
    q_ref: np.ndarray | None = None,
    *,
    seeds: np.ndarray | None = None,
    use_symmetry: bool = True,
    max_iter: int = 60,
    tol_pos: float = 1e-5,
    tol_rot: float = 1e-5,
    damping: float = 1e-3,
    max_step: float = 0.5,
    weights: np.ndarray | None = None,
    robot: RobotModel | None = None,
    all_solutions: bool = False,
) -> np.ndarray | list[np.ndarray]:
    """Arm configuration (6,) rad putting the tcp at ``T_base_tcp`` (4×4, base frame), closest to ``q_ref``.

    Args:
        T_base_tcp: target tcp pose.
        q_ref: current configuration (6,); first seed and the reference for "closest" (default Q_HOME).
        seeds: extra seeds (K, 6); default a few fixed configurations of the usual branches.
        use_symmetry: also accept the gripper's 180°-rotated twin (joint 6 ± pi).
        max_iter, tol_pos (m), tol_rot (rad), damping (λ), max_step (rad per iteration): solver settings.
        weights: (6,) joint weights of the distance to ``q_ref`` (default 1).
        all_solutions: return every distinct solution, sorted by distance, instead of the closest.

    Raises:
        IKError: no seed converged; ``residual`` is the best position error (m) + rotation error (rad).
    """
    import pinocchio as pin

    robot = robot or get_robot()
    q_ref = np.asarray(robot.spec.q_home if q_ref is None else q_ref, float)
    T = pin.SE3(np.asarray(T_base_tcp, float))
    if seeds is None:
        extra = np.array(robot.spec.ik_seeds, float).reshape(-1, robot.spec.dof)
        extra[:, 0] = np.clip(math.atan2(T.translation[1], T.translation[0]), robot.q_lower[0], robot.q_upper[0])
    else:
        extra = np.asarray(seeds, float).reshape(-1, 6)
    w = np.ones(6) if weights is None else np.asarray(weights, float)
    sols: list[np.ndarray] = []
    best = math.inf
    for seed in np.vstack([q_ref[None], extra]):
        q, ep, er = _solve_from(robot, T, seed, max_iter, tol_pos, tol_rot, damping, max_step)
        if ep < tol_pos and er < tol_rot:
            cands = symmetric_twins(q, robot) if use_symmetry else [q]
            for c in cands:
                if not any(np.allclose(c, s, atol=1e-4) for s in sols):
                    sols.append(c)
        else:
            best = min(best, ep + er)
    if not sols:
        p = T.translation
        raise IKError(
            f"IK: no solution for the tcp at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m (base frame); "
            f"best residual {best:.2e} (m + rad)", residual=best)
    sols.sort(key=lambda s: float(np.sum(w * np.abs(s - q_ref))))
    return sols if all_solutions else sols[0]


def ik_step_track(robot: RobotModel, T_base_tcp: np.ndarray, q_prev: np.ndarray, *, max_iter: int = 20,
                  tol_pos: float = 1e-5, tol_rot: float = 1e-5, damping: float = 1e-3,
                  max_step: float = 0.2) -> tuple[np.ndarray, bool]:
    """Warm-started IK for a pose close to the previous one (Cartesian paths): (q, converged)."""
    import pinocchio as pin

    q, ep, er = _solve_from(robot, pin.SE3(np.asarray(T_base_tcp, float)), q_prev, max_iter, tol_pos, tol_rot,
                            damping, max_step)
    return q, bool(ep < tol_pos and er < tol_rot)
