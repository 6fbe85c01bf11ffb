"""gflab — a grasp lab: GraspFormer grasp detection on RGB-D captures, 6-DoF lifting, RealMan RM65-B
planning with Pinocchio and TOPP-RA, headless SAPIEN replay and Rerun recordings.

``import gflab`` is deliberately light: torch, open3d, sapien and pinocchio are imported lazily by the
modules that need them.
"""

__version__ = "0.1.0"

from gflab.types import (  # noqa: E402  (numpy-only)
    CameraIntrinsics,
    Capture,
    Grasp2D,
    GraspPlan,
    GraspPose,
    JointTrajectory,
    ReplayResult,
)

__all__ = [
    "CameraIntrinsics", "Capture", "Grasp2D", "GraspPlan", "GraspPose", "JointTrajectory", "ReplayResult",
    "__version__",
]
