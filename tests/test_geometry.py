"""gflab.geometry against scipy's rotations."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gflab.geometry import rotate_about


def test_rotate_about_matches_scipy_rotvec():
    rng = np.random.default_rng(3)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        v, angle = rng.normal(size=3), float(rng.uniform(-np.pi, np.pi))
        np.testing.assert_allclose(rotate_about(v, axis, angle), Rotation.from_rotvec(axis * angle).apply(v),
                                   atol=1e-12)
    # known answer: x about z by 90 degrees is y
    np.testing.assert_allclose(rotate_about(np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.pi / 2), [0, 1, 0],
                               atol=1e-15)
