"""Forward kinematics and Jacobians of the robot + gripper with Pinocchio (the robot of :mod:`gflab.robot.spec`).

Frames: ``base`` is the robot's ``base_link`` (z up along joint 1, at the bottom of the base);
``tcp`` is the gripper's tool frame (z = approach, x = closing direction, origin between the pads).
Arm configurations ``q`` are (6,) arrays in rad, ordered as ``RobotSpec.arm_joints``; the gripper opening
is the jaw opening in metres (distance between the pads, 0..``GripperSpec.stroke_m``).

Two Pinocchio models are built from the physics URDF: the full one (arm + both finger joints, used
for collision geometry) and the arm-only one (fingers locked; used for FK/IK, the tcp does not depend
on the fingers).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from gflab.robot.spec import DEFAULT_ROBOT, RobotSpec, robot_spec


class RobotModel:
    """Pinocchio models of the robot (arm + gripper) with frame-named helpers.

    Args:
        spec: the robot (default: :func:`gflab.robot.spec.robot_spec`); its physics URDF is loaded.

    Attributes:
        spec: the robot declaration.
        model: full Pinocchio model (nq = 8: six arm joints then the two finger joints).
        model_arm: the arm-only model (nq = 6), fingers locked closed.
        collision_model: ``pinocchio.GeometryModel`` of the collision primitives (for the full model).
        q_lower, q_upper: (6,) arm position limits, rad.
    """

    def __init__(self, spec: RobotSpec | None = None) -> None:
        import pinocchio as pin

        self.spec = spec = spec or robot_spec()
        path = str(spec.urdf_path(visual=False))
        self.urdf_path = path
        self.model = pin.buildModelFromUrdf(path)
        self.collision_model = pin.buildGeomFromUrdf(self.model, path, pin.GeometryType.COLLISION)
        finger_ids = [self.model.getJointId(n) for n in (spec.gripper.joint, spec.gripper.mimic_joint) if n]
        self.model_arm = pin.buildReducedModel(self.model, finger_ids, pin.neutral(self.model))
        self.data = self.model.createData()
        self.data_arm = self.model_arm.createData()
        self._arm_idx_q = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in spec.arm_joints])
        self._finger_idx_q = np.array([self.model.joints[i].idx_q for i in finger_ids])
        assert [self.model_arm.names[i] for i in range(1, 7)] == list(spec.arm_joints)
        self.tcp_frame_arm = self.model_arm.getFrameId(spec.tcp_link)
        self.q_lower = np.asarray(self.model_arm.lowerPositionLimit, float).copy()
        self.q_upper = np.asarray(self.model_arm.upperPositionLimit, float).copy()

    # --- configurations --------------------------------------------------------------------------
    def full_q(self, q_arm: np.ndarray, opening_m: float = 0.0) -> np.ndarray:
        """(8,) configuration of the full model from (6,) arm joints and a jaw opening (m)."""
        q = np.zeros(self.model.nq)
        q[self._arm_idx_q] = q_arm
        half = float(np.clip(opening_m, 0.0, self.spec.gripper.stroke_m)) / 2.0
        q[self._finger_idx_q] = half
        return q

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True when the (6,) arm configuration lies within the position limits."""
        return bool(np.all(q >= self.q_lower - tol) and np.all(q <= self.q_upper + tol))

    # --- kinematics ------------------------------------------------------------------------------
    def fk(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """4×4 pose ``T_base_frame`` of a frame of the arm model (default the tcp) at the (6,) arm configuration."""
        import pinocchio as pin

        fid = self.tcp_frame_arm if frame in (None, self.spec.tcp_link) else self.model_arm.getFrameId(frame)
        if fid >= self.model_arm.nframes:
            from gflab.errors import GflabError

            raise GflabError(f"{self.urdf_path}: no frame named {frame!r}")
        pin.forwardKinematics(self.model_arm, self.data_arm, np.asarray(q, float))
        return pin.updateFramePlacement(self.model_arm, self.data_arm, fid).homogeneous.copy()

    def fk_tcp_and_jacobian(self, q: np.ndarray) -> tuple[Any, np.ndarray]:
        """(``pin.SE3`` T_base_tcp, 6×6 Jacobian of the tcp in the tcp (LOCAL) frame) at the (6,) arm q."""
        import pinocchio as pin

        pin.computeJointJacobians(self.model_arm, self.data_arm, q)  # also runs forward kinematics
        T = pin.updateFramePlacement(self.model_arm, self.data_arm, self.tcp_frame_arm)
        J = pin.getFrameJacobian(self.model_arm, self.data_arm, self.tcp_frame_arm, pin.LOCAL)
        return T, J

    def jacobian(self, q: np.ndarray, frame: str | None = None, world_aligned: bool = True) -> np.ndarray:
        """6×6 Jacobian (rows: linear then angular velocity) of a frame at the (6,) arm configuration.

        ``world_aligned=True`` expresses it in base axes at the frame's origin (LOCAL_WORLD_ALIGNED),
        otherwise in the frame's own axes (LOCAL).
        """
        import pinocchio as pin

        fid = self.model_arm.getFrameId(frame or self.spec.tcp_link)
        ref = pin.LOCAL_WORLD_ALIGNED if world_aligned else pin.LOCAL
        return pin.computeFrameJacobian(self.model_arm, self.data_arm, np.asarray(q, float), fid, ref).copy()

    def link_poses(self, q: np.ndarray, opening_m: float = 0.0) -> dict[str, np.ndarray]:
        """4×4 ``T_base_link`` of every link (body frame) of the full model."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, self.full_q(q, opening_m))
        out = {}
        for i, f in enumerate(self.model.frames):
            if f.type == pin.FrameType.BODY:
                out[f.name] = self.data.oMf[i].homogeneous.copy()
        return out


@lru_cache(maxsize=4)
def get_robot(name: str = DEFAULT_ROBOT) -> RobotModel:
    """A cached :class:`RobotModel` of the registered robot ``name`` (Pinocchio models are reused across calls)."""
    return RobotModel(robot_spec(name))


def fk(q: np.ndarray, frame: str | None = None) -> np.ndarray:
    """``T_base_frame`` (4×4) of the default robot at the (6,) arm configuration (rad)."""
    return get_robot().fk(q, frame)


def jacobian(q: np.ndarray, frame: str | None = None) -> np.ndarray:
    """6×6 world-aligned Jacobian of ``frame`` of the default robot at (6,) q."""
    return get_robot().jacobian(q, frame)
