"""Planning benchmark: time and success of :func:`~gflab.robot.planning.plan_grasp` over a grasp grid.

The grid: top-down grasps (tcp z pointing down) at radii 0.20–0.42 m from the base axis in 2 cm steps,
three azimuths (-40°, 0°, +40°) and six jaw yaws (0°–150°), the tcp 3 cm above the table, each with
a 3 × 3 × 4 cm box target under the fingers, from ``Q_HOME``. Goal: median ≤ 50 ms per grasp on one CPU core.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from gflab.report import machine_info, write_report
from gflab.errors import PlanningError


def grasp_grid() -> list[tuple[float, float, float]]:
    """(radius m, azimuth rad, yaw rad) of the benchmark grasps."""
    radii = np.round(np.arange(0.20, 0.42 + 1e-9, 0.02), 3)
    azimuths = np.radians([-40.0, 0.0, 40.0])
    yaws = np.radians(np.arange(0.0, 180.0, 30.0))
    return [(float(r), float(a), float(y)) for r in radii for a in azimuths for y in yaws]


def top_down_grasp(radius: float, azimuth: float, yaw: float, z: float = 0.03, width: float = 0.03):
    """(GraspPose, PlanningScene) of a top-down grasp with a box target under it (base frame)."""
    from gflab.geometry import make_T, rot_x, rot_z
    from gflab.robot.collision import Obstacle, PlanningScene
    from gflab.types import Grasp2D, GraspPose

    R = rot_z(azimuth) @ rot_x(np.pi) @ rot_z(yaw)
    p = np.array([radius * np.cos(azimuth), radius * np.sin(azimuth), z])
    T = make_T(R, p)
    grasp = GraspPose(T_base_tcp=T, width_m=width, quality=1.0, grasp2d=Grasp2D((0.0, 0.0), 0.0, 1.0, 1.0),
                      T_camera_tcp=np.eye(4))
    # the box's x along the jaw closing axis, narrower than the jaw
    box = Obstacle.box("target", [p[0], p[1], 0.02], [width, 0.03, 0.04], R @ rot_x(np.pi))
    return grasp, PlanningScene(obstacles=[box], target="target")


def run_plan_bench(json_path: Path | None = None) -> dict:
    """Run the grid, print a rich table, optionally write the figures as JSON; returns the figures."""
    from rich.console import Console
    from rich.table import Table

    from gflab.robot.planning import plan_grasp
    from gflab.robot.spec import robot_spec

    spec = robot_spec()

    grid = grasp_grid()
    t0 = time.perf_counter()
    g0, s0 = top_down_grasp(0.3, 0.0, 0.0)
    plan_grasp(g0, s0)  # warm-up: Pinocchio models, collision pair list
    warmup_ms = (time.perf_counter() - t0) * 1e3

    rows = []
    for r, a, y in grid:
        grasp, scene = top_down_grasp(r, a, y)
        t = time.perf_counter()
        try:
            plan = plan_grasp(grasp, scene)
            dt = time.perf_counter() - t
            tr = plan.trajectory
            rows.append(dict(radius=r, azimuth=a, yaw=y, ok=True, reason="ok", ms=dt * 1e3,
                             duration_s=tr.duration, vel_ratio=float(np.max(np.abs(tr.qd) / spec.v_max)),
                             acc_ratio=float(np.max(np.abs(tr.qdd) / spec.a_max)),
                             approach_m=plan.approach_m, lift_m=plan.lift_m))
        except PlanningError as e:
            dt = time.perf_counter() - t
            rows.append(dict(radius=r, azimuth=a, yaw=y, ok=False, reason=e.reason, ms=dt * 1e3, message=str(e)))
    ms = np.array([row["ms"] for row in rows])
    ok = np.array([row["ok"] for row in rows])
    reasons: dict[str, int] = {}
    for row in rows:
        if not row["ok"]:
            reasons[row["reason"]] = reasons.get(row["reason"], 0) + 1
    okrows = [row for row in rows if row["ok"]]
    result = {
        "n": len(rows),
        "success": int(ok.sum()),
        "success_rate": float(ok.mean()),
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "max_ms": float(ms.max()),
        "median_ms_success": float(np.median(ms[ok])) if ok.any() else None,
        "warmup_ms": warmup_ms,
        "failures": reasons,
        "max_vel_ratio": max((row["vel_ratio"] for row in okrows), default=None),
        "max_acc_ratio": max((row["acc_ratio"] for row in okrows), default=None),
        "median_duration_s": float(np.median([row["duration_s"] for row in okrows])) if okrows else None,
        "goal_median_ms": 50.0,
        "machine": machine_info(),
        "per_radius": {},
        "rows": rows,
    }
    table = Table(title=f"gflab bench plan — {len(rows)} top-down grasps from Q_HOME")
    for col in ("radius m", "success", "median ms", "max ms", "median duration s"):
        table.add_column(col, justify="right")
    for r in sorted({row["radius"] for row in rows}):
        sel = [row for row in rows if row["radius"] == r]
        s_ok = [row for row in sel if row["ok"]]
        med = float(np.median([row["ms"] for row in sel]))
        result["per_radius"][f"{r:.2f}"] = {"success": len(s_ok), "n": len(sel), "median_ms": med}
        table.add_row(f"{r:.2f}", f"{len(s_ok)}/{len(sel)}", f"{med:.1f}", f"{max(row['ms'] for row in sel):.1f}",
                      f"{np.median([row['duration_s'] for row in s_ok]):.2f}" if s_ok else "-")
    table.add_row("all", f"{int(ok.sum())}/{len(rows)}", f"{result['median_ms']:.1f}", f"{result['max_ms']:.1f}",
                  f"{result['median_duration_s']:.2f}" if okrows else "-", style="bold")
    console = Console()
    console.print(table)
    goal = "met" if result["median_ms"] <= 50.0 else "NOT met"
    console.print(f"success rate {result['success_rate'] * 100:.1f} %, median {result['median_ms']:.1f} ms per grasp "
                  f"(goal ≤ 50 ms: {goal}); max |qd|/vmax {result['max_vel_ratio']}, "
                  f"max |qdd|/amax {result['max_acc_ratio']}; failures {reasons or 'none'}")
    if json_path is not None:
        console.print(f"wrote {write_report(result, json_path)}")
    return result
