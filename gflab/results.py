"""What the chain's halves return: :class:`DetectResult` (detection up to the 6-DoF candidates) and :class:`GraspRun`
(the whole chain). They hold the stages' own values (the capture, the scene cloud, the detector's prediction), so this
module sits above :mod:`gflab.types`, :mod:`gflab.pointcloud` and :mod:`gflab.grasp` (imported for typing only).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from gflab.types import Capture, GraspPlan, GraspPose, PlanAttempt, RejectedGrasp, ReplayResult, SceneGeometry

if TYPE_CHECKING:  # pragma: no cover
    from gflab.grasp.predictor import PredictionResult
    from gflab.pointcloud.scene import SceneCloud
    from gflab.verify import Verification

Mounting = Literal["capture", "virtual", "none"]


@dataclass(frozen=True, eq=False)
class DetectResult:
    """Everything the detection half of the chain produced (best candidate first).

    Attributes:
        capture: the capture.
        cloud: its scene cloud (camera frame; ``T_base_camera`` set once a mounting is known).
        prediction: the detector's maps and ranked image grasps.
        poses: the lifted 6-DoF candidates, collision-free ones first, each group in quality order.
        collision_free: per pose, whether the gripper check found it free.
        T_base_camera: 4×4 camera pose in the base frame (the capture's, or the virtual mounting), or None.
        mounting: "capture" (calibrated), "virtual" (placed by gflab) or "none" (no candidate to place it for).
        weights: the checkpoint used, or "<in-memory>" for a predictor object.
        timings: seconds per stage so far.
        rejected: the image grasps that did not become candidates, with the reason.
    """

    capture: Capture
    cloud: "SceneCloud"
    prediction: "PredictionResult"
    poses: tuple[GraspPose, ...]
    collision_free: tuple[bool, ...]
    T_base_camera: np.ndarray | None
    mounting: Mounting
    weights: str
    timings: dict[str, float] = field(default_factory=dict)
    rejected: tuple[RejectedGrasp, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "poses", tuple(self.poses))
        object.__setattr__(self, "collision_free", tuple(bool(f) for f in self.collision_free))
        if len(self.poses) != len(self.collision_free):
            raise ValueError("DetectResult: one collision flag per pose")

    def rebased(self, T_base_camera: np.ndarray) -> "DetectResult":
        """The same detection with the robot base at ``T_base_camera`` (4×4): every ``T_base_tcp`` and the cloud's
        base frame follow; the camera-frame poses are unchanged."""
        import dataclasses

        T = np.asarray(T_base_camera, dtype=np.float64)
        poses = tuple(dataclasses.replace(p, T_base_tcp=T @ p.T_camera_tcp) for p in self.poses)
        return dataclasses.replace(self, T_base_camera=T, poses=poses,
                                   cloud=dataclasses.replace(self.cloud, T_base_camera=T))

    def reordered(self, order: "list[int]") -> "DetectResult":
        """The detection with only the poses ``order`` (indices into :attr:`poses`), in that order."""
        import dataclasses

        return dataclasses.replace(self, poses=tuple(self.poses[i] for i in order),
                                   collision_free=tuple(self.collision_free[i] for i in order))

    def geometry(self) -> SceneGeometry:
        """The scene in the base frame (identity mounting when there is none)."""
        from gflab.geometry import transform_points

        T = np.eye(4) if self.T_base_camera is None else np.asarray(self.T_base_camera, float)
        plane = self.cloud.plane.transformed(T) if self.cloud.plane is not None else None
        n = o = None
        if plane is not None:
            n = np.asarray(plane.normal, float)
            o = np.asarray(plane.origin, float)
            if n[2] < 0:
                n = -n
        return SceneGeometry(points=transform_points(T, self.cloud.points), colors=np.asarray(self.cloud.colors),
                             table_normal=n, table_origin=o,
                             object_names=tuple(f"cluster_{c.id}" for c in self.cloud.clusters),
                             object_points=tuple(transform_points(T, np.asarray(c.points, float))
                                                 for c in self.cloud.clusters),
                             camera_position=T[:3, 3].copy(), normals=self._base_normals(T),
                             walls=self.cloud.walls)

    def _base_normals(self, T: np.ndarray) -> np.ndarray | None:
        """The cloud's normals turned into the base frame ``T`` (4×4), None when the cloud has none (all zero)."""
        N = np.asarray(self.cloud.normals, float).reshape(-1, 3)
        if len(N) != len(np.asarray(self.cloud.points).reshape(-1, 3)) or (len(N) and not N.any()):
            return None
        return N @ T[:3, :3].T


@dataclass(frozen=True, eq=False)
class GraspRun:
    """The outcome of the whole chain (:func:`gflab.pipeline.run_grasp`).

    Attributes:
        detect: the detection, re-based on the mounting the plan was made for.
        plan: the executed plan, or None.
        chosen_rank: 1-based rank of the planned candidate, or None.
        replay: the physics replay, or None (``--no-sim``).
        attempts: every candidate the planner tried, in order.
        timings: seconds per stage.
        out_dir: the run folder, once written.
        trial_successes: the verdict of every replay trial (the first is ``replay``; more with ``--trials``).
        trial_seed: the seed of the perturbed trials.
        verification: what ``--verify`` tried (:class:`gflab.verify.Verification`), or None.
    """

    detect: DetectResult
    plan: GraspPlan | None
    chosen_rank: int | None
    replay: ReplayResult | None
    attempts: tuple[PlanAttempt, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)
    out_dir: str | None = None
    trial_successes: tuple[bool, ...] = ()
    trial_seed: int = 0
    verification: "Verification | None" = None

    @property
    def chosen_pose(self) -> GraspPose | None:
        """The planned candidate."""
        return None if self.chosen_rank is None else self.detect.poses[self.chosen_rank - 1]


@dataclass(frozen=True)
class PlanOutcome:
    """A plan for one chosen candidate (see :func:`gflab.pipeline.plan_selected`).

    Attributes:
        plan: the plan, or None when no candidate could be planned (or there was none).
        rank: 1-based rank in ``det.poses`` of the candidate that was planned, or None.
        attempts: every tried candidate (ranks in ``det.poses``).
        order: ``det.poses`` indices in the order they were tried.
        seconds: planning wall time.
        det: the detection the plan is expressed in (a virtual mounting is placed per candidate).
    """

    plan: GraspPlan | None
    rank: int | None
    attempts: tuple[PlanAttempt, ...] = ()
    order: tuple[int, ...] = ()
    seconds: float = 0.0
    det: DetectResult | None = None
