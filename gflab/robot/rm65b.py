"""The RealMan RM65-B arm with an EG2-4C2-like parallel-jaw gripper.

This module declares the robot for the rest of gflab (:data:`SPEC`, a :class:`gflab.robot.spec.RobotSpec`;
every stage reads that, not these constants) and is the source of its model: the two URDF files shipped under
``gflab/robot/assets/`` (``rm65b.urdf`` with visuals, ``rm65b_physics.urdf`` without any ``<visual>``)
are generated from the tables below by ``python -m gflab.robot.rm65b`` and a test checks that the
committed files match the tables.

Arm kinematics
    Joint origins, axes and position limits are the published RM65-B values (RealMan's ``RM65-B.urdf``
    from ``RealManRobot/rm_models``, the reference; the same numbers, including its ``1.5708`` for pi/2,
    so that our ``link6`` agrees with its ``link_6`` to numerical precision). Link frames coincide with
    the reference's. Joint names are ``joint1``..``joint6``, link names ``base_link``, ``link1``..``link6``.
    At q = 0 the arm stands straight up; shoulder (J2) height 0.2405 m, upper arm 0.256 m,
    forearm 0.210 m, wrist (J5 to flange) 0.144 m.

Limits
    Velocity: the published 180 deg/s for J1–J2 and 225 deg/s for J3–J6 (:data:`V_MAX`).
    Acceleration: RealMan publishes no joint acceleration limit; gflab uses 4 rad/s² on J1–J3 and
    6 rad/s² on J4–J6 (:data:`A_MAX`), so every joint reaches its top speed in 0.65–0.8 s. These are
    the limits the planner's TOPP-RA timing respects. Efforts are the reference's (60, 60, 30, 10, 10, 10 N·m).

Collision and visual geometry
    Simple primitives sized to the reference meshes' extents (cylinders along each link's tube and
    around each joint housing; URDF has no capsule). Masses are the reference's link masses; centres
    of mass and inertia tensors are those of our primitives at that mass (computed here, solid bodies).

Gripper (EG2-4C2-like)
    ``link6`` --(fixed ``gripper_mount``, +0.005 m along the flange z)--> ``gripper_base``: a 5 mm adapter
    plate (cylinder r 32 mm) then the EG2-4C2 housing (box 90 × 25.6 × 97 mm, x = opening direction).
    The EG2-4C2 is a parallel four-bar linkage (finger joints 0..0.82 rad); at full opening its finger
    pads are 66 mm apart (computed from its published URDF), which we model with two prismatic fingers:
    ``finger_left_joint`` (leader, axis +x, value = one finger's travel from closed, 0..0.033 m) and
    ``finger_right_joint`` (axis -x, ``<mimic joint="finger_left_joint" multiplier="1"/>``). Each finger
    link carries one BOX pad 8 (x) × 18 (y) × 40 (z) mm whose inner face touches the other's at q = 0;
    the pad spans 0.105–0.145 m above the gripper base. The ``tcp`` link is fixed between the pads,
    at the pads' mid-height: 0.125 m above the gripper base, i.e. **0.130 m from the arm flange**
    (:data:`TCP_OFFSET_M`), with z = approach (along the flange axis) and x = closing direction. The jaw
    opening is ``2 * finger_left_joint``; :data:`GRIPPER_STROKE_M` = 0.066 m. The tcp z axis lies on
    the joint-6 axis, so a rotation of joint 6 by pi realises the gripper's 180° symmetry exactly.

Only numpy is imported at module level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ASSETS_DIR = Path(__file__).resolve().parent / "assets"
URDF_VISUAL = "rm65b.urdf"
URDF_PHYSICS = "rm65b_physics.urdf"

ARM_JOINTS: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
ARM_LINKS: tuple[str, ...] = ("base_link", "link1", "link2", "link3", "link4", "link5", "link6")
GRIPPER_JOINT = "finger_left_joint"
GRIPPER_MIMIC_JOINT = "finger_right_joint"
FINGER_LINKS: tuple[str, str] = ("finger_left", "finger_right")
GRIPPER_BASE_LINK = "gripper_base"
FLANGE_LINK = "link6"
TCP_LINK = "tcp"

#: Max opening between the finger pads, metres (EG2-4C2 stroke); the leader joint's range is 0..stroke/2.
GRIPPER_STROKE_M = 0.066
#: Adapter plate between the RM65-B flange (link6, z = 0) and the gripper housing, metres.
ADAPTER_LENGTH_M = 0.005
#: tcp above the gripper base (the pads' mid-height), metres.
TCP_IN_GRIPPER_M = 0.125
#: tcp distance from the arm flange along its z axis, metres.
TCP_OFFSET_M = ADAPTER_LENGTH_M + TCP_IN_GRIPPER_M
#: Finger pad box (x = closing direction, y, z = approach), metres, and its z span above the gripper base.
PAD_SIZE_M = (0.008, 0.018, 0.040)
#: Gripper housing box (x, y, z), metres.
HOUSING_SIZE_M = (0.090, 0.0256, 0.097)

#: Position limits (rad), from the reference RM65-B URDF.
Q_LOWER = np.array([-3.106, -2.2689, -2.356, -3.106, -2.234, -6.28])
Q_UPPER = np.array([3.106, 2.2689, 2.356, 3.106, 2.234, 6.28])
#: Velocity limits (rad/s): 180 deg/s for J1–J2, 225 deg/s for J3–J6 (RealMan RM65-B datasheet).
V_MAX = np.radians([180.0, 180.0, 225.0, 225.0, 225.0, 225.0])
#: Acceleration limits (rad/s²): gflab's choice (RealMan publishes none), see the module docstring.
A_MAX = np.array([4.0, 4.0, 4.0, 6.0, 6.0, 6.0])
#: Joint efforts (N·m), from the reference URDF.
EFFORT = np.array([60.0, 60.0, 30.0, 10.0, 10.0, 10.0])
#: Home configuration (rad): tool pointing straight down, tcp at about (0.30, 0, 0.30) m in the base frame.
Q_HOME = np.array([0.0, -0.48476, -0.55147, 0.0, -2.10537, 0.0])
#: Gripper finger effort (N, leader joint) and speed (m/s): estimates for an EG2-4C2-class gripper.
GRIPPER_EFFORT_N = 40.0
GRIPPER_SPEED_MPS = 0.1
#: The jaw opens this much wider than the grasp width on the approach (both sides together), metres.
GRIPPER_OPEN_MARGIN_M = 0.02
#: Reach model: shoulder (J2) height, upper arm, forearm, wrist centre (J5) to flange, metres.
SHOULDER_Z_M = 0.2405
UPPER_ARM_M = 0.256
FOREARM_M = 0.210
WRIST_TO_FLANGE_M = 0.144
#: Extra IK seeds (rad): home, elbow-up configurations reaching down at 0.22, 0.30 and 0.40 m, and the
#: wrist-flipped home.
IK_SEEDS: tuple[tuple[float, ...], ...] = (
    tuple(float(v) for v in Q_HOME),
    (0.0, -0.329, -2.100, 0.0, -0.713, 0.0),
    (0.0, -0.915, -1.008, 0.0, -1.218, 0.0),
    (0.0, -0.48476, -0.55147, math.pi, 2.10537, math.pi),
)
#: Top-down grasps (13 cm tool) are reachable within this distance band from the base axis, metres (measured
#: by ``gflab bench plan``); a virtual mounting puts the grasp at :data:`MOUNT_DISTANCE_M`.
TOP_DOWN_BAND_M = (0.20, 0.42)
MOUNT_DISTANCE_M = 0.30

_PI2 = 1.5708  # the reference's pi/2, kept so our frames match it exactly


@dataclass(frozen=True)
class Shape:
    """A collision/visual primitive in its link's frame.

    Attributes:
        kind: "box" (size = (x, y, z) full lengths) or "cylinder" (size = (radius, length), along its local z).
        size: metres.
        xyz: origin of the primitive in the link frame, metres.
        rpy: orientation (roll, pitch, yaw), rad.
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


_ALONG_X = (0.0, math.pi / 2, 0.0)  # cylinder z -> link x
_ALONG_Y = (math.pi / 2, 0.0, 0.0)  # cylinder z -> link -y (a cylinder is symmetric)


def _cyl(r: float, z0: float, z1: float, axis: str = "z", at: tuple[float, float] = (0.0, 0.0)) -> Shape:
    """A cylinder of radius r spanning [z0, z1] along a link axis, centred at ``at`` in the other two axes."""
    c = (z0 + z1) / 2.0
    length = abs(z1 - z0)
    if axis == "z":
        return Shape("cylinder", (r, length), (at[0], at[1], c))
    if axis == "x":
        return Shape("cylinder", (r, length), (c, at[0], at[1]), _ALONG_X)
    return Shape("cylinder", (r, length), (at[0], c, at[1]), _ALONG_Y)


#: Link geometry (link frames = the reference's), sized to the reference meshes' extents.
LINK_SHAPES: dict[str, tuple[Shape, ...]] = {
    "base_link": (_cyl(0.056, 0.0, 0.1385),),
    "link1": (_cyl(0.041, -0.102, 0.0),                        # shoulder column
              _cyl(0.041, -0.016, 0.068, axis="y"),            # J2 housing (J2 axis = -y)
              Shape("box", (0.072, 0.060, 0.065), (0.0, 0.030, -0.0325))),  # housing skirt
    "link2": (_cyl(0.041, 0.016, 0.047),                       # J2 housing
              _cyl(0.036, 0.0, 0.256, axis="x"),               # upper arm
              _cyl(0.036, -0.067, 0.013, at=(0.256, 0.0)),     # J3 housing
              Shape("box", (0.066, 0.068, 0.060), (0.223, 0.0, -0.033))),  # elbow transition
    "link3": (_cyl(0.034, 0.013, 0.045),                       # J3 housing
              _cyl(0.030, -0.1285, 0.0, axis="y"),             # forearm (towards -y)
              Shape("box", (0.056, 0.060, 0.040), (0.0, -0.030, 0.020))),  # elbow transition
    "link4": (_cyl(0.029, -0.0815, -0.029),                    # forearm end
              _cyl(0.029, -0.054, 0.012, axis="y"),            # J5 housing (J5 axis = +y)
              Shape("box", (0.054, 0.054, 0.050), (0.0, -0.027, -0.025))),  # wrist transition
    "link5": (_cyl(0.029, 0.012, 0.040),                       # J5 housing
              _cyl(0.029, -0.115, -0.020, axis="y")),          # wrist (towards J6, -y)
    "link6": (_cyl(0.037, -0.029, 0.0),),                      # J6 and flange
    GRIPPER_BASE_LINK: (
        _cyl(0.032, -ADAPTER_LENGTH_M, 0.0),                   # adapter plate (gripper_base z=0 is its top)
        Shape("box", HOUSING_SIZE_M, (0.0, 0.0, HOUSING_SIZE_M[2] / 2.0)),
    ),
    # pads: inner face at x = 0 when the finger joint is 0, 0.105..0.145 m above the gripper base
    "finger_left": (Shape("box", PAD_SIZE_M, (PAD_SIZE_M[0] / 2.0, 0.0, TCP_IN_GRIPPER_M)),),
    "finger_right": (Shape("box", PAD_SIZE_M, (-PAD_SIZE_M[0] / 2.0, 0.0, TCP_IN_GRIPPER_M)),),
}

#: Link masses (kg): the reference's for the arm; gflab's estimates for the gripper.
LINK_MASS: dict[str, float] = {
    "base_link": 1.862, "link1": 1.51, "link2": 1.653, "link3": 0.726, "link4": 0.671, "link5": 0.647,
    "link6": 0.104, GRIPPER_BASE_LINK: 0.30, "finger_left": 0.02, "finger_right": 0.02,
}

_COLORS = {
    "base_link": "0.85 0.85 0.87 1", "link1": "0.92 0.92 0.94 1", "link2": "0.85 0.85 0.87 1",
    "link3": "0.92 0.92 0.94 1", "link4": "0.85 0.85 0.87 1", "link5": "0.92 0.92 0.94 1",
    "link6": "0.3 0.3 0.32 1", GRIPPER_BASE_LINK: "0.2 0.2 0.22 1", "finger_left": "0.1 0.45 0.8 1",
    "finger_right": "0.1 0.45 0.8 1",
}


@dataclass(frozen=True)
class JointSpec:
    """A URDF joint: origin in the parent link frame, axis in the child frame, limits."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0
    mimic: str | None = None


def joint_specs() -> tuple[JointSpec, ...]:
    """All joints of the model, in tree order (arm, gripper mount, fingers, tcp)."""
    arm_origins = [
        ((0.0, 0.0, 0.2405), (0.0, 0.0, 0.0)),
        ((0.0, 0.0, 0.0), (_PI2, -_PI2, 0.0)),
        ((0.256, 0.0, 0.0), (0.0, 0.0, _PI2)),
        ((0.0, -0.21, 0.0), (_PI2, 0.0, 0.0)),
        ((0.0, 0.0, 0.0), (-_PI2, 0.0, 0.0)),
        ((0.0, -0.144, 0.0), (_PI2, 0.0, 0.0)),
    ]
    specs = []
    for i, (xyz, rpy) in enumerate(arm_origins):
        specs.append(JointSpec(
            ARM_JOINTS[i], "revolute", ARM_LINKS[i], ARM_LINKS[i + 1], xyz, rpy, (0.0, 0.0, 1.0),
            float(Q_LOWER[i]), float(Q_UPPER[i]), float(EFFORT[i]), float(V_MAX[i])))
    half = GRIPPER_STROKE_M / 2.0
    specs += [
        JointSpec("gripper_mount", "fixed", FLANGE_LINK, GRIPPER_BASE_LINK, (0.0, 0.0, ADAPTER_LENGTH_M),
                  (0.0, 0.0, 0.0)),
        JointSpec(GRIPPER_JOINT, "prismatic", GRIPPER_BASE_LINK, FINGER_LINKS[0], (0.0, 0.0, 0.0),
                  (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0, half, GRIPPER_EFFORT_N, GRIPPER_SPEED_MPS),
        JointSpec(GRIPPER_MIMIC_JOINT, "prismatic", GRIPPER_BASE_LINK, FINGER_LINKS[1], (0.0, 0.0, 0.0),
                  (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 0.0, half, GRIPPER_EFFORT_N, GRIPPER_SPEED_MPS,
                  mimic=GRIPPER_JOINT),
        JointSpec("tcp_joint", "fixed", GRIPPER_BASE_LINK, TCP_LINK, (0.0, 0.0, TCP_IN_GRIPPER_M),
                  (0.0, 0.0, 0.0)),
    ]
    return tuple(specs)


# ---------------------------------------------------------------------------------------------------
# inertia of the primitives
def _rpy_to_R(rpy: tuple[float, float, float]) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _shape_volume_inertia(s: Shape) -> tuple[float, np.ndarray]:
    """Volume (m³) and unit-density inertia about the shape's centre in its own frame."""
    if s.kind == "box":
        x, y, z = s.size
        v = x * y * z
        return v, v / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    r, h = s.size
    v = math.pi * r * r * h
    ixx = v * (3 * r * r + h * h) / 12.0
    return v, np.diag([ixx, ixx, v * r * r / 2.0])


def link_inertial(link: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass kg, centre of mass (3,) m, inertia (3, 3) kg·m² about the COM in link axes) of a link."""
    shapes = LINK_SHAPES[link]
    mass = LINK_MASS[link]
    vols = [_shape_volume_inertia(s) for s in shapes]
    vtot = sum(v for v, _ in vols)
    com = sum(v * np.asarray(s.xyz) for (v, _), s in zip(vols, shapes)) / vtot
    inertia = np.zeros((3, 3))
    for (v, I_unit), s in zip(vols, shapes):
        m = mass * v / vtot
        R = _rpy_to_R(s.rpy)
        d = np.asarray(s.xyz) - com
        inertia += (m / v) * (R @ I_unit @ R.T) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


# ---------------------------------------------------------------------------------------------------
# URDF text
def _f(x: float) -> str:
    s = f"{x:.10g}"
    return "0" if s in ("-0", "0") else s


def _v(xs) -> str:
    return " ".join(_f(float(x)) for x in xs)


def _geometry_xml(s: Shape) -> str:
    if s.kind == "box":
        return f'<box size="{_v(s.size)}"/>'
    return f'<cylinder radius="{_f(s.size[0])}" length="{_f(s.size[1])}"/>'


def _link_xml(link: str, visual: bool) -> list[str]:
    lines = [f'  <link name="{link}">']
    if link == TCP_LINK:  # a massless link can upset PhysX articulations: give the tool frame 1 g
        lines += ["    <inertial>", '      <origin xyz="0 0 0" rpy="0 0 0"/>', '      <mass value="0.001"/>',
                  '      <inertia ixx="1e-08" ixy="0" ixz="0" iyy="1e-08" iyz="0" izz="1e-08"/>', "    </inertial>"]
    if link in LINK_SHAPES:
        mass, com, I = link_inertial(link)
        lines += [
            "    <inertial>",
            f'      <origin xyz="{_v(com)}" rpy="0 0 0"/>',
            f'      <mass value="{_f(mass)}"/>',
            f'      <inertia ixx="{I[0, 0]:.6e}" ixy="{I[0, 1]:.6e}" ixz="{I[0, 2]:.6e}" '
            f'iyy="{I[1, 1]:.6e}" iyz="{I[1, 2]:.6e}" izz="{I[2, 2]:.6e}"/>',
            "    </inertial>",
        ]
        for s in LINK_SHAPES[link]:
            origin = f'<origin xyz="{_v(s.xyz)}" rpy="{_v(s.rpy)}"/>'
            if visual:
                lines += [
                    "    <visual>", f"      {origin}", f"      <geometry>{_geometry_xml(s)}</geometry>",
                    f'      <material name="{link}_color"><color rgba="{_COLORS[link]}"/></material>',
                    "    </visual>",
                ]
            lines += ["    <collision>", f"      {origin}", f"      <geometry>{_geometry_xml(s)}</geometry>",
                      "    </collision>"]
    lines.append("  </link>")
    return lines


def _joint_xml(j: JointSpec) -> list[str]:
    lines = [f'  <joint name="{j.name}" type="{j.kind}">',
             f'    <origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>',
             f'    <parent link="{j.parent}"/>', f'    <child link="{j.child}"/>']
    if j.kind != "fixed":
        lines += [f'    <axis xyz="{_v(j.axis)}"/>',
                  f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}" effort="{_f(j.effort)}" '
                  f'velocity="{_f(j.velocity)}"/>']
    if j.mimic:
        lines.append(f'    <mimic joint="{j.mimic}" multiplier="1" offset="0"/>')
    lines.append("  </joint>")
    return lines


def build_urdf(visual: bool = True) -> str:
    """The URDF text of the RM65-B + gripper; ``visual=False`` omits every ``<visual>`` element."""
    links = list(ARM_LINKS) + [GRIPPER_BASE_LINK, *FINGER_LINKS, TCP_LINK]
    variant = "with primitive visuals" if visual else "physics-only (no <visual> elements)"
    lines = [
        '<?xml version="1.0"?>',
        "<!-- RealMan RM65-B + EG2-4C2-like parallel-jaw gripper, gflab's own description, "
        f"{variant}.",
        "     Generated by `python -m gflab.robot.rm65b` from gflab/robot/rm65b.py; do not edit.",
        "     Arm joint origins, axes and position limits: the published RM65-B kinematics.",
        f"     tcp: {TCP_OFFSET_M:.3f} m from the flange (adapter {ADAPTER_LENGTH_M:.3f} m + "
        f"{TCP_IN_GRIPPER_M:.3f} m); stroke {GRIPPER_STROKE_M:.3f} m. -->",
        '<robot name="rm65b_gflab">',
    ]
    for link in links:
        lines += _link_xml(link, visual)
    for j in joint_specs():
        lines += _joint_xml(j)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def link_boxes() -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Box approximations of every link's primitives, for drawing (e.g. Rerun recordings).

    Returns ``link name -> [(half extents (3,) m, T_link_box 4×4), ...]``; a cylinder becomes its
    bounding box (half extents r, r, length/2 in the cylinder's frame).
    """
    out: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for link, shapes in LINK_SHAPES.items():
        boxes = []
        for sh in shapes:
            half = (np.asarray(sh.size, float) / 2.0 if sh.kind == "box"
                    else np.array([sh.size[0], sh.size[0], sh.size[1] / 2.0]))
            T = np.eye(4)
            T[:3, :3] = _rpy_to_R(sh.rpy)
            T[:3, 3] = sh.xyz
            boxes.append((half, T))
        out[link] = boxes
    return out


def robot_urdf_path(visual: bool = True) -> Path:
    """Path of the shipped URDF: with primitive visuals, or (``visual=False``) without any ``<visual>``.

    The physics-only variant is the one to load in SAPIEN scenes without a renderer.
    """
    p = ASSETS_DIR / (URDF_VISUAL if visual else URDF_PHYSICS)
    if not p.is_file():
        from gflab.errors import GflabError

        raise GflabError(f"robot description {p} is missing; regenerate with `python -m gflab.robot.rm65b`")
    return p


def write_assets(out_dir: Path = ASSETS_DIR) -> list[Path]:
    """(Re)write both URDF files under ``out_dir`` (temp file then rename); returns their paths."""
    from gflab.fileio import atomic_write_text

    return [atomic_write_text(out_dir / name, build_urdf(visual))
            for visual, name in ((True, URDF_VISUAL), (False, URDF_PHYSICS))]


def _spec():
    from gflab.robot.spec import GripperSpec, ReachModel, RobotSpec

    return RobotSpec(
        name="rm65b", urdf_visual=ASSETS_DIR / URDF_VISUAL, urdf_physics=ASSETS_DIR / URDF_PHYSICS,
        base_link=ARM_LINKS[0], flange_link=FLANGE_LINK, tcp_link=TCP_LINK, arm_joints=ARM_JOINTS,
        q_lower=Q_LOWER, q_upper=Q_UPPER, v_max=V_MAX, a_max=A_MAX, effort=EFFORT, q_home=Q_HOME,
        tcp_offset_m=TCP_OFFSET_M,
        gripper=GripperSpec(stroke_m=GRIPPER_STROKE_M, pad_size_m=PAD_SIZE_M, housing_size_m=HOUSING_SIZE_M,
                            tcp_in_gripper_m=TCP_IN_GRIPPER_M, open_margin_m=GRIPPER_OPEN_MARGIN_M,
                            force_n=GRIPPER_EFFORT_N, speed_mps=GRIPPER_SPEED_MPS, joint=GRIPPER_JOINT,
                            mimic_joint=GRIPPER_MIMIC_JOINT, finger_links=FINGER_LINKS),
        reach=ReachModel(shoulder_z_m=SHOULDER_Z_M, upper_arm_m=UPPER_ARM_M, forearm_m=FOREARM_M,
                         wrist_to_flange_m=WRIST_TO_FLANGE_M, elbow_limit_rad=float(Q_UPPER[2]),
                         top_down_band_m=TOP_DOWN_BAND_M, mount_distance_m=MOUNT_DISTANCE_M),
        ik_seeds=IK_SEEDS,
    )


#: The RM65-B with its EG2-4C2-like gripper, as every stage of gflab sees it.
SPEC = _spec()


if __name__ == "__main__":
    for path in write_assets():
        print(f"wrote {path}")
