"""SE(3) helpers. The ONLY place in gflab that converts quaternion orders.

SAPIEN uses wxyz quaternions; scipy and Rerun use xyzw. All transforms are 4×4 float64 ``T_a_b``
(maps points in frame b to frame a).
"""

from __future__ import annotations

import math

import numpy as np


def make_T(R: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    """4×4 transform from a 3×3 rotation and a 3-vector translation (metres)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = np.asarray(R, float)
    if p is not None:
        T[:3, 3] = np.asarray(p, float).reshape(3)
    return T


def inv_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4×4 transform."""
    R, p = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ p
    return out


def transform_points(T_a_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Apply ``T_a_b`` to points (N, 3) in frame b; returns (N, 3) in frame a."""
    p_b = np.asarray(p_b, float)
    return p_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def rot_x(a: float) -> np.ndarray:
    """3×3 rotation about x by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], float)


def rot_y(a: float) -> np.ndarray:
    """3×3 rotation about y by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], float)


def rot_z(a: float) -> np.ndarray:
    """3×3 rotation about z by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], float)


def quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Reorder a quaternion (…, 4) from xyzw (scipy, Rerun) to wxyz (SAPIEN)."""
    q = np.asarray(q, float)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Reorder a quaternion (…, 4) from wxyz (SAPIEN) to xyzw (scipy, Rerun)."""
    q = np.asarray(q, float)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def R_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """3×3 rotation to a unit quaternion in xyzw order."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, float)).as_quat()


def R_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """3×3 rotation to a unit quaternion in wxyz order (SAPIEN)."""
    return quat_xyzw_to_wxyz(R_to_quat_xyzw(R))


def quat_xyzw_to_R(q: np.ndarray) -> np.ndarray:
    """Unit quaternion in xyzw order to a 3×3 rotation."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.asarray(q, float)).as_matrix()


def quat_wxyz_to_R(q: np.ndarray) -> np.ndarray:
    """Unit quaternion in wxyz order (SAPIEN) to a 3×3 rotation."""
    return quat_xyzw_to_R(quat_wxyz_to_xyzw(q))


def T_to_pq_wxyz(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4×4 transform to (position (3,), quaternion wxyz (4,)) for SAPIEN poses."""
    return np.asarray(T[:3, 3], float).copy(), R_to_quat_wxyz(T[:3, :3])


def pq_wxyz_to_T(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """(position, quaternion wxyz) — e.g. a SAPIEN pose — to a 4×4 transform."""
    return make_T(quat_wxyz_to_R(q_wxyz), p)


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Geodesic angle (rad) between two 3×3 rotations."""
    c = (np.trace(np.asarray(R_a).T @ np.asarray(R_b)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """``T_world_camera`` of an OpenCV camera (z forward, y down) at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-8:  # looking along up: pick any x
        x = np.cross(z, np.array([0.0, 1.0, 0.0]))
        if np.linalg.norm(x) < 1e-8:
            x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.stack([x, y, z], axis=1), eye)


def rotate_about(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Vector ``v`` (3,) rotated about the unit ``axis`` (3,) by ``angle`` rad (Rodrigues' formula), in their frame."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1.0 - c)
