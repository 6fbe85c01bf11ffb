"""RealMan SDK export: ``plan.json`` (the joint stream in degrees for ``rm_movej_canfd``) and ``run_on_arm.py``.

The stream
    The plan's 100 Hz samples (after the speed scale) are resampled to :data:`PERIOD_S` = 20 ms with the quintic
    Hermite interpolant through the positions, velocities and accelerations, and written in degrees (the unit of
    every joint argument of RealMan's Python SDK, ``Robotic_Arm``). 20 ms is the pass-through period RealMan
    documents for its basic-series arms (the RM65 among them) over WiFi and the ordinary Ethernet port, the TCP
    link the SDK opens (RealMan API2 documentation of angle pass-through / ``movej_canfd``: 20 ms at the fastest
    there; 10 ms over USB, RS485 or the high-speed Ethernet port once enabled; 2 ms on the I series' wired port).
    The installed SDK's ``rm_movej_canfd`` docstring adds that high follow (``follow=True``) needs a period of at
    most 10 ms, so the stream is sent with low follow (``follow=False``). Each step is checked again: positions
    within the URDF's limits, ``|Δq| / period`` within the scaled speeds and ``|Δ²q| / period²`` within the
    scaled accelerations.

The gripper (EG2-4C2 on the arm's end tool port)
    ``trajectory.npz`` holds the jaw opening in metres. The SDK positions its gripper in dimensionless units 1–1000
    over the route set by ``rm_set_gripper_route`` (factory 0–1000 = closed to fully open); gflab maps
    ``position = round(1000 · opening / stroke)`` clipped to 1–1000, with the stroke of gflab's gripper model
    (0.066 m between the pads). An opening becomes ``rm_set_gripper_position(position, block=True, timeout)``; a
    close to zero becomes the force-controlled ``rm_set_gripper_pick_on(speed, force, block=True, timeout)`` (the
    object stops the fingers, and the grip is held), with :data:`GRIPPER_SPEED` and :data:`GRIPPER_FORCE` in the
    SDK's units. The stream pauses at each gripper call (the plan dwells there): the opening before the first
    point, a change right after the first point at or past the plan's first changed sample.

The script
    ``run_on_arm.py`` (a copy of :mod:`gflab.export.run_on_arm`, standard library + ``Robotic_Arm`` only) reads
    ``plan.json`` next to it; ``--dry-run`` prints every call it would send without importing the SDK or connecting.
    Otherwise it connects, reads the controller's joint limits and speeds and refuses a plan outside them, moves to
    the first pose with ``rm_movej`` at :data:`FIRST_MOVE_SPEED_PERCENT` %, reads the joints back and aborts unless
    each is within :data:`ARRIVAL_TOLERANCE_DEG`, asks for confirmation, streams, and stops the arm
    (``rm_set_arm_stop``) on Ctrl-C, on an SDK error or when the stream falls more than :data:`MAX_LAG_S` behind.
    A plan exported for inspection only (virtual base) makes it refuse to connect.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from gflab.export.trajectory import INSPECTION_ONLY, LIMIT_RTOL, ExportError, ExportPlan

#: Pass-through period of the stream, s (see the module docstring for the source).
PERIOD_S = 0.020
PERIOD_SOURCE = ("RealMan API2 documentation, angle pass-through (movej_canfd): basic-series arms (RM65) over WiFi "
                 "or the Ethernet port pass through at 20 ms at the fastest (10 ms over USB, RS485 or the high-speed "
                 "Ethernet port; 2 ms on the I series); the SDK's rm_movej_canfd docstring: high follow needs <= 10 "
                 "ms, so the stream uses low follow")
#: ``follow`` argument of ``rm_movej_canfd`` (low follow; high follow needs a period of at most 10 ms).
FOLLOW = False
#: Speed of the slow move to the first pose, percent of the controller's joint speeds (``rm_movej`` ``v``).
FIRST_MOVE_SPEED_PERCENT = 10
#: Largest difference per joint between the first pose and the joints read back after the move there, degrees.
ARRIVAL_TOLERANCE_DEG = 0.2
#: The stream is stopped when it runs this far behind its schedule, s.
MAX_LAG_S = 0.1
#: SDK gripper units: position range, and the speed and force threshold of the force-controlled close.
GRIPPER_POSITION_RANGE = (1, 1000)
GRIPPER_SPEED = 500
GRIPPER_FORCE = 300
#: Timeout of a blocking gripper call, s.
GRIPPER_TIMEOUT_S = 10
SCRIPT_NAME = "run_on_arm.py"
PLAN_NAME = "plan.json"

__all__ = ["write_realman", "realman_plan", "resample", "gripper_sdk_position", "PERIOD_S", "PERIOD_SOURCE"]


def gripper_sdk_position(opening_m: float, stroke_m: float) -> int:
    """The SDK's gripper position (1–1000) of a jaw opening in metres: ``round(1000 · opening / stroke)``, clipped."""
    lo, hi = GRIPPER_POSITION_RANGE
    return int(np.clip(round(1000.0 * float(opening_m) / float(stroke_m)), lo, hi))


def resample(plan: ExportPlan, period_s: float = PERIOD_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scaled plan at a fixed period: ``(t (M,), q (M, 6) rad, gripper (M,) m)``.

    Times ``0, P, 2P, …`` up to the end (the last sample is the plan's end, even when it falls between), positions
    from the quintic Hermite interpolant through the plan's positions, velocities and accelerations (a cubic one
    through positions and velocities alone overshoots the acceleration limit by a few per cent between samples),
    the gripper linearly.
    """
    from scipy.interpolate import BPoly

    if not (np.isfinite(period_s) and period_s > 0):
        raise ExportError(f"the stream period must be positive, got {period_s}")
    T = plan.duration
    n = int(np.floor(T / period_s + 1e-9)) + 1
    t = np.arange(n) * period_s
    if T - t[-1] > 1e-9:
        t = np.append(t, T)
    q = np.column_stack([BPoly.from_derivatives(plan.t, np.stack([plan.q[:, j], plan.qd[:, j], plan.qdd[:, j]], 1))(t)
                         for j in range(plan.q.shape[1])])
    g = np.interp(t, plan.t, plan.gripper)
    return t, q, g


def _check_steps(plan: ExportPlan, t: np.ndarray, q: np.ndarray) -> None:
    """Positions, step speeds and step accelerations of the resampled stream against the scaled limits."""
    where = f"{plan.run_dir}: the {PERIOD_S * 1000:.0f} ms stream"
    names = plan.joint_names
    tol_q = LIMIT_RTOL * np.maximum(np.abs(plan.q_lower), np.abs(plan.q_upper))
    bad = (q < plan.q_lower - tol_q) | (q > plan.q_upper + tol_q)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ExportError(f"{where}: {names[j]} at {np.degrees(q[i, j]):.3f}° (step {i}) is outside the URDF limits")
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None]
    bad = np.abs(v) > plan.v_limit * (1 + 1e-3)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ExportError(f"{where}: {names[j]} step {i} moves at {np.degrees(v[i, j]):.2f}°/s, over the scaled limit "
                          f"{np.degrees(plan.v_limit[j]):.2f}°/s")
    if len(t) > 2:
        a = np.diff(v, axis=0) / ((dt[1:] + dt[:-1]) / 2.0)[:, None]
        bad = np.abs(a) > plan.a_limit * (1 + 1e-2)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ExportError(f"{where}: {names[j]} step {i + 1} accelerates at {np.degrees(a[i, j]):.1f}°/s², over "
                              f"the scaled limit {np.degrees(plan.a_limit[j]):.1f}°/s²")


def _gripper_events(plan: ExportPlan, t_stream: np.ndarray) -> list[dict[str, Any]]:
    """SDK gripper calls: the opening at t = 0 before the stream starts, then one for each change of the plan's jaw
    opening, made right after the first stream point at or past the change's first changed sample (the plan
    dwells there, so the arm has been sent the pose it holds while the gripper moves)."""
    def call(index: int, when: str, opening: float, start: float) -> dict[str, Any]:
        ev: dict[str, Any] = {"index": int(index), "when": when, "t": float(t_stream[index]),
                              "opening_m": float(opening)}
        if opening < start and opening <= 1e-6:
            ev.update(action="close", call="rm_set_gripper_pick_on",
                      args={"speed": GRIPPER_SPEED, "force": GRIPPER_FORCE, "block": True,
                            "timeout": GRIPPER_TIMEOUT_S})
        else:
            ev.update(action="open" if opening >= start else "move", call="rm_set_gripper_position",
                      args={"position": gripper_sdk_position(opening, plan.stroke_m), "block": True,
                            "timeout": GRIPPER_TIMEOUT_S})
        return ev

    g = plan.gripper
    events = [call(0, "before", float(g[0]), -1.0)]
    changing = np.abs(np.diff(g)) > 1e-9
    i = 0
    while i < len(changing):
        if not changing[i]:
            i += 1
            continue
        j = i
        while j < len(changing) and changing[j]:
            j += 1
        k = min(int(np.searchsorted(t_stream, plan.t[i + 1] - 1e-9)), len(t_stream) - 1)
        events.append(call(k, "after", float(g[j]), float(g[i])))
        i = j
    return events


def realman_plan(plan: ExportPlan, period_s: float = PERIOD_S) -> dict[str, Any]:
    """The ``plan.json`` document (see the module docstring)."""
    t, q, g = resample(plan, period_s)
    _check_steps(plan, t, q)
    q_deg = np.round(np.degrees(q), 4)
    doc = plan.describe()
    doc.update({
        "format": "realman", "sdk": "Robotic_Arm (RealMan API2 Python SDK, PyPI: robotic-arm)",
        "units": {"joints": "deg", "time": "s", "opening": "m", "gripper_position": "SDK units 1-1000 over the "
                  "gripper's route (factory 0-1000 = closed to fully open)"},
        "period_s": float(period_s), "period_source": PERIOD_SOURCE, "follow": FOLLOW,
        "joint_limits_deg": {"lower": np.degrees(plan.q_lower).round(4).tolist(),
                             "upper": np.degrees(plan.q_upper).round(4).tolist()},
        "velocity_limit_deg_s": np.degrees(plan.v_limit).round(4).tolist(),
        "acceleration_limit_deg_s2": np.degrees(plan.a_limit).round(4).tolist(),
        "first_move": {"call": "rm_movej", "joints_deg": q_deg[0].tolist(), "speed_percent": FIRST_MOVE_SPEED_PERCENT},
        "arrival_tolerance_deg": ARRIVAL_TOLERANCE_DEG, "max_lag_s": MAX_LAG_S,
        "gripper_mapping": "position = round(1000 * opening_m / stroke_m), clipped to 1-1000; a close to 0 is the "
                           "force-controlled rm_set_gripper_pick_on",
        "stream": {"call": "rm_movej_canfd", "t": np.round(t, 6).tolist(), "joints_deg": q_deg.tolist(),
                   "opening_m": np.round(g, 6).tolist()},
        "gripper": _gripper_events(plan, t),
    })
    return doc


def script_source() -> str:
    """The text of ``run_on_arm.py`` (the module :mod:`gflab.export.run_on_arm`, standalone)."""
    return Path(__file__).with_name("run_on_arm.py").read_text(encoding="utf-8")


def write_realman(plan: ExportPlan, out_dir: str | os.PathLike[str], overwrite: bool = False,
                  period_s: float = PERIOD_S) -> Path:
    """Write ``plan.json`` and ``run_on_arm.py`` to ``out_dir`` (atomically); returns it."""
    from gflab.fileio import atomic_dir, atomic_write_json, atomic_write_text

    doc = realman_plan(plan, period_s)
    text = script_source()
    if plan.inspection_only:
        text = text.replace('"""Stream a gflab plan', f'"""{INSPECTION_ONLY}\n\nStream a gflab plan', 1)
    out = Path(out_dir)
    with atomic_dir(out, overwrite=overwrite) as tmp:
        atomic_write_json(tmp / PLAN_NAME, doc)
        atomic_write_text(tmp / SCRIPT_NAME, text)
        os.chmod(tmp / SCRIPT_NAME, 0o755)
    return out
