"""Pictures of what the simulator sees: the objects of a replay rendered from a capture's own camera, beside the
capture, so a reconstruction can be judged by eye (SAPIEN's renderer on the CPU's Vulkan, Mesa lavapipe)."""

from __future__ import annotations

import numpy as np

from gflab.errors import GflabError
from gflab.sim.objects import SimObject
from gflab.types import CameraIntrinsics


def render_objects(objects: list[SimObject], T_base_camera: np.ndarray, intrinsics: CameraIntrinsics,
                   q: np.ndarray | None = None, table_z: float = 0.0) -> np.ndarray:
    """H×W×3 uint8 RGB of the simulated scene (table, robot at ``q`` — default home —, objects) seen by the capture's
    camera (``T_base_camera``, OpenCV; the vertical field of view from ``intrinsics``)."""
    from gflab.robot.spec import robot_spec
    from gflab.sim.scene import SimRobot, build_scene, vulkan_available

    if not vulkan_available():
        raise GflabError("rendering needs a Vulkan device (Mesa's lavapipe from bookworm-backports on a CPU)")
    spec = robot_spec()
    q = spec.q_home if q is None else np.asarray(q, float)
    fovy = 2.0 * np.arctan(intrinsics.height / 2.0 / intrinsics.fy)
    from dataclasses import replace

    palette = [(0.90, 0.30, 0.25), (0.25, 0.60, 0.90), (0.30, 0.75, 0.35), (0.95, 0.75, 0.20), (0.65, 0.40, 0.85),
               (0.95, 0.55, 0.20), (0.30, 0.80, 0.80), (0.85, 0.45, 0.65)]
    coloured = [replace(o, meta={**o.meta, "color": o.meta.get("color", palette[i % len(palette)])})
                for i, o in enumerate(objects)]
    sim = build_scene(coloured, SimRobot.default(), q, 0.0, table_z=table_z, render=True,
                      image_size=(intrinsics.width, intrinsics.height), camera_pose=T_base_camera, camera_fovy=fovy,
                      camera_shader="default")
    sim.scene.update_render()
    sim.camera.take_picture()
    rgba = sim.camera.get_picture("Color")
    return (np.clip(rgba[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8)


def side_by_side(capture_rgb: np.ndarray, render_rgb: np.ndarray, labels: tuple[str, str] = ("capture",
                 "reconstruction (simulated)")) -> np.ndarray:
    """The capture and the render side by side with labels (RGB)."""
    import cv2

    h = capture_rgb.shape[0]
    r = render_rgb if render_rgb.shape[0] == h else cv2.resize(render_rgb, (capture_rgb.shape[1], h))
    out = np.concatenate([capture_rgb, r], axis=1).copy()
    from gflab.viz.overlay import outlined_text

    for x, text in ((8, labels[0]), (capture_rgb.shape[1] + 8, labels[1])):
        outlined_text(out, text, (x, 22), 0.6, (255, 255, 255))
    return out
