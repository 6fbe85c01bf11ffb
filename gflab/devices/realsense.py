"""Capture folders from an Intel RealSense camera or a RealSense recording, through librealsense (``pyrealsense2``).

One reading path serves both sources: a ``rs.pipeline`` streams colour (``rgb8``) and depth (``z16``), optional
post-processing filters run on the depth (off by default), depth is aligned to colour (``rs.align(rs.stream.color)``)
and one frame pair becomes a :class:`RealSenseFrame`, which :func:`save_frame` writes as a gflab capture folder
(``color.png``, ``depth.png``, ``camera.json``; see :mod:`gflab.capture`).

- Live (:func:`capture_frame`): the camera picked by serial (or the only/first one), colour and depth at the same
  size and rate, a few warm-up frames so auto-exposure settles, then one frame pair.
- Recording (:func:`read_recording`): the recording's playback device, *not* real time (no frame is dropped while
  we process), its sensors' frames paired by time here (not by a pipeline's syncer, which under load releases a
  frame without its partner), frame ``N`` counted from 0 among those pairs. librealsense 2.59's
  recorder writes ``.db3`` (rosbag2 / sqlite); older ``.bag`` files are read where the installed librealsense still
  reads them.

Conventions written to ``camera.json``:

- intrinsics: the colour stream's profile (depth is on the colour pixel grid after alignment), each float32 value
  written as the shortest decimal that reads back as it;
- ``depth_scale``: gflab's raw units per metre = 1 / the device's metres per unit (``depth_units``), rounded to the
  7 significant digits its float32 carries (0.001 m → 1000);
- ``serial``: the camera's serial number; ``distortion``: ``{"model", "coeffs": [5]}`` of the colour stream, in
  librealsense's names (undone at load by :func:`gflab.distortion.undistort_capture_arrays`);
- ``device``: the camera's name, serial and firmware (and for a recording its file and frame).

Alignment: when the depth stream is already registered to colour (equal intrinsics and an identity extrinsic, as
in a recording of aligned frames) the depth frame is used as it is: ``rs.align`` would resample it (each depth pixel
splatted over the colour pixels its footprint covers, the nearest surface kept), which on an identical grid loses
and shifts pixels at depth edges. Otherwise ``rs.align`` does the registration.
"""

from __future__ import annotations

import json
import math
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from gflab.errors import CaptureError, GflabError
from gflab.types import CameraIntrinsics

NO_DEVICE_MESSAGE = "no RealSense device found; connect one or pass --recording FILE"
#: Colour/depth sizes ``gflab capture --size`` offers (both streams at the same size).
SIZES: dict[str, tuple[int, int]] = {"640x480": (640, 480), "1280x720": (1280, 720)}
#: Frames dropped before the one kept, so auto-exposure and the depth laser settle (1 s at 30 fps).
WARMUP_FRAMES = 30
#: Depth post-processing filters by name, applied in this order (librealsense's recommended order).
FILTERS: tuple[str, ...] = ("decimation", "spatial", "temporal", "hole_filling")
#: How long one wait for a frame set may take before a live camera counts as stalled, ms.
FRAME_TIMEOUT_MS = 5000
#: A playback that delivers nothing for this long (and has not stopped) counts as stalled, s.
PLAYBACK_STALL_S = 10.0
RECORDING_SUFFIXES = (".db3", ".bag")

__all__ = ["RealSenseFrame", "capture_frame", "read_recording", "save_frame", "list_devices", "import_realsense",
           "depth_scale_from_units", "parse_filters", "NO_DEVICE_MESSAGE", "SIZES", "FILTERS", "WARMUP_FRAMES"]


def import_realsense() -> Any:
    """The ``pyrealsense2`` module, or a :class:`GflabError` saying which extra installs it."""
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        raise GflabError(f"pyrealsense2 is not installed ({e}); install the RealSense extra: "
                         "pip install -e '.[realsense]'") from None
    return rs


def depth_scale_from_units(depth_units_m: float) -> float:
    """gflab's ``depth_scale`` (raw units per metre) from librealsense's depth units (metres per raw unit).

    The device reports its units as a float32 (0.001 reads back as 0.0010000000475); the reciprocal is rounded to
    7 significant digits, which that float carries, so 0.001 m gives exactly 1000.
    """
    u = float(depth_units_m)
    if not (math.isfinite(u) and u > 0):
        raise CaptureError(f"RealSense depth units must be a positive number of metres, got {depth_units_m!r}")
    return float(f"{1.0 / u:.7g}")


def parse_filters(names: Sequence[str] | None) -> tuple[str, ...]:
    """Filter names (comma-separated items allowed), checked against :data:`FILTERS`, in librealsense's order."""
    wanted: list[str] = []
    for item in names or ():
        for n in str(item).split(","):
            n = n.strip().lower().replace("-", "_")
            if not n:
                continue
            if n not in FILTERS:
                raise GflabError(f"unknown RealSense filter {n!r}; choose from {', '.join(FILTERS)}")
            if n not in wanted:
                wanted.append(n)
    return tuple(f for f in FILTERS if f in wanted)


@dataclass(frozen=True, eq=False)
class RealSenseFrame:
    """One colour frame and the depth aligned to it, as librealsense delivered them.

    Attributes:
        color: H×W×3 uint8 RGB.
        depth_raw: H×W uint16 depth in the device's units on the colour pixel grid; 0 = invalid.
        depth_units_m: metres per raw depth unit, as the device reports it.
        intrinsics: the colour stream's pinhole intrinsics (pixels).
        distortion_model: the colour stream's distortion model in librealsense's naming (e.g. ``"brown_conrady"``).
        distortion_coeffs: its 5 coefficients.
        serial: the camera's serial number, when it reports one.
        device: free text naming the camera (and the recording and frame for a playback).
        frame_number: the colour frame's number; timestamp_ms: its timestamp, ms.
        alignment: ``"rs.align"`` or ``"registered"`` (the depth was already on the colour grid).
        filters: the depth filters applied.
    """

    color: np.ndarray
    depth_raw: np.ndarray
    depth_units_m: float
    intrinsics: CameraIntrinsics
    distortion_model: str
    distortion_coeffs: tuple[float, ...]
    serial: str | None
    device: str
    frame_number: int = 0
    timestamp_ms: float = 0.0
    alignment: str = "rs.align"
    filters: tuple[str, ...] = field(default_factory=tuple)

    @property
    def depth_scale(self) -> float:
        """gflab's raw depth units per metre (see :func:`depth_scale_from_units`)."""
        return depth_scale_from_units(self.depth_units_m)

    def camera_json(self, T_base_camera: np.ndarray | None = None) -> dict[str, Any]:
        """The ``camera.json`` document of this frame (``T_base_camera`` 4×4 when given)."""
        K = self.intrinsics
        doc: dict[str, Any] = {"width": int(K.width), "height": int(K.height), "fx": float(K.fx), "fy": float(K.fy),
                               "cx": float(K.cx), "cy": float(K.cy), "depth_scale": self.depth_scale}
        if T_base_camera is not None:
            doc["T_base_camera"] = np.asarray(T_base_camera, float).tolist()
        doc["device"] = self.device
        if self.serial:
            doc["serial"] = self.serial
        doc["distortion"] = {"model": self.distortion_model, "coeffs": [float(c) for c in self.distortion_coeffs]}
        return doc


# --------------------------------------------------------------------------------------------------------------
# librealsense helpers
# --------------------------------------------------------------------------------------------------------------
def _info(rs: Any, dev: Any, key: str) -> str | None:
    info = getattr(rs.camera_info, key)
    try:
        return str(dev.get_info(info)) if dev.supports(info) else None
    except RuntimeError:
        return None


def _device_text(rs: Any, dev: Any) -> tuple[str, str | None]:
    name = _info(rs, dev, "name") or "RealSense camera"
    serial = _info(rs, dev, "serial_number")
    fw = _info(rs, dev, "firmware_version")
    parts = [f"serial {serial}"] if serial else []
    if fw:
        parts.append(f"firmware {fw}")
    return (f"{name} ({', '.join(parts)})" if parts else name), serial


def list_devices() -> list[dict[str, str | None]]:
    """The connected RealSense cameras: ``[{"name", "serial"}, ...]`` (empty without one)."""
    rs = import_realsense()
    return [{"name": _info(rs, d, "name"), "serial": _info(rs, d, "serial_number")}
            for d in rs.context().query_devices()]


def _make_filters(rs: Any, names: Sequence[str]) -> list[Any]:
    """librealsense processing blocks for the named filters, in the recommended order: decimation, then spatial and
    temporal in the disparity domain (depth → disparity → filters → depth), then hole filling."""
    names = parse_filters(names)
    chain: list[Any] = []
    if "decimation" in names:
        chain.append(rs.decimation_filter())
    if "spatial" in names or "temporal" in names:
        chain.append(rs.disparity_transform(True))
        if "spatial" in names:
            chain.append(rs.spatial_filter())
        if "temporal" in names:
            chain.append(rs.temporal_filter())
        chain.append(rs.disparity_transform(False))
    if "hole_filling" in names:
        chain.append(rs.hole_filling_filter())
    return chain


def _f32(v: float) -> float:
    """A float32 value as the shortest decimal that reads back as the same float32 (613.7523193359375 → 613.7523):
    librealsense keeps intrinsics and coefficients in float32, so those are all the digits it has."""
    return float(str(np.float32(v)))


def _intrinsics_of(profile: Any) -> Any:
    return profile.as_video_stream_profile().get_intrinsics()


def _registered(rs: Any, depth_frame: Any, color_frame: Any) -> bool:
    """Whether the depth frame already lies on the colour pixel grid (same intrinsics, identity extrinsic)."""
    dp, cp = depth_frame.profile, color_frame.profile
    di, ci = _intrinsics_of(dp), _intrinsics_of(cp)
    same = ((di.width, di.height) == (ci.width, ci.height)
            and all(abs(a - b) <= 1e-6 for a, b in ((di.fx, ci.fx), (di.fy, ci.fy), (di.ppx, ci.ppx), (di.ppy, ci.ppy)))
            and np.allclose(di.coeffs, ci.coeffs, atol=1e-9, rtol=0.0)
            and (di.model == ci.model or not (np.any(di.coeffs) or np.any(ci.coeffs))))
    if not same:
        return False
    try:
        ext = dp.get_extrinsics_to(cp)
    except RuntimeError:
        return False
    R, t = np.asarray(ext.rotation, float).reshape(3, 3), np.asarray(ext.translation, float)
    return bool(np.abs(R - np.eye(3)).max() <= 1e-9 and np.abs(t).max() <= 1e-9)


def _color_rgb(rs: Any, color_frame: Any, where: str) -> np.ndarray:
    import cv2

    fmt = color_frame.profile.format()
    img = np.asanyarray(color_frame.get_data())
    if fmt == rs.format.rgb8:
        return img.copy()
    if fmt == rs.format.bgr8:
        return np.ascontiguousarray(img[..., ::-1])
    if fmt == rs.format.rgba8:
        return np.ascontiguousarray(img[..., :3])
    if fmt == rs.format.bgra8:
        return np.ascontiguousarray(img[..., 2::-1])
    if fmt == rs.format.yuyv:
        return cv2.cvtColor(img.reshape(color_frame.get_height(), color_frame.get_width(), 2), cv2.COLOR_YUV2RGB_YUYV)
    raise CaptureError(f"{where}: colour stream format {fmt} is not one gflab reads (rgb8, bgr8, rgba8, bgra8, yuyv)")


def _frame_pair(rs: Any, frames: Any) -> tuple[Any, Any] | None:
    """(depth, colour) frames of a frame set, or None when one of the two is missing."""
    depth, color = frames.get_depth_frame(), frames.get_color_frame()
    if not depth or not color:
        return None
    return depth, color


def _to_frame(rs: Any, frames: Any, chain: list[Any], align: Any, device: str, serial: str | None,
              filters: tuple[str, ...], where: str) -> RealSenseFrame:
    """Filter, align and copy out one frame set that holds both streams."""
    for block in chain:
        frames = block.process(frames).as_frameset()
    pair = _frame_pair(rs, frames)
    if pair is None:  # pragma: no cover - filters keep both streams
        raise CaptureError(f"{where}: a depth filter dropped a stream")
    depth, color = pair
    alignment = "registered"
    if not _registered(rs, depth, color):
        frames = align.process(frames)
        pair = _frame_pair(rs, frames)
        if pair is None:
            raise CaptureError(f"{where}: rs.align returned no depth aligned to colour")
        depth, color = pair
        alignment = "rs.align"
    if depth.profile.format() != rs.format.z16:
        raise CaptureError(f"{where}: depth stream format {depth.profile.format()} is not z16")
    depth_raw = np.asanyarray(depth.get_data()).astype(np.uint16, copy=True)
    rgb = _color_rgb(rs, color, where)
    ci = _intrinsics_of(color.profile)
    if depth_raw.shape != rgb.shape[:2] or rgb.shape[:2] != (ci.height, ci.width):
        raise CaptureError(f"{where}: aligned depth {depth_raw.shape} and colour {rgb.shape[:2]} differ in size")
    units = float(depth.as_depth_frame().get_units())
    model = str(ci.model)
    model = model[len("distortion."):] if model.startswith("distortion.") else model
    K = CameraIntrinsics(int(ci.width), int(ci.height), _f32(ci.fx), _f32(ci.fy), _f32(ci.ppx), _f32(ci.ppy))
    return RealSenseFrame(color=rgb, depth_raw=depth_raw, depth_units_m=units, intrinsics=K, distortion_model=model,
                          distortion_coeffs=tuple(_f32(c) for c in ci.coeffs), serial=serial, device=device,
                          frame_number=int(color.get_frame_number()), timestamp_ms=float(color.get_timestamp()),
                          alignment=alignment, filters=filters)


# --------------------------------------------------------------------------------------------------------------
# sources
# --------------------------------------------------------------------------------------------------------------
def capture_frame(size: tuple[int, int] = (640, 480), fps: int = 30, serial: str | None = None,
                  warmup: int = WARMUP_FRAMES, filters: Sequence[str] = ()) -> RealSenseFrame:
    """Grab one aligned colour + depth frame from a connected RealSense camera.

    Args:
        size: (width, height) of both streams, pixels.
        fps: frame rate of both streams.
        serial: the camera's serial number (needed only to pick one of several cameras).
        warmup: frame sets dropped first (auto-exposure), all of them still run through the filters.
        filters: depth filters by name (:data:`FILTERS`), none by default.

    Raises:
        GflabError: no camera (:data:`NO_DEVICE_MESSAGE`), no camera with that serial, a stream configuration the
            camera does not offer, or a camera that stops delivering frames.
    """
    rs = import_realsense()
    names = parse_filters(filters)
    devices = list(rs.context().query_devices())
    if not devices:
        raise GflabError(NO_DEVICE_MESSAGE)
    serials = [_info(rs, d, "serial_number") for d in devices]
    if serial is not None and serial not in serials:
        raise GflabError(f"no RealSense device with serial {serial}; connected: "
                         f"{', '.join(s or '?' for s in serials)}")
    dev = devices[serials.index(serial)] if serial is not None else devices[0]
    device, serial = _device_text(rs, dev)
    W, H = (int(size[0]), int(size[1]))
    cfg = rs.config()
    if serial:
        cfg.enable_device(serial)
    cfg.enable_stream(rs.stream.depth, W, H, rs.format.z16, int(fps))
    cfg.enable_stream(rs.stream.color, W, H, rs.format.rgb8, int(fps))
    pipe = rs.pipeline()
    try:
        pipe.start(cfg)
    except RuntimeError as e:
        raise GflabError(f"{device}: cannot stream colour and depth at {W}x{H} @ {fps} fps ({e})") from None
    try:
        chain, align = _make_filters(rs, names), rs.align(rs.stream.color)
        kept, seen, waited = None, 0, 0
        while kept is None:
            ok, frames = pipe.try_wait_for_frames(FRAME_TIMEOUT_MS)
            waited += 1
            if not ok:
                raise GflabError(f"{device}: no frames for {FRAME_TIMEOUT_MS / 1000:.0f} s; check the USB 3 "
                                 "connection")
            if _frame_pair(rs, frames) is None:
                if waited > 10 * (warmup + 10):
                    raise GflabError(f"{device}: no frame set with both colour and depth")
                continue
            if seen >= warmup:
                kept = frames
                break
            for block in chain:  # temporal filters learn from the warm-up frames
                frames = block.process(frames).as_frameset()
            seen += 1
        return _to_frame(rs, kept, chain, align, device, serial, names, device)
    finally:
        pipe.stop()


def read_recording(path: str | os.PathLike[str], frame: int = 0, filters: Sequence[str] = ()) -> RealSenseFrame:
    """Read frame ``frame`` of a RealSense recording through librealsense's playback device (not real time).

    The frames are paired here, not by a ``rs.pipeline``'s syncer: that syncer releases a frame alone when its
    partner is late, which on a loaded machine made frame 0 of a recording come back as frame 1. Each colour frame
    is paired with the depth frame nearest in time, within half a frame period (:func:`_pair_frames`); the frame
    sets are those pairs in time order. The file is played once: every colour and depth frame is held until frame
    set ``frame`` is settled (a depth frame later than its colour frame by a whole period has arrived, or the
    recording ended), then the playback stops. So the frames held are those up to frame set ``frame``, as many as a
    temporal filter needs anyway.

    Args:
        path: a ``.db3`` (what librealsense 2.59's recorder writes) or a ``.bag`` (older recorders) file.
        frame: index counted from 0 among the frame sets that hold both colour and depth.
        filters: depth filters by name; every frame set up to ``frame`` runs through them (temporal history).

    Raises:
        GflabError: a missing or unreadable file, a recording without both streams, ``frame`` out of range.
    """
    rs = import_realsense()
    names = parse_filters(filters)
    p = Path(path)
    if not p.is_file():
        raise CaptureError(f"{p}: recording not found")
    if p.suffix.lower() not in RECORDING_SUFFIXES:
        raise CaptureError(f"{p}: a RealSense recording is a .db3 or .bag file")
    if frame < 0:
        raise GflabError(f"{p}: --frame must be 0 or more, got {frame}")
    chain = _make_filters(rs, names)
    with _played(rs, p, lambda times: _settled(times, frame)) as (times, kept, device, serial):
        # inside the ``with``: the frames' profiles know their extrinsics only while the playback device lives
        pairs = _pair_frames(times)
        if not pairs:
            kinds = sorted({"depth" if is_depth else "colour" for (is_depth, *_), _ in times})
            raise CaptureError(f"{p}: the recording needs both a colour and a depth stream, it has "
                               f"{', '.join(kinds) if kinds else 'no frames'}")
        if frame >= len(pairs):
            raise GflabError(f"{p}: --frame {frame} is out of range: the recording has {len(pairs)} frame set(s) "
                             f"with both colour and depth (counted from 0)")
        wanted = pairs[: frame + 1] if chain else pairs[frame: frame + 1]
        frames = [_frameset(rs, kept[d], kept[c]) for d, c in wanted]
        for fs in frames[:-1]:  # temporal filters learn from the frame sets before the one kept
            for block in chain:
                fs = block.process(fs).as_frameset()
        return _to_frame(rs, frames[-1], chain, rs.align(rs.stream.color),
                         f"{device}; recording {p.name}, frame {frame}", serial, names, str(p))


#: A frame's identity in a recording: (is depth, frame number, timestamp in ms).
FrameKey = tuple[bool, int, float]


def _settled(times: Sequence[tuple[FrameKey, int]], frame: int) -> bool:
    """Whether frame set ``frame`` of a playback so far is final: it exists and a depth frame later than its colour
    frame by a whole period of the slower stream has arrived (each stream's frames come in time order, so no later
    frame can change the pairs up to it)."""
    pairs = _pair_frames(times)
    if len(pairs) <= frame:
        return False
    c_time = pairs[frame][1][2]
    period_ms = 1000.0 / max(1, min(fps for _, fps in times))
    return max(k[2] for k, _ in times if k[0]) > c_time + period_ms


@contextmanager
def _played(rs: Any, p: Path, enough: Callable[[list[tuple[FrameKey, int]]], bool]
            ) -> Iterator[tuple[list[tuple[FrameKey, int]], dict[FrameKey, Any], str, str | None]]:
    """Play ``p`` once through its sensors (not real time) until it ends, stalls or ``enough(times)`` holds.

    Yields ``(times, kept, device, serial)``: ``times`` the (key, fps) of every colour and depth frame in arrival
    order, ``kept`` those frames by key, held (``rs.frame.keep``) past the callback. The playback device lives until
    the ``with`` ends.
    """
    import threading

    try:
        dev = rs.context().load_device(str(p))
    except RuntimeError as e:
        raise CaptureError(f"{p}: not a RealSense recording ({e})") from None
    playback = dev.as_playback()
    playback.set_real_time(False)
    device, serial = _device_text(rs, dev)
    lock, stopped, done = threading.Lock(), threading.Event(), threading.Event()
    times: list[tuple[FrameKey, int]] = []
    kept: dict[FrameKey, Any] = {}
    last = [time.monotonic()]

    def on_frame(f: Any) -> None:
        kind = f.profile.stream_type()
        if kind not in (rs.stream.depth, rs.stream.color):
            return
        key = (kind == rs.stream.depth, int(f.get_frame_number()), float(f.get_timestamp()))
        with lock:
            if not done.is_set() and key not in kept:
                f.keep()
                times.append((key, int(f.profile.fps())))
                kept[key] = f
            last[0] = time.monotonic()

    playback.set_status_changed_callback(lambda s: stopped.set() if s == rs.playback_status.stopped else None)
    sensors = []
    try:
        try:
            for s in dev.query_sensors():
                profiles = [q for q in s.get_stream_profiles()
                            if q.stream_type() in (rs.stream.depth, rs.stream.color)]
                if profiles:
                    s.open(profiles)
                    sensors.append(s)
                    s.start(on_frame)
        except RuntimeError as e:
            raise CaptureError(f"{p}: librealsense {rs.__version__} cannot play this recording ({e})") from None
        while True:  # until enough, the end (and the frames still on their way are in), or a stall
            time.sleep(0.02)
            with lock:
                quiet = time.monotonic() - last[0]
                seen = list(times)
            if (seen and enough(seen)) or (stopped.is_set() and seen and quiet > 0.25) or quiet > PLAYBACK_STALL_S:
                break
        with lock:
            done.set()  # frames arriving from now on are not held
            seen, held = list(times), dict(kept)
        yield seen, held, device, serial
    finally:
        for s in sensors:
            try:
                s.stop()
                s.close()
            except RuntimeError:  # pragma: no cover - a sensor that already stopped with the playback
                pass


def _pair_frames(times: Sequence[tuple[FrameKey, int]]) -> list[tuple[FrameKey, FrameKey]]:
    """(depth, colour) keys of a recording's frame sets in time order: each colour frame with the depth frame nearest
    in time, when that is within half the longer of the two frame periods (a depth frame may serve two colour
    frames of a faster colour stream). Frames seen twice count once."""
    depth = sorted({k: fps for k, fps in times if k[0]}.items(), key=lambda kv: (kv[0][2], kv[0][1]))
    color = sorted({k: fps for k, fps in times if not k[0]}.items(), key=lambda kv: (kv[0][2], kv[0][1]))
    if not depth or not color:
        return []
    d_times = np.array([k[2] for k, _ in depth])
    pairs = []
    for c, c_fps in color:
        j = int(np.argmin(np.abs(d_times - c[2])))
        d, d_fps = depth[j]
        tol = 0.5 * 1000.0 / max(1, min(c_fps, d_fps))
        if abs(d[2] - c[2]) <= tol:
            pairs.append((d, c))
    return pairs


def _frameset(rs: Any, depth: Any, color: Any) -> Any:
    """One ``rs.composite_frame`` (a frame set) of a depth and a colour frame, made by a processing block."""
    queue = rs.frame_queue(1, keep_frames=True)
    block = rs.processing_block(lambda f, src: src.frame_ready(src.allocate_composite_frame([depth, color])))
    block.start(queue)
    block.invoke(depth)
    ok, fs = queue.try_wait_for_frame(FRAME_TIMEOUT_MS)
    if not ok:  # pragma: no cover - the block runs synchronously in invoke
        raise CaptureError("librealsense did not compose a frame set of the depth and colour frames")
    return fs.as_frameset()


# --------------------------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------------------------
def save_frame(frame: RealSenseFrame, out: str | os.PathLike[str], T_base_camera: np.ndarray | None = None,
               overwrite: bool = False) -> Path:
    """Write ``frame`` as a gflab capture folder ``out`` (atomically; the raw depth is stored as it came).

    ``depth.png`` holds the device's raw uint16 depth bit for bit, so ``depth / depth_scale`` is metres with
    ``depth_scale = 1 / depth_units``. ``T_base_camera`` (4×4, checked rigid) is written when given.

    Raises:
        GflabError: a non-empty ``out`` without ``overwrite`` (from :func:`gflab.fileio.atomic_dir`), a frame without
            any valid depth pixel, a non-rigid ``T_base_camera``.
    """
    import cv2

    from gflab.capture import CAMERA_FILE, COLOR_FILE, DEPTH_FILE, check_rigid, validate_capture
    from gflab.fileio import atomic_dir
    from gflab.types import Capture

    out = Path(out)
    T = None if T_base_camera is None else check_rigid(T_base_camera, str(out / CAMERA_FILE))
    scale = frame.depth_scale
    validate_capture(Capture(color=frame.color, depth=frame.depth_raw.astype(np.float32) / np.float32(scale),
                             intrinsics=frame.intrinsics, T_base_camera=T, path=str(out), depth_scale=scale,
                             device=frame.device))
    ok_c, png_c = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(frame.color), cv2.COLOR_RGB2BGR))
    ok_d, png_d = cv2.imencode(".png", np.ascontiguousarray(frame.depth_raw, dtype=np.uint16))
    if not (ok_c and ok_d):
        raise CaptureError(f"{out}: OpenCV could not encode the images")
    doc = frame.camera_json(T)
    with atomic_dir(out, overwrite=overwrite) as tmp:
        (tmp / COLOR_FILE).write_bytes(png_c.tobytes())
        (tmp / DEPTH_FILE).write_bytes(png_d.tobytes())
        (tmp / CAMERA_FILE).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return out
