"""Time parametrisation of geometric joint paths with TOPP-RA, and 100 Hz sampling.

Each motion segment is a joint path ``q(s)`` (a cubic spline through waypoints, ``s`` its parameter)
timed from rest to rest by TOPP-RA under the joint velocity and acceleration limits
(:data:`~gflab.robot.rm65b.V_MAX`, :data:`~gflab.robot.rm65b.A_MAX`, each scaled by a
small safety factor because constraints are enforced at grid points only), with the
``ParametrizeConstAccel`` parametriser (the spline parametriser overshoots the acceleration limits).
Each timed segment is then checked at 400 Hz against the full limits; where the path bends between
grid points and a limit is exceeded, it is retimed with proportionally tighter limits and a denser grid.
Cartesian segments are parametrised by arc length (metres) and may also bound the tcp's path speed
and acceleration: the path gets ``s`` itself as a seventh coordinate with those limits, so TOPP-RA
treats it like a joint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gflab.errors import PlanningError

#: Fractions of the limits handed to TOPP-RA (constraints hold exactly at grid points only).
VEL_SAFETY = 0.98
ACC_SAFETY = 0.96
#: Trajectory sample rate, Hz.
SAMPLE_HZ = 100.0
#: Rate at which each timed segment is checked against the full limits (retimed tighter if exceeded), Hz.
CHECK_HZ = 400.0


@dataclass
class Segment:
    """One timed motion (or a dwell when ``traj`` is None).

    Attributes:
        name: phase name.
        duration: seconds.
        traj: TOPP-RA output trajectory of the (augmented) path, or None for a dwell.
        q_hold: (6,) configuration of a dwell.
        ndof: arm joints in the trajectory output (the first 6 coordinates).
    """

    name: str
    duration: float
    traj: object | None = None
    q_hold: np.ndarray | None = None

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (len(t), 6), at times t in [0, duration] from the segment start."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        if self.traj is None:
            q = np.repeat(np.asarray(self.q_hold, float)[None], len(t), axis=0)
            return q, np.zeros_like(q), np.zeros_like(q)
        q, qd, qdd = evaluate(self.traj, t)
        return q[:, :6], qd[:, :6], qdd[:, :6]


def evaluate(traj, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, qd, qdd), each (len(t), D), of a TOPP-RA ``ParametrizeConstAccel`` trajectory at times t.

    Vectorised version of ``traj(t, order)`` (whose evaluation loops in Python): within grid interval i
    the path speed is ``sd = v_i + u_i dt`` and ``s = s_i + v_i dt + u_i dt² / 2``.
    """
    t = np.asarray(t, float)
    ts, us, vs, ss, path = traj._ts, traj._us, traj._velocities, traj._ss, traj._path
    idx = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(us) - 1)
    dt = t - ts[idx]
    u = us[idx]
    sd = vs[idx] + dt * u
    s = np.clip(ss[idx] + dt * vs[idx] + 0.5 * dt * dt * u, ss[0], ss[-1])
    d1 = path(s, 1)
    return path(s), d1 * sd[:, None], path(s, 2) * (sd * sd)[:, None] + d1 * u[:, None]


def make_path(qs: np.ndarray, ss: np.ndarray | None = None):
    """A ``toppra.SplineInterpolator`` through waypoints (M, D) at parameters ``ss`` (M,) (default 0..1)."""
    from gflab.robot.toppra_loader import toppra as ta

    qs = np.asarray(qs, float)
    if ss is None:
        ss = np.linspace(0.0, 1.0, len(qs))
    return ta.SplineInterpolator(np.asarray(ss, float), qs)


def time_path(
    name: str,
    qs: np.ndarray,
    ss: np.ndarray | None = None,
    *,
    path_vel: float | None = None,
    path_acc: float | None = None,
    v_max: np.ndarray | None = None,
    a_max: np.ndarray | None = None,
    n_grid: int | None = None,
) -> Segment:
    """Time a joint path through waypoints ``qs`` (M, 6) from rest to rest with TOPP-RA.

    Args:
        name: phase name.
        qs: waypoints (M, 6), rad; M ≥ 2.
        ss: path parameters (M,) increasing (e.g. Cartesian arc length in metres); default 0..1.
        path_vel, path_acc: optional bounds on ds/dt and d²s/dt² (e.g. tcp speed m/s for arc length).
        v_max, a_max: (6,) joint limits, rad/s and rad/s² (default: the robot declaration's).
        n_grid: TOPP-RA grid points (default from the path length).

    Raises:
        PlanningError: TOPP-RA found no feasible parametrisation (reason "ik").
    """
    from gflab.robot.toppra_loader import toppra as ta

    qs = np.asarray(qs, float)
    ss = np.linspace(0.0, 1.0, len(qs)) if ss is None else np.asarray(ss, float)
    if v_max is None or a_max is None:
        from gflab.robot.spec import robot_spec

        spec = robot_spec()
        v_max = spec.v_max if v_max is None else v_max
        a_max = spec.a_max if a_max is None else a_max
    vlim = np.asarray(v_max, float) * VEL_SAFETY
    alim = np.asarray(a_max, float) * ACC_SAFETY
    if path_vel is not None or path_acc is not None:
        qs = np.hstack([qs, ss[:, None]])
        vlim = np.append(vlim, path_vel if path_vel is not None else 1e6)
        alim = np.append(alim, path_acc if path_acc is not None else 1e6)
    if np.max(np.abs(qs[-1] - qs[0])) < 1e-9 and len(qs) == 2:
        return Segment(name, 0.0, None, qs[0, :6].copy())
    path = ta.SplineInterpolator(ss, qs)
    if n_grid is None:
        span = float(np.max(np.abs(np.diff(qs[:, :6], axis=0)).sum(axis=0)))
        n_grid = int(np.clip(20 + 40 * span, 30, 120))
        n_grid = max(n_grid, 3 * (len(qs) - 1) + 1)  # dense waypoints: several grid points per interval
    # TOPP-RA enforces the limits at grid points; check between them and retime tighter if needed
    scale = 1.0
    traj = None
    for _attempt in range(4):
        traj = _toppra(path, ss, vlim * scale, alim * scale, n_grid)
        if traj is None:
            raise PlanningError(f"TOPP-RA found no feasible timing for the {name} segment", reason="ik")
        t_chk = np.linspace(0.0, traj.duration, max(50, int(traj.duration * CHECK_HZ)))
        _, qd_chk, qdd_chk = evaluate(traj, t_chk)
        excess = max(float(np.max(np.abs(qd_chk) / (vlim / VEL_SAFETY))),
                     float(np.max(np.abs(qdd_chk) / (alim / ACC_SAFETY))))
        if excess <= 1.0:
            break
        scale *= 0.98 / excess
        n_grid = int(n_grid * 1.5)
    return Segment(name, float(traj.duration), traj)


def _toppra(path, ss: np.ndarray, vlim: np.ndarray, alim: np.ndarray, n_grid: int):
    """One TOPP-RA run (ParametrizeConstAccel) from rest to rest; None when infeasible."""
    from gflab.robot.toppra_loader import toppra

    algo, constraint = toppra.algorithm, toppra.constraint
    grid = np.linspace(ss[0], ss[-1], n_grid)
    pc_vel = constraint.JointVelocityConstraint(np.stack([-vlim, vlim], axis=1))
    pc_acc = constraint.JointAccelerationConstraint(np.stack([-alim, alim], axis=1),
                                                    discretization_scheme=constraint.DiscretizationType.Interpolation)
    inst = algo.TOPPRA([pc_vel, pc_acc], path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0.0, 0.0)


def dwell(name: str, q: np.ndarray, duration: float) -> Segment:
    """A segment holding the (6,) configuration for ``duration`` seconds."""
    return Segment(name, float(duration), None, np.asarray(q, float).copy())


def sample_segments(segments: list[Segment], rate_hz: float = SAMPLE_HZ
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, tuple[float, float]]]:
    """Concatenate rest-to-rest segments and sample them at ``rate_hz``.

    Returns (t (N,), q (N, 6), qd (N, 6), qdd (N, 6), phases name -> (t_start, t_end)). The last sample
    is the end of the last segment (so the final configuration is exact).
    """
    starts = np.cumsum([0.0] + [s.duration for s in segments])
    total = float(starts[-1])
    n = int(np.floor(total * rate_hz + 1e-9)) + 1
    t = np.arange(n) / rate_hz
    if t[-1] < total - 1e-9:
        t = np.append(t, total)
    q = np.zeros((len(t), 6))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    phases: dict[str, tuple[float, float]] = {}
    for k, seg in enumerate(segments):
        t0, t1 = float(starts[k]), float(starts[k + 1])
        phases[seg.name] = (t0, t1)
        last = k == len(segments) - 1
        m = (t >= t0) & ((t <= t1) if last else (t < t1))
        if np.any(m):
            q[m], qd[m], qdd[m] = seg.sample(t[m] - t0)
    return t, q, qd, qdd, phases
