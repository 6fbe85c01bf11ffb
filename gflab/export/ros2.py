"""ROS 2 export: a rosbag2 folder (MCAP) with the arm and gripper trajectories, and a ``FollowJointTrajectory`` goal.

Written with ``rosbags`` (pure Python; no ROS install needed) and its ``Stores.ROS2_HUMBLE`` message definitions.
The folder (default ``RUN/export/ros2/``) holds:

- ``metadata.yaml`` + ``<folder>_0.mcap``: one ``trajectory_msgs/msg/JointTrajectory`` on
  ``/gflab/arm_trajectory`` (the URDF's ``joint1`` .. ``joint6``; every sample of the plan after the speed scale:
  ``time_from_start``, positions rad, velocities rad/s, accelerations rad/s²) and one on
  ``/gflab/gripper_trajectory`` for the URDF's finger joint ``finger_left_joint``: its position is **half the jaw
  opening** in metres (each finger travels half; ``finger_right_joint`` mimics it), positions only. ``header.stamp``
  is zero (start on receipt), ``header.frame_id`` the base link. The bag's custom data names the run, the speed
  scale, the mounting, the tcp offset (0.130 m from the flange) and, for a virtual base, the inspection-only warning.
- ``goal.yaml``: the arm trajectory as a ``control_msgs/action/FollowJointTrajectory`` goal, for
  ``ros2 action send_goal /<controller>/follow_joint_trajectory control_msgs/action/FollowJointTrajectory
  "$(cat goal.yaml)"``. It keeps every k-th sample (and the last) so that it has at most :data:`GOAL_MAX_POINTS`
  points: one command-line argument may not exceed 128 KiB on Linux. With positions, velocities and accelerations
  the controller's quintic interpolation follows the plan between them; the bag has every sample.
- ``export.json``: what was exported (schema version, run, speed scale, limits, tcp offset).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from gflab.errors import GflabError
from gflab.export.trajectory import INSPECTION_ONLY, ExportPlan

ARM_TOPIC = "/gflab/arm_trajectory"
GRIPPER_TOPIC = "/gflab/gripper_trajectory"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
#: Largest number of trajectory points in goal.yaml (keeps the file well under 128 KiB).
GOAL_MAX_POINTS = 200
#: rosbag2 metadata version written (the oldest rosbags writes; ROS 2 Humble's MCAP plugin reads the .mcap itself).
BAG_VERSION = 8

__all__ = ["write_ros2", "joint_trajectory_msgs", "goal_yaml", "ARM_TOPIC", "GRIPPER_TOPIC", "GOAL_MAX_POINTS"]


def _typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:
        raise GflabError(f"rosbags is not installed ({e}); install the ROS extra: pip install -e '.[ros]'") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def _duration(ts: Any, seconds: float) -> Any:
    ns = int(round(float(seconds) * 1e9))
    return ts.types["builtin_interfaces/msg/Duration"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def joint_trajectory_msgs(plan: ExportPlan, frame_id: str = "base_link") -> tuple[Any, Any]:
    """``(arm, gripper)`` ``JointTrajectory`` messages (rosbags ROS2_HUMBLE types) of an export plan."""
    ts = _typestore()
    JT = ts.types[JOINT_TRAJECTORY]
    P = ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    header = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                            frame_id=frame_id)
    empty = np.zeros(0, np.float64)
    arm_points = [P(positions=np.asarray(plan.q[i], np.float64), velocities=np.asarray(plan.qd[i], np.float64),
                    accelerations=np.asarray(plan.qdd[i], np.float64), effort=empty,
                    time_from_start=_duration(ts, plan.t[i])) for i in range(len(plan.t))]
    grip_points = [P(positions=np.array([plan.gripper[i] / 2.0], np.float64), velocities=empty, accelerations=empty,
                     effort=empty, time_from_start=_duration(ts, plan.t[i])) for i in range(len(plan.t))]
    return (JT(header=header, joint_names=list(plan.joint_names), points=arm_points),
            JT(header=header, joint_names=[plan.gripper_joint], points=grip_points))


def _goal_indices(n: int, max_points: int = GOAL_MAX_POINTS) -> np.ndarray:
    step = max(1, int(np.ceil(n / max(max_points - 1, 1))))
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _yaml_float(x: float) -> str:
    """A float that YAML 1.1 readers (PyYAML, which ``ros2`` uses) read as a float: always with a decimal point
    (``0.0``, ``1.0e-05``); ROS 2 refuses integers in a float64 array."""
    s = f"{float(x):.9g}"
    if "." in s or "n" in s:
        return s
    mant, e, exp = s.partition("e")
    return f"{mant}.0{e}{exp}"


def _flow(v: np.ndarray) -> str:
    return "[" + ", ".join(_yaml_float(x) for x in v) + "]"


def goal_yaml(plan: ExportPlan, max_points: int = GOAL_MAX_POINTS) -> str:
    """The ``FollowJointTrajectory`` goal (YAML text) of the arm trajectory, at most ``max_points`` points."""
    lines = [f"# gflab {plan.robot} arm trajectory as a control_msgs/action/FollowJointTrajectory goal",
             f"# run {plan.run_dir}; speed scale {plan.speed_scale:g}; mounting {plan.mounting}; tcp "
             f"{plan.tcp_offset_m:.3f} m from the flange",
             "# send: ros2 action send_goal /<controller>/follow_joint_trajectory "
             "control_msgs/action/FollowJointTrajectory \"$(cat goal.yaml)\""]
    if plan.inspection_only:
        lines.insert(0, f"# {INSPECTION_ONLY}")
    lines += ["trajectory:", "  joint_names: [" + ", ".join(plan.joint_names) + "]", "  points:"]
    for i in _goal_indices(len(plan.t), max_points):
        ns = int(round(float(plan.t[i]) * 1e9))
        lines += [f"  - positions: {_flow(plan.q[i])}", f"    velocities: {_flow(plan.qd[i])}",
                  f"    accelerations: {_flow(plan.qdd[i])}",
                  f"    time_from_start: {{sec: {ns // 1_000_000_000}, nanosec: {ns % 1_000_000_000}}}"]
    return "\n".join(lines) + "\n"


def write_ros2(plan: ExportPlan, out_dir: str | os.PathLike[str], overwrite: bool = False,
               frame_id: str = "base_link") -> Path:
    """Write the rosbag2 folder, ``goal.yaml`` and ``export.json`` to ``out_dir`` (atomically); returns it."""
    ts = _typestore()  # first: without rosbags, the error says which extra installs it

    from rosbags.rosbag2 import StoragePlugin, Writer

    from gflab.fileio import atomic_dir, atomic_write_json, atomic_write_text

    arm, grip = joint_trajectory_msgs(plan, frame_id)
    out = Path(out_dir)
    stamp = time.time_ns()
    with atomic_dir(out, overwrite=overwrite) as tmp:
        bag = tmp / out.name
        writer = Writer(bag, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        try:
            for key, value in (("gflab.run", str(plan.run_dir)), ("gflab.speed_scale", f"{plan.speed_scale:g}"),
                               ("gflab.mounting", plan.mounting), ("gflab.tcp_offset_m", f"{plan.tcp_offset_m:.3f}"),
                               ("gflab.gripper_joint", f"{plan.gripper_joint} = half the jaw opening (m)"),
                               ("gflab.inspection_only", "true" if plan.inspection_only else "false")):
                writer.set_custom_data(key, value)
            if plan.inspection_only:
                writer.set_custom_data("gflab.warning", INSPECTION_ONLY)
            for topic, msg in ((ARM_TOPIC, arm), (GRIPPER_TOPIC, grip)):
                conn = writer.add_connection(topic, JOINT_TRAJECTORY, typestore=ts)
                writer.write(conn, stamp, ts.serialize_cdr(msg, JOINT_TRAJECTORY))
        finally:
            writer.close()
        for f in sorted(bag.iterdir()):
            os.replace(f, tmp / f.name)
        bag.rmdir()
        atomic_write_text(tmp / "goal.yaml", goal_yaml(plan))
        doc = plan.describe()
        doc.update(format="ros2", topics={"arm": ARM_TOPIC, "gripper": GRIPPER_TOPIC}, message=JOINT_TRAJECTORY,
                   typestore="ROS2_HUMBLE", gripper_mapping="finger_left_joint position = jaw opening / 2 (m)",
                   goal_points=int(len(_goal_indices(len(plan.t)))))
        atomic_write_json(tmp / "export.json", doc)
    return out

