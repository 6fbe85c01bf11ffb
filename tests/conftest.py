"""Shared fixtures: paths to ../shared (tests that need it skip when it is absent) and tiny datasets."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"

os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("GFLAB_NO_PROGRESS", "1")


def shared_path(*parts: str) -> Path:
    """A path under ../shared, or skip the test with a reason when it is absent."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} not available (../shared is only present on development machines)")
    return p


def write_tiny_jacquard(root: Path, n_objects: int = 3, n_views: int = 3, size: int = 64, seed: int = 0) -> Path:
    """Write a tiny Jacquard-format dataset of boxes on a plane with known top-down grasps across each box."""
    import cv2
    import tifffile

    from gflab.types import Grasp2D

    rng = np.random.default_rng(seed)
    for o in range(n_objects):
        obj = f"obj{o:02d}"
        d = root / obj
        d.mkdir(parents=True, exist_ok=True)
        for v in range(n_views):
            cx, cy = rng.uniform(size * 0.35, size * 0.65, 2)
            L, Wd = rng.uniform(size * 0.3, size * 0.45), rng.uniform(size * 0.12, size * 0.2)
            ang = rng.uniform(-math.pi / 2, math.pi / 2)
            box = Grasp2D((cx, cy), ang, L, Wd)  # the box's footprint as a rectangle (long axis = ang)
            mask = np.zeros((size, size), np.uint8)
            cv2.fillPoly(mask, [np.round(box.corners()).astype(np.int32).reshape(-1, 1, 2)], 255)
            rgb = np.full((size, size, 3), 200, np.uint8)
            rgb[mask > 0] = (200, 40, 40)
            depth = np.full((size, size), 0.60, np.float32)
            depth[mask > 0] = 0.55
            rows = []
            for t in np.linspace(-0.3, 0.3, 5):  # grasps across the short side, spread along the long axis
                c = (cx + math.cos(ang) * t * L, cy + math.sin(ang) * t * L)
                g = Grasp2D(c, ang + math.pi / 2, Wd * 1.6, Wd * 0.8)
                rows.append(g.to_jacquard_row())
            stem = f"{v}_{obj}"
            cv2.imwrite(str(d / f"{stem}_RGB.png"), rgb[..., ::-1])
            cv2.imwrite(str(d / f"{stem}_mask.png"), mask)
            tifffile.imwrite(d / f"{stem}_perfect_depth.tiff", depth)
            tifffile.imwrite(d / f"{stem}_stereo_depth.tiff", depth)
            (d / f"{stem}_grasps.txt").write_text("\n".join(rows) + "\n")
    return root


@pytest.fixture(scope="session")
def shared():
    """``shared(*parts)``: a path under ../shared; the test is skipped with a reason when it is absent."""
    return shared_path


@pytest.fixture
def tiny_jacquard(tmp_path: Path) -> Path:
    """A tiny Jacquard-format dataset (3 objects × 3 views, 64×64)."""
    return write_tiny_jacquard(tmp_path / "tiny", n_objects=4, n_views=3)
