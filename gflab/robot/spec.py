"""The robot and its gripper, declared once: :class:`RobotSpec` and :class:`GripperSpec`.

Every stage that needs a number about the hardware reads it from here — kinematics and IK (URDF, joint names, home),
planning (limits, reach, gripper opening and speed), the simulator (URDF, drives, finger links, grip force),
lifting and the gripper collision check (stroke, pads, housing, opening margin), synthetic labels (stroke, pads)
and the recording (pad drawing). No module keeps its own copy of a gripper size.

Robots are registered by name in :data:`ROBOTS` (``name -> "module:ATTRIBUTE"``, imported on first use); adding a
robot means writing one module that declares its ``RobotSpec`` (see :mod:`gflab.robot.rm65b`) and naming it here.

Only numpy is imported at module level.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gflab.errors import GflabError


@dataclass(frozen=True)
class GripperSpec:
    """A parallel-jaw gripper with two prismatic fingers (metres, newtons, tcp frame: z = approach, x = closing).

    Attributes:
        stroke_m: largest opening between the finger pads.
        pad_size_m: (x thickness, y width, z length along the approach) of one finger pad.
        housing_size_m: (x, y, z) of the gripper housing (the palm).
        tcp_in_gripper_m: the tcp (the pads' mid-height) above the gripper base (the housing's back face).
        open_margin_m: the jaw opens this much wider than the grasp width on the approach (both sides together).
        force_n: force limit of the driven finger.
        speed_mps: opening/closing speed of the jaw.
        joint: the driven finger joint (value = one finger's travel; opening = 2 × value).
        mimic_joint: the finger joint that mimics ``joint`` (not driven), or None.
        finger_links: the two finger link names.
    """

    stroke_m: float
    pad_size_m: tuple[float, float, float]
    housing_size_m: tuple[float, float, float]
    tcp_in_gripper_m: float
    open_margin_m: float
    force_n: float
    speed_mps: float
    joint: str
    mimic_joint: str | None
    finger_links: tuple[str, str]

    @property
    def pad_length_m(self) -> float:
        """Length of a finger pad along the approach, metres."""
        return float(self.pad_size_m[2])

    @property
    def palm_gap_m(self) -> float:
        """Distance from the tcp back (along -z) to the housing's front face, metres."""
        return float(self.tcp_in_gripper_m - self.housing_size_m[2])

    def opening(self, width_m: float) -> float:
        """The jaw opening for a grasp of ``width_m`` on the approach: ``min(width + open_margin, stroke)``, metres.

        The planner commands it, the gripper collision check tests it, and the simulator drives it.
        """
        return float(min(max(float(width_m), 0.0) + self.open_margin_m, self.stroke_m))

    def fits(self, width_m: float) -> bool:
        """Whether an object ``width_m`` wide fits between the open pads."""
        return bool(float(width_m) <= self.stroke_m)


@dataclass(frozen=True)
class ReachModel:
    """A spherical-wrist arm's reach, for a quick check before IK (metres, base frame).

    Attributes:
        shoulder_z_m: height of the shoulder joint above the base.
        upper_arm_m, forearm_m: link lengths from shoulder to elbow and elbow to wrist centre.
        wrist_to_flange_m: from the wrist centre to the flange along the tool axis.
        elbow_limit_rad: the elbow joint's limit (the arm's most folded pose).
        top_down_band_m: (min, max) distance from the base axis at which top-down grasps are reachable.
        mount_distance_m: where a virtual mounting puts the grasp, from the base axis (inside the band).
    """

    shoulder_z_m: float
    upper_arm_m: float
    forearm_m: float
    wrist_to_flange_m: float
    elbow_limit_rad: float
    top_down_band_m: tuple[float, float]
    mount_distance_m: float


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """One arm with its gripper: everything gflab's stages need to know about it.

    Attributes:
        name: registry name (e.g. ``"rm65b"``).
        urdf_visual, urdf_physics: URDF files with visuals, and without any ``<visual>`` (physics-only scenes).
        base_link, flange_link, tcp_link: link names; the tcp link has z = approach, x = closing direction.
        arm_joints: the arm's joint names, in the order of ``JointTrajectory.q`` columns.
        q_lower, q_upper: (J,) position limits, rad.
        v_max, a_max: (J,) velocity (rad/s) and acceleration (rad/s²) limits the timing respects.
        effort: (J,) joint torque limits, N·m.
        q_home: (J,) start and end configuration of a plan, rad.
        tcp_offset_m: the tcp's distance from the flange along the flange z axis.
        gripper: the gripper.
        reach: the reach model for quick checks and virtual mountings.
        ik_seeds: (K, J) extra IK seeds, rad (joint 1 is turned towards the target before use); may be empty.
    """

    name: str
    urdf_visual: Path
    urdf_physics: Path
    base_link: str
    flange_link: str
    tcp_link: str
    arm_joints: tuple[str, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    effort: np.ndarray
    q_home: np.ndarray
    tcp_offset_m: float
    gripper: GripperSpec
    reach: ReachModel
    ik_seeds: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        n = len(self.arm_joints)
        for key in ("q_lower", "q_upper", "v_max", "a_max", "effort", "q_home"):
            v = np.asarray(getattr(self, key), dtype=np.float64).reshape(-1)
            if v.shape != (n,):
                raise GflabError(f"robot {self.name!r}: {key} needs {n} values (one per arm joint), got {v.shape}")
            v.setflags(write=False)
            object.__setattr__(self, key, v)

    @property
    def dof(self) -> int:
        """Number of arm joints."""
        return len(self.arm_joints)

    def link_boxes(self) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
        """Box approximations of every link's collision primitives (see :func:`urdf_link_boxes`)."""
        return urdf_link_boxes(self.urdf_path(visual=False))

    def urdf_path(self, visual: bool = True) -> Path:
        """The URDF with visuals, or the physics-only one; a clear error when the file is missing."""
        p = Path(self.urdf_visual if visual else self.urdf_physics)
        if not p.is_file():
            raise GflabError(f"robot {self.name!r}: URDF {p} is missing")
        return p


def urdf_link_boxes(urdf_path: str | Path) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Box approximations of a URDF's collision primitives, for drawing (e.g. in Rerun recordings).

    Returns ``link name -> [(half extents (3,) m, T_link_box 4×4), ...]``: boxes as they are, a cylinder (along its
    local z) as its bounding box, a sphere as its cube; meshes are skipped.
    """
    import xml.etree.ElementTree as ET

    from scipy.spatial.transform import Rotation

    out: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for link in ET.parse(urdf_path).getroot().iter("link"):
        boxes = []
        for col in link.iter("collision"):
            geo, origin = col.find("geometry"), col.find("origin")
            if geo is None or len(geo) == 0:
                continue
            g = geo[0]
            if g.tag == "box":
                half = np.array([float(v) for v in g.get("size", "0 0 0").split()]) / 2.0
            elif g.tag == "cylinder":
                r, length = float(g.get("radius", 0)), float(g.get("length", 0))
                half = np.array([r, r, length / 2.0])
            elif g.tag == "sphere":
                half = np.full(3, float(g.get("radius", 0)))
            else:
                continue
            T = np.eye(4)
            if origin is not None:
                T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
                T[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in origin.get("rpy", "0 0 0").split()]).as_matrix()
            boxes.append((half, T))
        out[link.get("name", "")] = boxes
    return out


#: Registered robots: name -> "module:ATTRIBUTE" of its :class:`RobotSpec`.
ROBOTS: dict[str, str] = {"rm65b": "gflab.robot.rm65b:SPEC"}
#: The robot every command uses unless told otherwise.
DEFAULT_ROBOT = "rm65b"


@functools.lru_cache(maxsize=None)
def robot_spec(name: str = DEFAULT_ROBOT) -> RobotSpec:
    """The declaration of robot ``name`` (see :data:`ROBOTS`)."""
    if name not in ROBOTS:
        raise GflabError(f"unknown robot {name!r}; registered: {', '.join(sorted(ROBOTS))}")
    module, attr = ROBOTS[name].split(":")
    spec = getattr(importlib.import_module(module), attr)
    if not isinstance(spec, RobotSpec):
        raise GflabError(f"{ROBOTS[name]} is not a RobotSpec")
    return spec
