"""Which objects of a replay the robot can reach: the others are simulated as static bodies.

A rebuilt capture holds many objects, each of 10–40 convex pieces, and PhysX spends most of a replay on their
contacts with the table and with each other (osd_test63: 9.3 s for the whole scene against 2.5 s with the target
alone, on the loaded 2 cores). An object that nothing of the robot comes near, and that touches nothing that does,
cannot move during the replay unless something pushes it through a chain of contacts, so it is simulated as a static
body there (the same shapes, the same place, collisions kept, no dynamics). On by default
(:attr:`gflab.sim.judge.ReplayConfig.static_beyond_m`, 5 cm), adopted by its gate: the same verdict in every one of
the 200 scenes of development trial set 30.

The reach of the robot is the union, over the trajectory sampled every ``every_s`` (the part the replay tracks), of
the axis-aligned boxes of every link's collision boxes (:meth:`gflab.robot.spec.RobotSpec.link_boxes`) in the base
frame, each grown by ``margin_m``. An object is *reached* when its axis-aligned box meets one of them; the target
always is. Then every object whose box comes within ``touch_m`` of a reached object's box is reached too (a
neighbour the robot or the target may push, the object under or on a stacked one), ``depth`` times (default once:
the neighbour of a neighbour stays static, a wall it may lean on). Walls (``meta["static"]``) stay as they are and
do not pass reach on.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from typing import TYPE_CHECKING, Sequence

import numpy as np

if TYPE_CHECKING:
    from gflab.sim.objects import SimObject
    from gflab.types import JointTrajectory

#: How far beyond the robot's link boxes an object counts as within reach, m (covers the tracking error of the
#: simulated arm, a few mm, and the objects' settling).
REACH_MARGIN_M = 0.05
#: Two objects whose boxes are this close pass reach on (one may push the other), m.
TOUCH_M = 0.01
#: How many times reach passes from an object to those touching it.
TOUCH_DEPTH = 1
#: Trajectory sampling of the reach, s (the tcp moves at most ~1 cm in this time).
REACH_EVERY_S = 0.02


@lru_cache(maxsize=1)
def _link_box_corners() -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(link names, the link index of each collision box (B,), each box's 8 corners in its link's frame (B, 8, 3)),
    read once from the robot declaration's URDF (:meth:`gflab.robot.spec.RobotSpec.link_boxes`)."""
    from gflab.robot.kinematics import get_robot

    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)  # (8, 3)
    names, owner, corners = [], [], []
    for name, boxes in get_robot().spec.link_boxes().items():
        for half, T_local in boxes:
            owner.append(len(names))
            corners.append((signs * np.asarray(half, float)) @ np.asarray(T_local, float)[:3, :3].T
                           + np.asarray(T_local, float)[:3, 3])
        names.append(name)
    return tuple(names), np.asarray(owner, int), np.asarray(corners, float).reshape(-1, 8, 3)


def swept_link_boxes(traj: "JointTrajectory", until_s: float | None = None, every_s: float = REACH_EVERY_S
                     ) -> np.ndarray:
    """(K, 2, 3) axis-aligned boxes (min, max corners, base frame, m) of every collision box of every robot link at
    the trajectory's samples up to ``until_s`` (default: its end), one sample per ``every_s`` and the last one."""
    from gflab.robot.kinematics import get_robot

    robot = get_robot()
    names, owner, local = _link_box_corners()
    t = np.asarray(traj.t, float)
    stop = float(t[-1]) if until_s is None else min(float(until_s), float(t[-1]))
    times = np.append(np.arange(float(t[0]), stop, every_s), stop)
    q = np.stack([np.interp(times, t, np.asarray(traj.q, float)[:, k]) for k in range(6)], axis=1)
    g = np.interp(times, t, np.asarray(traj.gripper, float))
    out = []
    for qk, gk in zip(q, g):
        poses = robot.link_poses(qk, float(gk))
        have = np.array([n in poses for n in names])
        T = np.stack([poses.get(n, np.eye(4)) for n in names])[owner]  # (B, 4, 4), one per box
        W = np.einsum("bij,bkj->bki", T[:, :3, :3], local) + T[:, None, :3, 3]  # (B, 8, 3) base frame
        W = W[have[owner]]
        out.append(np.stack([W.min(axis=1), W.max(axis=1)], axis=1))
    return np.concatenate(out).reshape(-1, 2, 3) if out else np.zeros((0, 2, 3))


def object_box(obj: "SimObject") -> np.ndarray:
    """(2, 3) axis-aligned box (min, max, base frame, m) of an object's collision pieces at its pose."""
    from gflab.sim.scene import convex_pieces

    V = np.concatenate([np.asarray(p, float) for p in convex_pieces(obj)])
    T = np.asarray(obj.T_base_object, float)
    W = V @ T[:3, :3].T + T[:3, 3]
    return np.stack([W.min(axis=0), W.max(axis=0)])


def _gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest per-axis gap between box ``a`` (2, 3) and each of boxes ``b`` (K, 2, 3); ≤ 0 where they overlap."""
    return np.max(np.maximum(b[:, 0] - a[1], a[0] - b[:, 1]), axis=1)


def reached_objects(objects: Sequence["SimObject"], i_target: int, swept: np.ndarray,
                    margin_m: float = REACH_MARGIN_M, touch_m: float = TOUCH_M, depth: int = TOUCH_DEPTH
                    ) -> list[bool]:
    """Per object: whether the robot can reach it (see the module docstring). Walls (``meta["static"]``) are never
    reached; the target always is."""
    boxes = np.stack([object_box(o) for o in objects]) if objects else np.zeros((0, 2, 3))
    wall = [bool(o.meta.get("static")) for o in objects]
    reached = [False] * len(objects)
    for k in range(len(objects)):
        if wall[k]:
            continue
        reached[k] = k == i_target or (len(swept) > 0 and bool(np.any(_gap(boxes[k], swept) <= margin_m)))
    frontier = [k for k, r in enumerate(reached) if r]
    for _ in range(depth):
        grown = []
        for k in frontier:
            for j in np.flatnonzero(_gap(boxes[k], boxes) <= touch_m):
                if not reached[j] and not wall[j]:
                    reached[j] = True
                    grown.append(int(j))
        frontier = grown
    return reached


def freeze_unreached(objects: Sequence["SimObject"], i_target: int, swept: np.ndarray,
                     margin_m: float = REACH_MARGIN_M, touch_m: float = TOUCH_M, depth: int = TOUCH_DEPTH
                     ) -> list["SimObject"]:
    """``objects`` with those the robot cannot reach made static (``meta["static"]`` and ``meta["frozen"]``); the
    others unchanged, in the same order."""
    reached = reached_objects(objects, i_target, swept, margin_m, touch_m, depth)
    return [o if r or o.meta.get("static") else replace(o, meta={**o.meta, "static": True, "frozen": True})
            for o, r in zip(objects, reached)]


__all__ = ["REACH_MARGIN_M", "TOUCH_M", "TOUCH_DEPTH", "REACH_EVERY_S", "swept_link_boxes", "object_box", "reached_objects",
           "freeze_unreached"]
