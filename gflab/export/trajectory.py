"""The saved plan of a run, checked and slowed down for a real arm: what every export format starts from.

:func:`load_export_plan` reads a run folder written by ``gflab grasp`` (``grasp.json`` and ``trajectory.npz``, see
:mod:`gflab.runs`), refuses a run whose robot base was not measured (``mounting`` other than ``"capture"``) unless
the export is for inspection only, scales the whole trajectory uniformly by ``S`` (times ÷ S, velocities × S,
accelerations × S²) and checks it before anything is written. A violation is refused, never clipped:

- positions within the URDF's joint limits (:attr:`RobotSpec.q_lower` / ``q_upper``, the published RM65-B
  values);
- velocities within ``S ×`` the published joint speeds (180 °/s J1–J2, 225 °/s J3–J6, :attr:`RobotSpec.v_max`);
- accelerations within ``S² ×`` gflab's own limits (:attr:`RobotSpec.a_max`, 4 rad/s² J1–J3, 6 rad/s² J4–J6):
  RealMan publishes no joint acceleration limit, so these are the ones the planner's timing respected;
- the jaw opening within ``[0, stroke]``.

Units: seconds, radians, metres. Joint order: the robot declaration's ``arm_joints`` (``joint1`` .. ``joint6``).
Every export assumes the tool centre point the planner used: ``tcp_offset_m`` (0.130 m) from the flange along its
z axis, between the finger pads of the EG2-4C2.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gflab.errors import GflabError
from gflab.runs import load_plan, read_grasp_json

#: Default uniform slow-down of every export (a first run on a real arm should be slow).
DEFAULT_SPEED_SCALE = 0.25
#: Relative slack on the limit checks (the planner's own check allows exactly the limit).
LIMIT_RTOL = 1e-6
#: Version of the export files' layout (plan.json, the CSV header, the bag's custom data, export.json).
EXPORT_SCHEMA_VERSION = 1
#: The words every inspection-only file carries.
INSPECTION_ONLY = ("INSPECTION ONLY: the robot base of this run is virtual (not measured); the joint angles are "
                   "meaningless for a real arm. Do not send them to one.")

__all__ = ["ExportError", "ExportPlan", "load_export_plan", "scale_plan", "check_limits", "DEFAULT_SPEED_SCALE",
           "EXPORT_SCHEMA_VERSION", "INSPECTION_ONLY"]


class ExportError(GflabError):
    """A run cannot be exported (virtual base, limits violated, missing plan)."""


@dataclass(frozen=True, eq=False)
class ExportPlan:
    """A run's arm trajectory after the uniform speed scale, with everything an exporter writes about it.

    Attributes:
        run_dir: the run folder.
        t: (N,) seconds from the start (the saved 100 Hz samples, times ÷ ``speed_scale``).
        q: (N, 6) joint positions, rad; qd: (N, 6) rad/s; qdd: (N, 6) rad/s² (already scaled).
        gripper: (N,) jaw opening, metres (0 = closed).
        phases: phase name -> (t_start, t_end), seconds after scaling.
        joint_names: the arm joints, in column order (the URDF's names).
        gripper_joint: the URDF's driven finger joint (value = half the opening, metres).
        speed_scale: S, 0 < S ≤ 1.
        mounting: the run's ``mounting`` ("capture", "virtual", "none").
        inspection_only: True when the base is not measured (written only with ``allow_virtual_base``).
        q_lower, q_upper: (6,) position limits, rad; v_limit: (6,) S × published speeds, rad/s;
        a_limit: (6,) S² × gflab's acceleration limits, rad/s².
        stroke_m: the gripper's largest opening; tcp_offset_m: the tcp's distance from the flange.
        robot: the robot declaration's name.
    """

    run_dir: Path
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    gripper: np.ndarray
    phases: dict[str, tuple[float, float]]
    joint_names: tuple[str, ...]
    gripper_joint: str
    speed_scale: float
    mounting: str
    inspection_only: bool
    q_lower: np.ndarray
    q_upper: np.ndarray
    v_limit: np.ndarray
    a_limit: np.ndarray
    stroke_m: float
    tcp_offset_m: float
    robot: str

    @property
    def duration(self) -> float:
        """Seconds, after scaling."""
        return float(self.t[-1]) if len(self.t) else 0.0

    def describe(self) -> dict[str, Any]:
        """The facts every export file states: schema, source run, mounting, speed scale, limits, tcp."""
        doc: dict[str, Any] = {
            "schema": "gflab.export", "schema_version": EXPORT_SCHEMA_VERSION, "run": str(self.run_dir),
            "robot": self.robot, "mounting": self.mounting, "inspection_only": bool(self.inspection_only),
            "speed_scale": float(self.speed_scale), "duration_s": self.duration, "n_samples": int(len(self.t)),
            "joint_names": list(self.joint_names), "gripper_joint": self.gripper_joint,
            "tcp_offset_m": float(self.tcp_offset_m), "gripper_stroke_m": float(self.stroke_m),
            "phases": {k: [float(a), float(b)] for k, (a, b) in self.phases.items()},
            "limits": {"q_lower_rad": self.q_lower.tolist(), "q_upper_rad": self.q_upper.tolist(),
                       "velocity_rad_s": self.v_limit.tolist(), "acceleration_rad_s2": self.a_limit.tolist(),
                       "velocity_source": "speed_scale x the published RM65-B joint speeds (180 deg/s J1-J2, "
                                          "225 deg/s J3-J6)",
                       "acceleration_source": "speed_scale^2 x gflab's own limits (RealMan publishes no joint "
                                              "acceleration limit)"},
        }
        if self.inspection_only:
            doc["warning"] = INSPECTION_ONLY
        return doc


def _check_speed_scale(s: float) -> float:
    s = float(s)
    if not (np.isfinite(s) and 0.0 < s <= 1.0):
        raise ExportError(f"--speed-scale must be in (0, 1], got {s:g}")
    return s


def _read_mounting(run_dir: Path) -> str:
    doc, gj = read_grasp_json(run_dir)
    if not isinstance(doc, dict):
        raise ExportError(f"{gj}: not a gflab grasp.json (a JSON object is expected)")
    if doc.get("plan") is None and not (run_dir / "trajectory.npz").is_file():
        raise ExportError(f"{run_dir}: the run has no plan (no feasible grasp); nothing to export")
    return str(doc.get("mounting") or "none")


def scale_plan(t: np.ndarray, qd: np.ndarray, qdd: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform time scaling by ``s``: ``(t / s, qd · s, qdd · s²)`` (positions and the gripper are unchanged)."""
    s = _check_speed_scale(s)
    return np.asarray(t, float) / s, np.asarray(qd, float) * s, np.asarray(qdd, float) * (s * s)


def check_limits(where: str, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gripper: np.ndarray,
                 q_lower: np.ndarray, q_upper: np.ndarray, v_limit: np.ndarray, a_limit: np.ndarray,
                 stroke_m: float, joint_names: tuple[str, ...]) -> None:
    """Raise :class:`ExportError` naming the first violated limit (joint, sample, time, value, limit)."""
    n = len(t)
    shapes_ok = q.shape == (n, len(joint_names)) and qd.shape == q.shape and qdd.shape == q.shape
    if n < 2 or not shapes_ok or gripper.shape != (n,):
        raise ExportError(f"{where}: trajectory arrays disagree in shape (t {np.shape(t)}, q {np.shape(q)}, qd "
                          f"{np.shape(qd)}, qdd {np.shape(qdd)}, gripper {np.shape(gripper)})")
    for name, arr in (("t", t), ("q", q), ("qd", qd), ("qdd", qdd), ("gripper", gripper)):
        if not np.all(np.isfinite(arr)):
            raise ExportError(f"{where}: {name} has non-finite values")
    if np.any(np.diff(t) <= 0):
        raise ExportError(f"{where}: sample times are not strictly increasing")

    def first(bad: np.ndarray) -> tuple[int, int]:
        i, j = np.argwhere(bad)[0]
        return int(i), int(j)

    def fail(kind: str, i: int, j: int, value: float, limit: str) -> None:
        raise ExportError(f"{where}: {joint_names[j]} {kind} {value:.4f} at t = {t[i]:.3f} s (sample {i}) is "
                          f"outside {limit}; refusing to export (nothing is clipped)")

    tol_q = LIMIT_RTOL * np.maximum(np.abs(q_lower), np.abs(q_upper))
    bad = (q < q_lower - tol_q) | (q > q_upper + tol_q)
    if bad.any():
        i, j = first(bad)
        fail("position (rad)", i, j, q[i, j], f"the URDF limits [{q_lower[j]:.4f}, {q_upper[j]:.4f}] rad")
    bad = np.abs(qd) > v_limit * (1 + LIMIT_RTOL)
    if bad.any():
        i, j = first(bad)
        fail("velocity (rad/s)", i, j, qd[i, j], f"±{v_limit[j]:.4f} rad/s (the speed scale × the published joint "
                                                 "speed)")
    bad = np.abs(qdd) > a_limit * (1 + LIMIT_RTOL)
    if bad.any():
        i, j = first(bad)
        fail("acceleration (rad/s²)", i, j, qdd[i, j], f"±{a_limit[j]:.4f} rad/s² (the speed scale² × gflab's "
                                                       "acceleration limit; RealMan publishes none)")
    bad_g = (gripper < -1e-9) | (gripper > stroke_m + 1e-9)
    if bad_g.any():
        i = int(np.argmax(bad_g))
        raise ExportError(f"{where}: jaw opening {gripper[i]:.4f} m at t = {t[i]:.3f} s is outside the stroke "
                          f"[0, {stroke_m:.3f}] m")


def load_export_plan(run_dir: str | Path, speed_scale: float = DEFAULT_SPEED_SCALE,
                     allow_virtual_base: bool = False, robot: str | None = None) -> ExportPlan:
    """Load, scale and check the plan of a run folder for export.

    Args:
        run_dir: a folder written by ``gflab grasp``.
        speed_scale: S in (0, 1]: times ÷ S, velocities × S, accelerations × S².
        allow_virtual_base: export a run without a measured base anyway, marked inspection-only.
        robot: the robot declaration's name (default: gflab's default robot).

    Raises:
        ExportError: not a run, no plan, a virtual or absent base without ``allow_virtual_base``, a speed scale out
            of range, a limit violated after scaling.
    """
    from gflab.robot.spec import robot_spec

    run_dir = Path(run_dir)
    s = _check_speed_scale(speed_scale)
    if not run_dir.is_dir():
        raise ExportError(f"{run_dir}: run folder does not exist")
    mounting = _read_mounting(run_dir)
    if mounting != "capture" and not allow_virtual_base:
        raise ExportError(f"{run_dir}: the robot base of this run is {mounting} (not measured: the capture has no "
                          "T_base_camera), so its joint angles mean nothing for a real arm; calibrate and capture "
                          "with --T-base-camera, or pass --allow-virtual-base to write files for inspection only")
    spec = robot_spec(robot) if robot else robot_spec()
    plan = load_plan(run_dir)
    tr = plan.trajectory
    t, qd, qdd = scale_plan(tr.t, tr.qd, tr.qdd, s)
    q = np.asarray(tr.q, float)
    gripper = np.asarray(tr.gripper, float).reshape(-1)
    v_limit = np.asarray(spec.v_max, float) * s
    a_limit = np.asarray(spec.a_max, float) * s * s
    q_lower, q_upper = np.asarray(spec.q_lower, float), np.asarray(spec.q_upper, float)
    check_limits(str(run_dir / "trajectory.npz"), t, q, qd, qdd, gripper, q_lower, q_upper, v_limit, a_limit,
                 float(spec.gripper.stroke_m), tuple(spec.arm_joints))
    phases = {k: (float(a) / s, float(b) / s) for k, (a, b) in tr.phases.items()}
    return ExportPlan(run_dir=run_dir, t=t, q=q, qd=qd, qdd=qdd, gripper=gripper, phases=phases,
                      joint_names=tuple(spec.arm_joints), gripper_joint=str(spec.gripper.joint), speed_scale=s,
                      mounting=mounting, inspection_only=mounting != "capture", q_lower=q_lower, q_upper=q_upper,
                      v_limit=v_limit, a_limit=a_limit, stroke_m=float(spec.gripper.stroke_m),
                      tcp_offset_m=float(spec.tcp_offset_m), robot=spec.name)
