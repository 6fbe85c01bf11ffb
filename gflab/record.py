"""Rerun recordings of a gflab run: one explicit ``RecordingStream`` per run, an entity tree that mirrors
the scene, and ``log_*`` helpers that take plain numpy arrays and :mod:`gflab.types` values.

Written against rerun-sdk 0.41. Nothing here touches Rerun's global or thread-local recording: every
helper logs to the stream of the :class:`Recorder` (or a ``rr.RecordingStream``) it is given.

Entity tree (all 3D entities in the robot ``base`` frame, metres, right-handed, Z up)::

    world                              ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/table                        Transform3D (z = plane normal) + a thin Boxes3D slab
    world/camera                       Transform3D = T_base_camera
    world/camera/image                 Pinhole (OpenCV RDF) + Image (RGB)
    world/camera/image/depth           DepthImage (meter = 1.0)
    world/camera/image/grasps          LineStrips2D rectangles, one label per place ("#1 q=0.93", "#2,#5 q=0.81")
    world/camera/image/grasps/plates   LineStrips2D, the two finger-plate edges of each rectangle
    world/camera/image/rejected        LineStrips2D, the image grasps that did not become candidates (grey)
    world/points                       Points3D (colours)
    world/objects/<k>                  Points3D of cluster k + world/objects/<k>/bbox (Boxes3D, AABB)
    world/grasp/best                   Transform3D = T_base_tcp + TransformAxes3D + finger Boxes3D + outline, labelled
                                       with the object width and the jaw opening
    world/grasp/candidates             LineStrips3D gripper outlines of the other candidates
    world/plan/tcp_path                LineStrips3D of the planned tcp positions
    world/robot/<link>                 Transform3D = T_base_link over sim_time (+ static geometry children)
    world/sim_objects/<name>           Transform3D = T_base_object over sim_time (+ static geometry children)
    maps/quality|angle|width|...       DepthImage used as a colour-mapped scalar field (raw values kept)
    plots/joints/q<i>                  Scalars, replayed joint positions (rad) over sim_time
    plots/plan/q<i>, plots/plan/gripper  Scalars, the planned trajectory over sim_time
    plots/object_height, plots/finger_gap  Scalars (m) over sim_time
    stages                             TextLog, one line per pipeline stage
    summary                            TextDocument (markdown, static)
    legend                             TextDocument (markdown, static): the camera panel's legend, overlay.png's lines

Timelines:

- ``stage`` (sequence): 0 capture, 1 pointcloud, 2 detect, 3 lift, 4 plan, 5 replay (see :data:`STAGES`).
- ``sim_time`` (duration, seconds). Everything logged before the replay is stamped ``sim_time = 0`` by
  :func:`log_stage`, so the capture, the cloud and the grasps stay visible while scrubbing the replay;
  the replay is stamped ``stage = 5`` so its final state shows on the stage timeline.

Grasps take their colours from :data:`gflab.viz.overlay.GRASP_COLOURS` (the executed one blue, the other
candidates orange, rejected grey), the same as ``overlay.png``.

Wall-clock ``log_time``/``log_tick`` timelines are disabled, so a recording depends only on its inputs.

View a saved file with ``rerun run.rrd`` (the viewer ships with the ``rerun-sdk`` wheel).
"""

from __future__ import annotations

import os
import re
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gflab.errors import GflabError
from gflab.geometry import R_to_quat_xyzw, transform_points
from gflab.types import (Capture, Grasp2D, GraspPlan, GraspPose, JointTrajectory, ReplayFrames, ReplayResult,
                         SceneGeometry)
from gflab.viz.overlay import GRASP_COLOURS, legend_markdown, place_labels, width_words

__all__ = [
    "STAGES", "Recorder", "default_blueprint", "entity_name",
    "log_stage", "log_capture", "log_pointcloud", "log_table_plane", "log_clusters",
    "log_maps", "log_grasps_2d", "log_grasp_pose", "log_grasp_candidates", "log_trajectory",
    "log_joint_trajectory", "log_replay", "log_replay_result", "log_summary", "record_run", "workspace_eye",
    "sim_object_meshes",
]

#: Pipeline stages on the ``stage`` timeline.
STAGES: dict[str, int] = {"capture": 0, "pointcloud": 1, "detect": 2, "lift": 3, "plan": 4, "replay": 5}

#: Length of the stem drawn behind the gripper's housing face (metres; a drawing aid only).
STEM_LENGTH = 0.06


def _gripper_drawing() -> tuple[tuple[float, float, float], float, float]:
    """(pad half extents (3,), fingertip z, housing-face z) of the robot declaration's gripper, tcp frame, metres."""
    from gflab.robot.spec import robot_spec

    g = robot_spec().gripper
    half = tuple(float(v) / 2.0 for v in g.pad_size_m)
    return half, g.pad_length_m / 2.0, -g.palm_gap_m  # type: ignore[return-value]


def _grasp_colour(i: int, executed: int | None) -> np.ndarray:
    """The colour of candidate ``i`` (:data:`~gflab.viz.overlay.GRASP_COLOURS`, shared with ``overlay.png``)."""
    return np.array(GRASP_COLOURS["executed" if i == executed else "candidate"], dtype=np.uint8)


_CLUSTER_COLORS = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                            [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212]],
                           dtype=np.uint8)

#: Per-map viewer colormap and value range (None: the map's own min/max).
_MAP_STYLE: dict[str, tuple[str, tuple[float, float] | None]] = {
    "quality": ("viridis", (0.0, 1.0)),
    "angle": ("twilight", (-np.pi / 2, np.pi / 2)),  # cyclic: angles are equal modulo pi
    "cos2": ("spectral", (-1.0, 1.0)),
    "sin2": ("spectral", (-1.0, 1.0)),
    "width": ("inferno", None),
}


class Recorder:
    """One Rerun recording of a gflab run, on its own ``rr.RecordingStream`` (never the global one).

    Data is buffered in memory until :meth:`save` writes it, with the blueprint, to an ``.rrd`` file.

    Args:
        application_id: Rerun application id (recordings of the same id share a viewer blueprint).
        recording_name: human-readable name shown in the viewer's recording list (e.g. the scene name).
        recording_id: stable id; a fresh UUID4 when None.
        blueprint: send :func:`default_blueprint` as the file's default blueprint on :meth:`save`.
        eye: ``(position (3,), look target (3,))`` of the 3-D view's eye in the base frame, metres (attribute, may
            be set after construction); None lets the viewer frame everything (a real capture's far background
            makes the table tiny).

    Example::

        rec = Recorder(recording_name="scene01")
        log_stage(rec, "capture"); log_capture(rec, capture)
        ...
        rec.save("runs/scene01/run.rrd")
    """

    def __init__(self, application_id: str = "gflab", recording_name: str | None = None, *,
                 recording_id: str | None = None, blueprint: bool = True,
                 eye: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.application_id = application_id
        self.recording_name = recording_name
        self.stream = rr.RecordingStream(application_id, recording_id=recording_id or uuid.uuid4().hex,
                                         make_default=False, make_thread_default=False)
        self.stream.set_log_time_enabled(False)
        self.stream.set_log_tick_enabled(False)
        if recording_name:
            self.stream.send_recording_name(recording_name)
        self.blueprint = blueprint
        self.eye = eye
        self.saved_path: Path | None = None
        self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    @property
    def recording_id(self) -> str:
        """The recording id (UUID hex unless given)."""
        return self.stream.get_recording_id()

    def log(self, entity: str, *archetypes: Any, static: bool = False) -> None:
        """Log archetypes to ``entity`` on this recording (a thin pass-through to ``RecordingStream.log``)."""
        self.stream.log(entity, *archetypes, static=static)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write everything logged so far (and the default blueprint) to an ``.rrd`` file and close it.

        The file is written to ``<path>.tmp-<pid>`` then renamed, so ``path`` is either absent or complete.
        Rerun replays its in-memory buffer into the file sink, flushes, and writes the footer when the sink
        is disconnected. A Recorder is saved once; log calls after :meth:`save` are not recorded.

        Returns:
            The final path.

        Raises:
            GflabError: the recording was already saved, Rerun is disabled (``RERUN=off``), or the file
                could not be written.
        """
        if self.saved_path is not None:
            raise GflabError(f"recording {self.recording_name or self.recording_id} was already saved to "
                             f"{self.saved_path}; create a new Recorder to write another file")
        path = Path(path)
        if not self.stream.is_enabled():
            raise GflabError(f"cannot write {path}: Rerun logging is disabled (the RERUN environment variable "
                             "is set to off)")
        from gflab.fileio import atomic_path

        try:
            with atomic_path(path) as tmp:
                self.stream.save(tmp, default_blueprint=default_blueprint(self.eye) if self.blueprint else None)
                self.stream.flush()
                self.stream.disconnect()  # finalises the file sink (writes the rrd footer)
                if not tmp.is_file() or tmp.stat().st_size == 0:
                    raise GflabError(f"Rerun wrote no data to {tmp}")
        except OSError as e:
            raise GflabError(f"cannot write recording {path}: {e}") from e
        self.saved_path = path
        return path

    def __repr__(self) -> str:
        return f"Recorder(application_id={self.application_id!r}, recording_name={self.recording_name!r})"


RecLike = Recorder | rr.RecordingStream


def _stream(rec: RecLike) -> rr.RecordingStream:
    if isinstance(rec, Recorder):
        return rec.stream
    if isinstance(rec, rr.RecordingStream):
        return rec
    raise TypeError(f"expected a gflab.record.Recorder or rerun.RecordingStream, got {type(rec).__name__}")


def entity_name(name: str) -> str:
    """A single, readable entity-path part from a link/object name (anything but ``[A-Za-z0-9_.-]`` -> ``_``)."""
    s = re.sub(r"[^A-Za-z0-9_.\-]", "_", str(name)).strip("_")
    return s or "unnamed"


def _colors_u8(colors: np.ndarray | None, n: int, what: str) -> np.ndarray | None:
    if colors is None:
        return None
    c = np.asarray(colors)
    if c.ndim != 2 or c.shape[0] != n or c.shape[1] not in (3, 4):
        raise ValueError(f"{what}: colours must be ({n}, 3) or ({n}, 4), got {c.shape}")
    if c.dtype == np.uint8:
        return c
    if np.issubdtype(c.dtype, np.floating):
        return np.clip(np.round(c * 255.0), 0, 255).astype(np.uint8)
    return np.clip(c, 0, 255).astype(np.uint8)


def _points(points: np.ndarray, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{what}: points must be (N, 3), got {p.shape}")
    return p


def _T(T: np.ndarray, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{what}: expected a finite 4x4 transform, got shape {T.shape}")
    return T


def _transform(T: np.ndarray) -> rr.Transform3D:
    """``rr.Transform3D`` from a 4x4 ``T_parent_child`` (rotation passed as a 3x3 matrix, row-major)."""
    return rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3])


def mat3x3_column(R: np.ndarray) -> Any:
    """(N, 3, 3) rotation matrices as the Arrow column of ``rr.Transform3D.columns(mat3x3=...)``: float32,
    column-major, the very array Rerun's converter makes (it converts matrix by matrix in Python: about 3 ms per
    600 samples, against 0.2 ms here)."""
    import pyarrow as pa

    R = np.asarray(R, np.float32).reshape(-1, 3, 3)
    flat = np.ascontiguousarray(R.transpose(0, 2, 1)).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(flat, type=rr.components.TransformMat3x3Batch._ARROW_DATATYPE)


def _quats(Rs: Sequence[np.ndarray]) -> list[rr.Quaternion]:
    return [rr.Quaternion(xyzw=R_to_quat_xyzw(R)) for R in Rs]


# ------------------------------------------------------------------------------------------------------
# time
# ------------------------------------------------------------------------------------------------------
def log_stage(rec: RecLike, index: int | str, name: str | None = None) -> int:
    """Move the recording to pipeline stage ``index`` (int or a :data:`STAGES` name).

    Sets ``stage = index`` and ``sim_time = 0`` on the stream (so what follows is visible on both timelines)
    and logs a ``stages`` text line ``"<index> <name>"``.

    Returns:
        The stage index.
    """
    s = _stream(rec)
    if isinstance(index, str):
        if index not in STAGES:
            raise ValueError(f"unknown stage {index!r}; expected one of {list(STAGES)}")
        name = name or index
        index = STAGES[index]
    index = int(index)
    if name is None:
        name = next((k for k, v in STAGES.items() if v == index), f"stage {index}")
    s.set_time("stage", sequence=index)
    s.set_time("sim_time", duration=0.0)
    s.log("stages", rr.TextLog(f"{index} {name}", level=rr.TextLogLevel.INFO))
    return index



# ------------------------------------------------------------------------------------------------------
# capture, point cloud, table, clusters
# ------------------------------------------------------------------------------------------------------
def log_capture(rec: RecLike, capture: Capture, *, T_base_camera: np.ndarray | None = None,
                entity: str = "world/camera", jpeg_quality: int | None = None) -> None:
    """Log the camera pose, pinhole, colour image and depth of a capture.

    Args:
        capture: colour H×W×3 uint8 RGB, depth H×W float32 metres (0/NaN invalid), intrinsics in pixels.
        T_base_camera: 4×4 camera pose in the base frame; defaults to ``capture.T_base_camera``, else identity
            (the base frame is then the camera frame).
        entity: camera entity; the image is ``<entity>/image``, the depth ``<entity>/image/depth``.
        jpeg_quality: if given, store the colour image JPEG-compressed (smaller files), else lossless.
    """
    s = _stream(rec)
    T = T_base_camera if T_base_camera is not None else capture.T_base_camera
    T = np.eye(4) if T is None else _T(T, "log_capture T_base_camera")
    color = np.asarray(capture.color)
    depth = np.asarray(capture.depth, dtype=np.float32)
    H, W = depth.shape[:2]
    if color.shape[:2] != (H, W) or color.ndim != 3 or color.shape[2] != 3:
        raise ValueError(f"log_capture: colour {color.shape} does not match depth {depth.shape} (need H×W×3)")
    intr = capture.intrinsics
    s.log(entity, _transform(T))
    s.log(f"{entity}/image", rr.Pinhole(image_from_camera=intr.K, resolution=[intr.width, intr.height],
                                        camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1))
    img = rr.Image(color.astype(np.uint8, copy=False), color_model="RGB")
    s.log(f"{entity}/image", img.compress(jpeg_quality=jpeg_quality) if jpeg_quality else img)
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    s.log(f"{entity}/image/depth", rr.DepthImage(depth, meter=1.0, colormap="turbo"))


def log_pointcloud(rec: RecLike, points: np.ndarray, colors: np.ndarray | None = None, *,
                   entity: str = "world/points", radius: float = 0.0015) -> None:
    """Log a point cloud (N, 3) in the base frame, metres, with optional colours (N, 3) uint8 or float in [0, 1]."""
    p = _points(points, "log_pointcloud")
    _stream(rec).log(entity, rr.Points3D(p, colors=_colors_u8(colors, len(p), "log_pointcloud"), radii=radius))


def log_table_plane(rec: RecLike, normal: np.ndarray, point: np.ndarray, size: float = 0.8, *,
                    entity: str = "world/table", thickness: float = 0.005) -> None:
    """Log the table plane as a thin square slab of side ``size`` (m) whose top face is the plane.

    Args:
        normal: (3,) plane normal in the base frame (pointing up, away from the table).
        point: (3,) a point on the plane (m); the slab is centred there.
    """
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
        raise ValueError(f"log_table_plane: invalid normal {n}")
    n = n / np.linalg.norm(n)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = a - n * (a @ n)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(n, x), n], axis=1)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.asarray(point, dtype=np.float64).reshape(3)
    s = _stream(rec)
    s.log(entity, _transform(T))
    s.log(f"{entity}/slab", rr.Boxes3D(half_sizes=[[size / 2, size / 2, thickness / 2]],
                                       centers=[[0.0, 0.0, -thickness / 2]], colors=[[150, 120, 90, 160]],
                                       fill_mode="solid"))
    s.log(f"{entity}/normal", rr.Arrows3D(vectors=[[0.0, 0.0, 0.1]], colors=[[90, 90, 255]]))


def log_clusters(rec: RecLike, clusters: Sequence[np.ndarray], *, entity: str = "world/objects",
                 radius: float = 0.002) -> None:
    """Log object clusters: ``<entity>/<k>`` points (a distinct colour each) and ``<entity>/<k>/bbox`` AABBs.

    Args:
        clusters: list of (N_k, 3) point arrays in the base frame, metres.
    """
    s = _stream(rec)
    for k, pts in enumerate(clusters):
        p = _points(pts, f"log_clusters cluster {k}")
        col = _CLUSTER_COLORS[k % len(_CLUSTER_COLORS)]
        s.log(f"{entity}/{k}", rr.Points3D(p, colors=col, radii=radius))
        if len(p):
            lo, hi = p.min(axis=0), p.max(axis=0)
            s.log(f"{entity}/{k}/bbox", rr.Boxes3D(mins=[lo], sizes=[hi - lo], colors=col,
                                                   labels=[f"object {k} ({len(p)} pts)"]))


# ------------------------------------------------------------------------------------------------------
# detection
# ------------------------------------------------------------------------------------------------------
def log_maps(rec: RecLike, maps: Mapping[str, np.ndarray], *, entity: str = "maps") -> None:
    """Log per-pixel prediction maps as colour-mapped scalar images ``<entity>/<name>``.

    Each H×W map is logged as a ``DepthImage`` with ``meter = 1`` used purely as a colour-mapped scalar
    field (outside any pinhole, so it is never projected into 3D); hovering shows the raw value. Known
    names get a fixed colormap and range: quality viridis [0, 1], angle twilight [-pi/2, pi/2] (cyclic),
    cos2/sin2 spectral [-1, 1], width inferno (own range, pixels or metres as given).
    """
    s = _stream(rec)
    for name, m in maps.items():
        a = np.asarray(m, dtype=np.float32)
        if a.ndim == 3 and a.shape[0] == 1:
            a = a[0]
        if a.ndim != 2:
            raise ValueError(f"log_maps: map {name!r} must be H×W, got {a.shape}")
        a = np.where(np.isfinite(a), a, 0.0).astype(np.float32)
        cmap, rng = _MAP_STYLE.get(name, ("viridis", None))
        if rng is None:
            lo, hi = float(a.min()), float(a.max())
            rng = (lo, hi if hi > lo else lo + 1.0)
        s.log(f"{entity}/{entity_name(name)}", rr.DepthImage(a, meter=1.0, colormap=cmap, depth_range=rng))


def log_grasps_2d(rec: RecLike, grasps: Sequence[Grasp2D], *, entity: str = "world/camera/image/grasps",
                  radius: float = 1.5, executed: int | None = 0, rejected: Sequence[Grasp2D] = ()) -> None:
    """Log ranked image grasps as rectangles (closed line strips), one label per place (``"#1 q=0.93"``,
    ``"#2,#5 q=0.81"``: :func:`gflab.viz.overlay.place_labels`, as ``overlay.png``).

    Rotated rectangles are drawn as ``LineStrips2D`` (``Boxes2D`` cannot rotate); the two finger-plate edges
    (across the opening axis) go to ``<entity>/plates``, thicker. The executed grasp (index ``executed``, None: none)
    is blue, the others orange; ``rejected`` image grasps go to ``world/camera/image/rejected``, thin and grey.
    Pixel coordinates (x right, y down) of the image under the camera pinhole.
    """
    s = _stream(rec)
    rects, plates, colors, plate_colors = [], [], [], []
    labels = [""] * len(grasps)
    for i, text, _ in place_labels(grasps, executed, quality_format="q={:.2f}"):
        labels[i] = text
    for i, g in enumerate(grasps):
        c = g.corners()  # c-a-n, c+a-n, c+a+n, c-a+n (a: opening axis)
        rects.append(np.vstack([c, c[:1]]))
        plates += [c[[1, 2]], c[[3, 0]]]
        col = _grasp_colour(i, executed)
        colors.append(col)
        plate_colors += [col, col]
    parent = entity.rsplit("/", 1)[0] if "/" in entity else entity
    if rejected:
        s.log(f"{parent}/rejected", rr.LineStrips2D([np.vstack([g.corners(), g.corners()[:1]]) for g in rejected],
                                                    colors=[GRASP_COLOURS["rejected"]], radii=radius / 2,
                                                    draw_order=19.0))
    if not rects:
        s.log(entity, rr.Clear(recursive=True))
        return
    s.log(entity, rr.LineStrips2D(rects, colors=colors, labels=labels, radii=radius, show_labels=True,
                                  draw_order=20.0))
    s.log(f"{entity}/plates", rr.LineStrips2D(plates, colors=plate_colors, radii=radius * 2, draw_order=21.0))


def _gripper_outline(width_m: float) -> list[np.ndarray]:
    """Gripper outline in the tcp frame: a U (fingers along -z, palm bar along x) and a stem."""
    w = float(width_m) / 2.0
    _, tip, palm = _gripper_drawing()
    u = np.array([[-w, 0, tip], [-w, 0, palm], [w, 0, palm], [w, 0, tip]])
    stem = np.array([[0, 0, palm], [0, 0, palm - STEM_LENGTH]])
    return [u, stem]


def log_grasp_pose(rec: RecLike, T_base_tcp: np.ndarray, opening_m: float, *, entity: str = "world/grasp/best",
                   label: str | None = None, quality: float | None = None, object_width_m: float | None = None,
                   rank: int | None = None) -> None:
    """Log the chosen 6-DoF grasp: ``Transform3D`` = T_base_tcp, tcp axes, finger pads and an outline.

    The gripper is drawn in the tcp frame at its jaw opening ``opening_m`` (what the planner commands): z =
    approach, x = closing direction, pads at x = ±opening/2. The label names the widths: ``"grasp #1 q=0.93:
    object width 32.6 mm, jaw opening 52.6 mm"`` (``object_width_m``: the object's width across the closing line).
    """
    T = _T(T_base_tcp, "log_grasp_pose T_base_tcp")
    s = _stream(rec)
    s.log(entity, _transform(T), rr.TransformAxes3D(axis_length=0.05))
    w = float(opening_m) / 2.0
    pad_half = _gripper_drawing()[0]
    hx = pad_half[0]
    head = "grasp" + (f" #{rank}" if rank is not None else "") + (f" q={quality:.2f}" if quality is not None else "")
    words = (width_words(object_width_m, opening_m) if object_width_m is not None
             else f"jaw opening {1000 * float(opening_m):.1f} mm")
    text = label or f"{head}: {words}"
    col = [list(GRASP_COLOURS["executed"])]
    s.log(f"{entity}/fingers", rr.Boxes3D(half_sizes=[pad_half, pad_half],
                                          centers=[[-w - hx, 0, 0], [w + hx, 0, 0]],
                                          colors=col, fill_mode="solid"))
    s.log(f"{entity}/outline", rr.LineStrips3D(_gripper_outline(opening_m), colors=col, radii=0.002,
                                               labels=[text, ""], show_labels=True))


def log_grasp_candidates(rec: RecLike, poses: Sequence[np.ndarray | GraspPose],
                         widths_m: Sequence[float] | None = None, qualities: Sequence[float] | None = None, *,
                         entity: str = "world/grasp/candidates", executed: int | None = None) -> None:
    """Log candidate 6-DoF grasps as gripper outlines in the base frame, labelled ``"#k q=…"``, each open at its
    jaw opening (the executed one, index ``executed``, blue; the others orange).

    Args:
        poses: 4×4 ``T_base_tcp`` arrays or :class:`GraspPose` values (their quality is then used, and their jaw
            opening is the robot's ``gripper.opening`` of their object width, as the planner's).
        widths_m: jaw openings (m) for array poses (default 0.08).
        qualities: scores for the labels.
    """
    from gflab.robot.spec import robot_spec

    gripper = robot_spec().gripper
    strips, labels, colors = [], [], []
    for i, P in enumerate(poses):
        if isinstance(P, GraspPose):
            T, w, q = P.T_base_tcp, gripper.opening(P.width_m), P.quality
        else:
            T = P
            w = widths_m[i] if widths_m is not None else 0.08
            q = qualities[i] if qualities is not None else None
        T = _T(T, f"log_grasp_candidates pose {i}")
        col = _grasp_colour(i, executed)
        for j, part in enumerate(_gripper_outline(w)):
            strips.append(transform_points(T, part))
            labels.append((f"#{i + 1}" + (f" q={q:.2f}" if q is not None else "")) if j == 0 else "")
            colors.append(col)
    s = _stream(rec)
    if not strips:
        s.log(entity, rr.Clear(recursive=True))
        return
    s.log(entity, rr.LineStrips3D(strips, colors=colors, labels=labels, radii=0.001, show_labels=False))


# ------------------------------------------------------------------------------------------------------
# plan and replay
# ------------------------------------------------------------------------------------------------------
def _time_index(t: np.ndarray, stage: int | None) -> list[rr.TimeColumn]:
    idx = [rr.TimeColumn("sim_time", duration=np.asarray(t, dtype=np.float64))]
    if stage is not None:
        idx.append(rr.TimeColumn("stage", sequence=np.full(len(t), stage, dtype=np.int64)))
    return idx


def _scalar_series(s: rr.RecordingStream, entity: str, t: np.ndarray, values: np.ndarray, name: str,
                   stage: int | None) -> None:
    s.log(entity, rr.SeriesLines(names=[name]), static=True)
    s.send_columns(entity, indexes=_time_index(t, stage),
                   columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))


def log_trajectory(rec: RecLike, t: np.ndarray, q: np.ndarray, tcp_positions: np.ndarray,
                   gripper: np.ndarray | None = None, *, entity: str = "world/plan/tcp_path",
                   plots: str = "plots/plan", stage: int | None = STAGES["plan"]) -> None:
    """Log a planned trajectory: the tcp path in 3D and the planned joints/gripper as scalars over sim_time.

    Args:
        t: (N,) seconds from the start of the plan (the replay tracks it from sim_time 0).
        q: (N, J) joint positions, rad -> ``<plots>/q<i>``.
        tcp_positions: (N, 3) tcp positions in the base frame, m -> one ``LineStrips3D`` at ``entity``.
        gripper: (N,) commanded jaw opening, m -> ``<plots>/gripper``.
        stage: value of the ``stage`` index stamped on the scalar rows (None: sim_time only).
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] != len(t):
        raise ValueError(f"log_trajectory: q must be (N={len(t)}, J), got {q.shape}")
    p = _points(tcp_positions, "log_trajectory tcp_positions")
    if len(p) != len(t):
        raise ValueError(f"log_trajectory: tcp_positions has {len(p)} rows, t has {len(t)}")
    s = _stream(rec)
    s.log(entity, rr.LineStrips3D([p], colors=[[0, 200, 255]], radii=0.0015))
    if len(p):
        s.log(f"{entity}/ends", rr.Points3D(p[[0, -1]], colors=[[0, 200, 255], [255, 60, 60]], radii=0.006,
                                            labels=["start", "end"]))
    for i in range(q.shape[1]):
        _scalar_series(s, f"{plots}/q{i}", t, q[:, i], f"q{i} planned", stage)
    if gripper is not None:
        g = np.asarray(gripper, dtype=np.float64).reshape(-1)
        if len(g) != len(t):
            raise ValueError(f"log_trajectory: gripper has {len(g)} samples, t has {len(t)}")
        _scalar_series(s, f"{plots}/gripper", t, g, "gripper planned", stage)


def log_joint_trajectory(rec: RecLike, traj: JointTrajectory, tcp_positions: np.ndarray, **kw: Any) -> None:
    """:func:`log_trajectory` from a :class:`gflab.types.JointTrajectory` (plus its (N, 3) tcp positions)."""
    log_trajectory(rec, traj.t, traj.q, tcp_positions, traj.gripper, **kw)


BoxGeometry = Sequence[tuple[np.ndarray, np.ndarray]]  # [(half_extents (3,), T_link_box 4x4), ...]
MeshGeometry = tuple[np.ndarray, np.ndarray]            # (vertices (V, 3) in the link frame, faces (F, 3))


def _log_geometry(s: rr.RecordingStream, entity: str, boxes: BoxGeometry | None, mesh: MeshGeometry | None,
                  color: Sequence[int]) -> None:
    if boxes:
        half = np.array([np.asarray(h, float).reshape(3) for h, _ in boxes])
        Ts = [_T(T, f"{entity} box pose") for _, T in boxes]
        s.log(f"{entity}/boxes", rr.Boxes3D(half_sizes=half, centers=[T[:3, 3] for T in Ts],
                                            quaternions=_quats([T[:3, :3] for T in Ts]), colors=[color],
                                            fill_mode="solid"), static=True)
    if mesh is not None:
        V, F = np.asarray(mesh[0], np.float32), np.asarray(mesh[1], np.uint32)
        s.log(f"{entity}/mesh", rr.Mesh3D(vertex_positions=V, triangle_indices=F, albedo_factor=color),
              static=True)


def log_replay(rec: RecLike, frames: ReplayFrames, *, object_height: np.ndarray | None = None,
               finger_gap: np.ndarray | None = None,
               link_geometry: Mapping[str, BoxGeometry] | None = None,
               link_meshes: Mapping[str, MeshGeometry] | None = None,
               object_geometry: Mapping[str, BoxGeometry] | None = None,
               object_meshes: Mapping[str, MeshGeometry] | None = None,
               robot_entity: str = "world/robot", objects_entity: str = "world/sim_objects",
               stage: int | None = STAGES["replay"]) -> int:
    """Log a simulated replay on the ``sim_time`` timeline, column by column (one chunk per entity).

    Args:
        frames: the replay's recorded poses (:class:`gflab.types.ReplayFrames`): every link and object pose per
            sample -> ``<robot_entity>/<link>`` and ``<objects_entity>/<object>`` transforms, joint positions ->
            ``plots/joints/q<i>``, rendered images -> ``sim/camera``.
        object_height, finger_gap: optional (M,) metres -> ``plots/object_height``, ``plots/finger_gap``.
        link_geometry / object_geometry: name -> [(box half-extents (3,), T_local_box 4×4), ...], static.
        link_meshes / object_meshes: name -> (vertices (V, 3) local frame, faces (F, 3)), static.
        stage: ``stage`` index stamped on every replay row (None: sim_time only).

    Returns:
        The number of samples logged.
    """
    s = _stream(rec)
    t = np.asarray(frames.t, dtype=np.float64).reshape(-1)
    n = len(t)
    if n == 0:
        return 0
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("log_replay: frame times must be finite and non-decreasing")
    idx = _time_index(t, stage)

    def poses(names: Sequence[str], Ts: np.ndarray, root: str, boxes: Mapping[str, BoxGeometry] | None,
              meshes: Mapping[str, MeshGeometry] | None, color: Sequence[int]) -> None:
        for k, name in enumerate(names):
            Tk = np.asarray(Ts[:, k], dtype=np.float64)
            if not np.all(np.isfinite(Tk)):
                raise ValueError(f"log_replay: non-finite pose of {name!r}")
            ent = f"{root}/{entity_name(name)}"
            s.send_columns(ent, indexes=idx,
                           columns=rr.Transform3D.columns(translation=Tk[:, :3, 3], mat3x3=mat3x3_column(Tk[:, :3, :3])))
            _log_geometry(s, ent, (boxes or {}).get(name), (meshes or {}).get(name), color)

    poses(frames.link_names, frames.link_T, robot_entity, link_geometry, link_meshes, (170, 170, 185))
    poses(frames.object_names, frames.object_T, objects_entity, object_geometry, object_meshes, (230, 140, 40))
    Q = np.asarray(frames.q, dtype=np.float64).reshape(n, -1)
    for j in range(Q.shape[1]):
        _scalar_series(s, f"plots/joints/q{j}", t, Q[:, j], f"q{j}", stage)
    for key, values in (("object_height", object_height), ("finger_gap", finger_gap)):
        if values is not None:
            v = np.asarray(values, dtype=np.float64).reshape(-1)
            if len(v) != n:
                raise ValueError(f"log_replay: {key} has {len(v)} samples, frames have {n}")
            _scalar_series(s, f"plots/{key}", t, v, key, stage)
    for ti, img in zip(np.asarray(frames.image_t, float).reshape(-1), frames.images):
        s.set_time("sim_time", duration=float(ti))
        if stage is not None:
            s.set_time("stage", sequence=int(stage))
        s.log("sim/camera", rr.Image(np.asarray(img, np.uint8), color_model="RGB"))
    return n


def log_replay_result(rec: RecLike, result: ReplayResult, **kw: Any) -> int:
    """:func:`log_replay` of a :class:`gflab.types.ReplayResult` (its frames, object height and finger gap);
    ``kw`` are passed on (geometry, entities, stage). Returns the number of samples logged (0 without frames)."""
    if result.frames is None:
        return 0
    return log_replay(rec, result.frames, object_height=result.object_height, finger_gap=result.finger_gap, **kw)


# ------------------------------------------------------------------------------------------------------
# summary and blueprint
# ------------------------------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, np.ndarray):
        return np.array2string(v, precision=4, suppress_small=True, max_line_width=200)
    return str(v)


def _markdown(d: Mapping[str, Any], level: int = 0) -> list[str]:
    out: list[str] = []
    for k, v in d.items():
        pad = "  " * level
        if isinstance(v, Mapping):
            out.append(f"{pad}- **{k}**")
            out += _markdown(v, level + 1)
        elif isinstance(v, (list, tuple)) and v and all(isinstance(x, Mapping) for x in v):
            out.append(f"{pad}- **{k}**")
            for i, x in enumerate(v):
                out.append(f"{pad}  - #{i + 1}")
                out += _markdown(x, level + 2)
        else:
            out.append(f"{pad}- **{k}**: `{_fmt(v)}`")
    return out


def log_legend(rec: RecLike, lines: Sequence[tuple[str, str]], *, entity: str = "legend") -> str:
    """Log the legend of the camera panel (``(text, colour role)`` lines of :func:`gflab.viz.overlay.legend_lines`,
    the same as ``overlay.png``'s) as a static markdown ``TextDocument``; returns the markdown."""
    text = legend_markdown(lines, title="Camera panel legend")
    _stream(rec).log(entity, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    return text


def log_summary(rec: RecLike, summary: Mapping[str, Any], *, title: str = "gflab run",
                entity: str = "summary") -> str:
    """Log a (nested) dict as a markdown ``TextDocument`` (static, visible on every timeline).

    Returns:
        The markdown text.
    """
    text = "\n".join([f"# {title}", ""] + _markdown(summary)) + "\n"
    _stream(rec).log(entity, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    return text


def default_blueprint(eye: tuple[np.ndarray, np.ndarray] | None = None) -> rrb.Blueprint:
    """The default viewer layout: 3D scene | camera image, depth and maps | time series, summary.

    ``eye``: ``(position (3,), look target (3,))`` of the 3-D view's eye, base frame (m), z up; None: the viewer
    frames the whole scene. The time panel opens on the ``sim_time`` timeline.
    """
    eye_controls = None if eye is None else rrb.EyeControls3D(
        position=[float(v) for v in eye[0]], look_target=[float(v) for v in eye[1]], eye_up=[0.0, 0.0, 1.0])
    return rrb.Blueprint(
        rrb.Horizontal(
            # the depth image is left out of 3D (world/points already shows the back-projected cloud)
            rrb.Spatial3DView(origin="world", name="scene (base frame)",
                              contents=["+ $origin/**", "- world/camera/image/depth"], eye_controls=eye_controls),
            rrb.Vertical(
                rrb.Spatial2DView(origin="world/camera/image", name="camera + grasps",
                                  contents=["+ $origin/**", "- $origin/depth"]),
                rrb.TextDocumentView(origin="legend", name="legend"),
                rrb.Tabs(
                    rrb.Spatial2DView(origin="world/camera/image/depth", name="depth"),
                    rrb.Spatial2DView(origin="maps/quality", name="quality"),
                    rrb.Spatial2DView(origin="maps/angle", name="angle"),
                    rrb.Spatial2DView(origin="maps/width", name="width"),
                ),
                row_shares=[4, 1, 3],
            ),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.TimeSeriesView(origin="plots/joints", name="joints (replay)"),
                    rrb.TimeSeriesView(origin="plots/plan", name="joints (plan)"),
                ),
                rrb.TimeSeriesView(name="object height / finger gap",
                                   contents=["+ plots/object_height", "+ plots/finger_gap"]),
                rrb.Tabs(rrb.TextDocumentView(origin="summary", name="summary"),
                         rrb.TextLogView(origin="stages", name="stages")),
            ),
            column_shares=[3, 2, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )


# ------------------------------------------------------------------------------------------------------
# the recording of a run
# ------------------------------------------------------------------------------------------------------
def sim_object_meshes(objects: Sequence[Any]) -> dict[str, MeshGeometry]:
    """Name -> (vertices (V, 3), faces (F, 3)) in the object's frame: the union of the hulls of each simulated
    object's convex collision pieces (:func:`gflab.sim.scene.convex_pieces`), i.e. the shape PhysX simulates."""
    from scipy.spatial import ConvexHull, QhullError

    from gflab.sim.scene import convex_pieces

    out: dict[str, MeshGeometry] = {}
    for o in objects:
        verts, faces, n = [], [], 0
        for pv in convex_pieces(o):
            try:
                h = ConvexHull(np.asarray(pv, float))
            except QhullError:
                continue  # a flat piece draws nothing
            verts.append(h.points)
            faces.append(h.simplices + n)
            n += len(h.points)
        if verts:
            out[o.name] = (np.concatenate(verts), np.concatenate(faces))
    return out


EYE_OFFSET_M = (0.55, -0.65, 0.45)
"""Where the 3-D view's eye sits relative to what it looks at (base frame, m): in front of the robot and to its right,
above the table, so that the arm, the gripper and the objects around the grasp fill the view."""


def workspace_eye(geometry: SceneGeometry, plan: GraspPlan | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """``(eye position, look target)`` (base frame, m) for a run's 3-D view: looking at the planned grasp, or at the
    middle of the objects when there is no plan, from :data:`EYE_OFFSET_M`; None when there is neither."""
    if plan is not None:
        target = np.asarray(plan.T_base_tcp, float)[:3, 3]
    elif len(geometry.object_points) and sum(len(p) for p in geometry.object_points):
        target = np.concatenate([np.asarray(p, float).reshape(-1, 3) for p in geometry.object_points]).mean(axis=0)
    else:
        return None
    return target + np.asarray(EYE_OFFSET_M), target


def record_run(path: str | os.PathLike[str], *, name: str, geometry: SceneGeometry, capture: Capture | None,
               T_base_camera: np.ndarray | None, candidates: Sequence[GraspPose],
               maps: Mapping[str, np.ndarray] | None = None, plan: GraspPlan | None = None,
               chosen: GraspPose | None = None, replay: ReplayResult | None = None,
               summary: Mapping[str, Any] | None = None, sim_objects: Sequence[Any] | None = None,
               rejected: Sequence[Grasp2D] = (), legend: Sequence[tuple[str, str]] = ()) -> Path:
    """Log every stage of a run into one recording and save it to ``path`` (atomically).

    Args:
        name: the recording's name (the scene).
        geometry: cloud, table and objects in the base frame.
        capture: the capture (camera image and depth), or None when it is not at hand (e.g. a replay of a run
            whose capture folder moved).
        T_base_camera: the camera pose in the base frame (identity when None).
        candidates: the ranked 6-DoF candidates (their image rectangles go on the camera image).
        maps: the detector's ``quality``/``angle``/``width`` maps.
        plan, chosen: the executed plan and the candidate it was made for.
        replay: the physics replay.
        summary: a (nested) dict shown as the recording's summary document.
        sim_objects: the :class:`gflab.sim.objects.SimObject` bodies the replay simulated (true meshes or the
            reconstruction of a real capture): their collision shapes are drawn at the replayed poses
            (``world/sim_objects``), so the recording shows what the simulator grasped and lifted.
        rejected: the image grasps that did not become candidates (drawn grey on the camera image).
        legend: the camera panel's legend (:func:`log_legend`; ``overlay.png``'s lines), logged when given.
    """
    from gflab.robot.kinematics import get_robot

    rec = Recorder(recording_name=f"gflab grasp {name}", eye=workspace_eye(geometry, plan))
    T = np.eye(4) if T_base_camera is None else np.asarray(T_base_camera, float)
    log_stage(rec, "capture")
    if capture is not None:
        log_capture(rec, capture, T_base_camera=T, jpeg_quality=90)
    log_stage(rec, "pointcloud")
    log_pointcloud(rec, geometry.points, geometry.colors)
    if geometry.table_normal is not None and geometry.table_origin is not None:
        log_table_plane(rec, geometry.table_normal, geometry.table_origin)
    log_clusters(rec, list(geometry.object_points))
    log_stage(rec, "detect")
    if maps:
        log_maps(rec, {k: v for k, v in maps.items() if k in ("quality", "angle", "width")})
    executed = next((i for i, p in enumerate(candidates) if p is chosen), None) if plan is not None else None
    log_grasps_2d(rec, [p.grasp2d for p in candidates], executed=executed, rejected=rejected)
    if legend:
        log_legend(rec, legend)
    log_stage(rec, "lift")
    if candidates:
        log_grasp_candidates(rec, list(candidates), executed=executed)
    robot = get_robot()
    if plan is not None:
        log_grasp_pose(rec, plan.T_base_tcp, plan.width_m, quality=None if chosen is None else chosen.quality,
                       object_width_m=None if chosen is None else chosen.width_m,
                       rank=None if executed is None else executed + 1)
        log_stage(rec, "plan")
        log_joint_trajectory(rec, plan.trajectory, np.array([robot.fk(q)[:3, 3] for q in plan.trajectory.q]))
    if replay is not None and replay.frames is not None:
        log_stage(rec, "replay")
        meshes = sim_object_meshes(sim_objects) if sim_objects else None
        log_replay_result(rec, replay, link_geometry=robot.spec.link_boxes(), object_meshes=meshes)
    if summary:
        log_summary(rec, summary)
    return rec.save(path)
