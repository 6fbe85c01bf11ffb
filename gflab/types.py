"""Small frozen values exchanged between gflab's stages.

Conventions (see docs/DESIGN.md):
- units are metres, radians and seconds; images are H×W(×C) uint8 RGB, depth float32 metres (0/NaN invalid);
- ``T_a_b`` is a 4×4 float64 transform mapping points in frame b to frame a (``p_a = T_a_b @ p_b``);
- frames: ``camera`` (OpenCV: x right, y down, z forward), ``base`` (robot base), ``tcp`` (gripper:
  z = approach, x = closing direction, origin between the finger pads);
- image grasp angles are radians in [-pi/2, pi/2): the jaw-opening axis measured from the image x axis
  (x right, y down, so a positive angle turns the axis towards +y, i.e. clockwise on screen); a grasp and
  the same grasp rotated by pi are equal.

Only numpy is imported here, so ``import gflab.types`` stays fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def wrap_angle(theta: float) -> float:
    """Map an angle (rad) to the grasp range [-pi/2, pi/2) (grasps are symmetric under a pi rotation)."""
    return float((theta + math.pi / 2.0) % math.pi - math.pi / 2.0)


@dataclass(frozen=True)
class Grasp2D:
    """An oriented grasp rectangle in image pixels.

    Attributes:
        center: (x, y) = (u, v) pixel coordinates of the rectangle centre (x right, y down).
        angle: jaw-opening axis angle in rad, in [-pi/2, pi/2), from the image x axis towards +y.
        width: jaw opening along the opening axis, pixels (Jacquard ``w``).
        jaw: jaw size, across the opening axis, pixels (Jacquard ``h``).
        quality: detector score (1.0 for ground truth).
    """

    center: tuple[float, float]
    angle: float
    width: float
    jaw: float
    quality: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", (float(self.center[0]), float(self.center[1])))
        object.__setattr__(self, "angle", wrap_angle(float(self.angle)))
        object.__setattr__(self, "width", float(self.width))
        object.__setattr__(self, "jaw", float(self.jaw))
        object.__setattr__(self, "quality", float(self.quality))

    @property
    def axis(self) -> np.ndarray:
        """Unit vector (dx, dy) of the jaw-opening axis in pixels."""
        return np.array([math.cos(self.angle), math.sin(self.angle)])

    def jaw_endpoints(self) -> np.ndarray:
        """The two finger positions (2×2 array of (x, y)): centre ± width/2 along the opening axis."""
        c = np.asarray(self.center)
        d = self.axis * self.width / 2.0
        return np.stack([c - d, c + d])

    def corners(self) -> np.ndarray:
        """The rectangle's 4 corners as a 4×2 float array of (x, y), in order around the rectangle."""
        c = np.asarray(self.center)
        a = self.axis * self.width / 2.0
        n = np.array([-self.axis[1], self.axis[0]]) * self.jaw / 2.0
        return np.stack([c - a - n, c + a - n, c + a + n, c - a + n])

    def scaled(self, s: float, offset: tuple[float, float] = (0.0, 0.0)) -> "Grasp2D":
        """The grasp with all pixel quantities scaled by ``s`` then shifted by ``offset`` (x, y)."""
        return Grasp2D(
            (self.center[0] * s + offset[0], self.center[1] * s + offset[1]),
            self.angle, self.width * s, self.jaw * s, self.quality,
        )

    # --- Jacquard rows: "x;y;theta_deg;w;h" -------------------------------------------------------
    @classmethod
    def from_jacquard_row(cls, row: str | list[float] | tuple[float, ...]) -> "Grasp2D":
        """Parse a Jacquard row ``x;y;theta_deg;w;h``.

        Jacquard's theta is in degrees, measured in image coordinates (y down) exactly like gflab's
        angle: a positive angle turns the opening axis towards +y. Checked geometrically on the real
        Jacquard samples: with this sign 83 % of jaw endpoints fall off the object mask, with the
        sign flipped only 63 % (see tests/data/test_jacquard.py).
        """
        if isinstance(row, str):
            parts = [p for p in row.strip().split(";") if p != ""]
            if len(parts) != 5:
                raise ValueError(f"a Jacquard grasp row needs 5 ';'-separated numbers, got {row!r}")
            vals = [float(p) for p in parts]
        else:
            vals = [float(v) for v in row]
        x, y, theta_deg, w, h = vals
        return cls((x, y), math.radians(theta_deg), w, h)

    def to_jacquard_row(self) -> str:
        """Format as a Jacquard row ``x;y;theta_deg;w;h`` (inverse of :meth:`from_jacquard_row`)."""
        return (f"{self.center[0]:.2f};{self.center[1]:.2f};{math.degrees(self.angle):.2f};"
                f"{self.width:.2f};{self.jaw:.2f}")

    # --- Cornell rectangles: 4 corner points ------------------------------------------------------
    @classmethod
    def from_cornell_corners(cls, pts: np.ndarray) -> "Grasp2D":
        """Build from Cornell's 4 corners (4×2 of (x, y)); the first edge (p0→p1) is the jaw opening.

        In Cornell's ``cpos`` files, the edge p0→p1 and p2→p3 are the gripper plates' travel direction
        (opening), p1→p2 the jaw size.
        """
        pts = np.asarray(pts, dtype=np.float64).reshape(4, 2)
        if not np.all(np.isfinite(pts)):
            raise ValueError("Cornell rectangle has non-finite corners")
        center = pts.mean(axis=0)
        d_open = pts[1] - pts[0]
        width = float(np.hypot(*d_open))
        jaw = float(np.hypot(*(pts[2] - pts[1])))
        angle = math.atan2(d_open[1], d_open[0])
        return cls((center[0], center[1]), angle, width, jaw)

    def to_cornell_corners(self) -> np.ndarray:
        """The 4 corners in Cornell order (4×2): p0→p1 along the opening axis."""
        return self.corners()


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a colour-aligned depth camera (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        """3×3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def deproject(self, u: np.ndarray | float, v: np.ndarray | float, z: np.ndarray | float) -> np.ndarray:
        """Pixels (u, v) at depth z (m) to camera-frame points (..., 3) in metres."""
        u, v, z = np.asarray(u, float), np.asarray(v, float), np.asarray(z, float)
        return np.stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z], axis=-1)

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) to pixels (..., 2) of (u, v)."""
        p = np.asarray(p_cam, float)
        return np.stack([self.fx * p[..., 0] / p[..., 2] + self.cx,
                         self.fy * p[..., 1] / p[..., 2] + self.cy], axis=-1)


@dataclass(frozen=True)
class Capture:
    """An RGB-D capture.

    Attributes:
        color: H×W×3 uint8 RGB.
        depth: H×W float32 metres, 0 where invalid.
        intrinsics: the colour camera's pinhole model (depth is aligned to colour).
        T_base_camera: 4×4 camera pose in the robot base frame, or None when unknown.
        scene: ground truth of synthetic captures (parsed ``scene.json``), or None.
        path: folder it was loaded from, if any.
        depth_scale: raw depth units per metre of the source file.
        device: free-text camera name from ``camera.json``.
    """

    color: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    T_base_camera: np.ndarray | None = None
    scene: dict[str, Any] | None = None
    path: str | None = None
    depth_scale: float = 1000.0
    device: str | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the images."""
        return (int(self.depth.shape[0]), int(self.depth.shape[1]))


@dataclass(frozen=True)
class Robustness:
    """How well a refined grasp tolerates the errors of a real execution, from the cloud alone
    (:mod:`gflab.lift.robustness`).

    Attributes:
        perturbation_share: share (0–1) of the small perturbations of the grasp (±3 mm across and along the closing
            line, ±5° yaw, ±5 mm depth) whose pads still close on the object with antipodal contacts, within the
            stroke and above the table.
        com_offset_m: distance in the table plane from the closing line to the object's estimated centre of mass,
            across the line (tcp y), metres.
        object_extent_m: the object's extent across the closing line (tcp y), metres.
        stroke_margin_m: what the stroke leaves beyond the object width, metres.
        score: the rank score (higher first): ``0.25·quality + 0.75·perturbation_share·max(0, 1 − com_share / 0.5)``
            times the pads factor (:func:`gflab.lift.robustness.pads_factor`).
        com_along_m: distance in the table plane from the tcp to the object's estimated centre of mass along the
            closing line (tcp x), metres; it lies between the contacts while below half the object width.
    """

    perturbation_share: float
    com_offset_m: float
    object_extent_m: float
    stroke_margin_m: float
    score: float
    com_along_m: float

    @property
    def com_share(self) -> float:
        """``com_offset_m`` as a share of ``object_extent_m`` (0 = through the centre of mass)."""
        return float(self.com_offset_m / max(self.object_extent_m, 1e-6))


@dataclass(frozen=True)
class GraspPose:
    """A 6-DoF parallel-jaw grasp.

    Attributes:
        T_base_tcp: 4×4 tcp pose in the robot base frame (z = approach, x = closing direction,
            origin between the finger pads at the grasp depth).
        width_m: the object's width across the closing line, metres (distance between the contact points); the
            jaw opens wider than this on the approach (:meth:`gflab.robot.spec.GripperSpec.opening`).
        quality: detector score.
        grasp2d: the image grasp it was lifted from.
        T_camera_tcp: the same pose in the camera frame.
        depth_m: camera depth of the grasp centre, metres.
        object_id: the cloud cluster it closes on (-1 when unknown).
        robustness: its :class:`Robustness` (None when it was not scored, e.g. read from an older run).
        source: ``"network"`` (a detector peak) or ``"analytic"`` (a line across an object's axis through its
            estimated centre of mass, :mod:`gflab.lift.analytic`).
    """

    T_base_tcp: np.ndarray
    width_m: float
    quality: float
    grasp2d: Grasp2D
    T_camera_tcp: np.ndarray
    depth_m: float = 0.0
    object_id: int = -1
    robustness: Robustness | None = None
    source: str = "network"


@dataclass(frozen=True)
class JointTrajectory:
    """A time-parametrised arm trajectory sampled at a fixed rate.

    Attributes:
        t: (N,) seconds from the start.
        q: (N, 6) joint positions, rad.
        qd: (N, 6) joint velocities, rad/s.
        qdd: (N, 6) joint accelerations, rad/s².
        gripper: (N,) commanded jaw opening, metres.
        phases: phase name -> (t_start, t_end) seconds, in execution order.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    gripper: np.ndarray
    phases: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Total duration, seconds."""
        return float(self.t[-1]) if len(self.t) else 0.0


@dataclass(frozen=True)
class GraspPlan:
    """A planned grasp: the trajectory plus the key configurations.

    Attributes:
        trajectory: the full timed motion (home → pre-grasp → approach → close → lift → retreat).
        q_grasp: (6,) configuration at the grasp pose, rad.
        T_base_tcp: 4×4 target grasp pose actually used (after the gripper's pi symmetry).
        width_m: jaw opening at approach, metres.
        approach_m: length of the straight approach, metres.
        lift_m: length of the straight lift, metres.
    """

    trajectory: JointTrajectory
    q_grasp: np.ndarray
    T_base_tcp: np.ndarray
    width_m: float
    approach_m: float
    lift_m: float


@dataclass(frozen=True, eq=False)
class ReplayFrames:
    """What a physics replay recorded, as columns over M recorded samples (base frame, SI units).

    Attributes:
        t: (M,) trajectory time of each sample, s (0 = trajectory start).
        q: (M, D) positions of all active joints of the simulated robot (arm then fingers), rad / m.
        joint_names: (D,) names of those joints.
        link_names: (L,) robot link names; link_T: (M, L, 4, 4) ``T_base_link``.
        object_names: (K,) object names; object_T: (M, K, 4, 4) ``T_base_object``.
        tcp_T: (M, 4, 4) ``T_base_tcp``.
        images: rendered RGB frames (H×W×3 uint8) of the sim camera, when rendered; image_t: (len(images),) s.
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...]
    link_names: tuple[str, ...]
    link_T: np.ndarray
    object_names: tuple[str, ...]
    object_T: np.ndarray
    tcp_T: np.ndarray
    images: tuple[np.ndarray, ...] = ()
    image_t: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        M = len(np.asarray(self.t).reshape(-1))
        L, K = len(self.link_names), len(self.object_names)
        for name, arr, shape in (("link_T", self.link_T, (M, L, 4, 4)), ("object_T", self.object_T, (M, K, 4, 4)),
                                 ("tcp_T", self.tcp_T, (M, 4, 4))):
            if np.shape(arr) != shape:
                raise ValueError(f"ReplayFrames.{name}: expected shape {shape}, got {np.shape(arr)}")
        if np.shape(self.q)[:1] != (M,) or len(self.images) != len(np.asarray(self.image_t).reshape(-1)):
            raise ValueError("ReplayFrames: q needs one row per sample and image_t one time per image")

    def __len__(self) -> int:
        return int(len(self.t))


@dataclass(frozen=True)
class ReplayResult:
    """Outcome of a physics replay of a grasp plan.

    Attributes:
        success: the object rose at least ``min_lift`` and stayed between the fingers after the hold.
        lift_height_m: the object's final height gain, metres.
        t: (N,) sim time of the logged samples, seconds.
        object_height: (N,) grasped object's centre height above its start, metres.
        finger_gap: (N,) distance between the finger pads, metres.
        reason: the judge's outcome (:data:`gflab.sim.judge.REPLAY_OUTCOMES`), e.g. "ok", "slipped", "not lifted".
        object_id: which object the grasp targeted (scene id), if known.
        frames: the recorded poses (for the recording), or None.
        extra: scalar diagnostics of the trial (see :func:`gflab.sim.replay.replay_plan`).
    """

    success: bool
    lift_height_m: float
    t: np.ndarray
    object_height: np.ndarray
    finger_gap: np.ndarray
    reason: str = "ok"
    object_id: str | None = None
    frames: ReplayFrames | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    """The scene as planning, the simulator and the recording see it: points, table and objects in the base frame.

    Made from a detection (:meth:`DetectResult.geometry`) and saved in a run folder (``geometry.npz``, see
    :mod:`gflab.runs`), so a replay needs neither the weights nor a new detection.

    Attributes:
        points: (N, 3) the downsampled cloud, base frame, metres; colors: (N, 3) RGB in [0, 1].
        table_normal: (3,) unit normal of the table plane (up), base frame, or None when no table was found.
        table_origin: (3,) a point on the table plane, base frame, or None.
        object_names: one name per object cluster (``cluster_<id>``).
        object_points: per object, (M_i, 3) its visible points, base frame.
        camera_position: (3,) the camera's optical centre, base frame (what was hidden lies behind the points as
            seen from there), or None.
        normals: (N, 3) unit normals of ``points``, base frame, turned towards the camera (the scene cloud's own,
            :func:`gflab.pointcloud.build_scene_cloud`), or None (estimated again where needed).
        walls: index arrays into ``points`` of the container walls the scene cloud's clustering left out of the
            objects (:attr:`gflab.pointcloud.scene.SceneCloud.walls`), or None (searched again where needed:
            :func:`gflab.pointcloud.reconstruct.scene_walls`).
    """

    points: np.ndarray
    colors: np.ndarray
    table_normal: np.ndarray | None
    table_origin: np.ndarray | None
    object_names: tuple[str, ...] = ()
    object_points: tuple[np.ndarray, ...] = ()
    camera_position: np.ndarray | None = None
    normals: np.ndarray | None = None
    walls: tuple[np.ndarray, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.object_names) != len(self.object_points):
            raise ValueError("SceneGeometry: one name per object point set")
        if self.normals is not None and np.shape(self.normals) != np.shape(self.points):
            raise ValueError("SceneGeometry: one normal per point")
        n = len(np.asarray(self.points).reshape(-1, 3))
        if self.walls is not None and any(len(w) and (np.min(w) < 0 or np.max(w) >= n) for w in self.walls):
            raise ValueError("SceneGeometry: a wall index outside the points")

    @property
    def table_offset(self) -> float:
        """``n · p`` of the table plane (its height along its normal, metres); 0 without a table."""
        if self.table_normal is None or self.table_origin is None:
            return 0.0
        return float(np.asarray(self.table_normal) @ np.asarray(self.table_origin))


@dataclass(frozen=True)
class RejectedGrasp:
    """An image grasp that did not become a 6-DoF candidate, and why (e.g. "object wider than the stroke")."""

    grasp2d: Grasp2D
    reason: str

    def to_json(self) -> dict[str, Any]:
        """The ``rejected`` record of ``grasp.json``."""
        g = self.grasp2d
        return {"pixel": [float(g.center[0]), float(g.center[1])], "angle_rad": float(g.angle),
                "width_px": float(g.width), "quality": float(g.quality), "reason": self.reason}


@dataclass(frozen=True)
class PlanAttempt:
    """One candidate tried by the planner.

    Attributes:
        rank: the candidate's 1-based rank.
        ok: it gave a plan.
        reason: why not ("reach", "ik", "collision", or "gripper collides": the gripper check flagged it, so it was
            not planned), None when ok.
        error: the planner's message, None when ok.
    """

    rank: int
    ok: bool
    reason: str | None = None
    error: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``attempts`` record of ``grasp.json``."""
        d: dict[str, Any] = {"rank": self.rank, "ok": self.ok}
        if not self.ok:
            d.update(reason=self.reason, error=self.error)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "PlanAttempt":
        """Inverse of :meth:`to_json`."""
        return cls(int(d["rank"]), bool(d["ok"]), d.get("reason"), d.get("error"))
