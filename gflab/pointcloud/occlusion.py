"""What the camera cannot see right behind an object: points along the camera rays just beyond the visible surface.

A depth camera sees an object's front; its back is hidden. The space a short way behind each visible object point,
along the camera ray through it, is likely still the object (objects have thickness), so the gripper check and the
replay's reconstruction treat it as occupied: :func:`hidden_points` returns points at ``step_m`` intervals up to
``depth_m`` (:data:`HIDDEN_DEPTH_M`) beyond each visible point, kept only above the table. Deeper than that the
space is left free (a tall object's whole shadow is mostly empty table).
"""

from __future__ import annotations

import numpy as np

HIDDEN_DEPTH_M = 0.01
"""How far behind the visible surface, along the camera ray, space counts as occupied, metres."""


def hidden_points(points_camera: np.ndarray, table_normal: np.ndarray, table_offset: float,
                  depth_m: float = HIDDEN_DEPTH_M, step_m: float = 0.005, camera: np.ndarray | None = None
                  ) -> np.ndarray:
    """(K, 3) points ``step_m..depth_m`` beyond each of ``points_camera`` (N, 3) along the rays from ``camera``
    (default the origin: camera-frame points), above the plane ``n · p + d = 0`` (normal towards the camera)."""
    P = np.asarray(points_camera, float).reshape(-1, 3)
    if depth_m <= 0 or not len(P):
        return np.zeros((0, 3))
    c = np.zeros(3) if camera is None else np.asarray(camera, float).reshape(3)
    d = P - c
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    steps = np.arange(step_m, depth_m + 1e-9, step_m)
    Q = (P[None, :, :] + steps[:, None, None] * d[None, :, :]).reshape(-1, 3)
    n = np.asarray(table_normal, float)
    return Q[Q @ n + float(table_offset) > 0.002]
