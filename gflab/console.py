"""What the command line prints about a run: the summary of ``gflab grasp``, the table of ``gflab detect``, the
line of ``gflab replay``. (The same summary is the recording's summary document.)

Two widths are named apart wherever they appear, in millimetres: the **object width** (the object's width across
the closing line, contact to contact: ``grasps[].object_width_m`` of ``grasp.json``) and the **jaw opening** (what
the planner commands: the object width plus the gripper's open margin, at most the stroke: ``chosen.opening_m``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from gflab.results import DetectResult, GraspRun
    from gflab.types import ReplayResult


def replay_line(replay: "ReplayResult") -> str:
    """``SUCCESS (ok), lift 10.1 cm`` / ``FAILED (missed), lift 0.0 cm``."""
    return (f"{'SUCCESS' if replay.success else 'FAILED'} ({replay.reason}), lift "
            f"{100 * replay.lift_height_m:.1f} cm")


def summary_dict(run: "GraspRun") -> dict[str, Any]:
    """A compact summary of a run: scene, mounting, candidates, the chosen grasp (its object width and the jaw opening
    planned, mm), the plan, the replay, timings."""
    det = run.detect
    d: dict[str, Any] = {"scene": str(det.capture.path), "mounting": det.mounting, "candidates": len(det.poses),
                         "collision-free": int(sum(det.collision_free))}
    p = run.chosen_pose
    if run.plan is not None and p is not None:
        g = p.grasp2d
        xyz = run.plan.T_base_tcp[:3, 3]
        d.update({"chosen rank": run.chosen_rank, "pixel": f"({g.center[0]:.1f}, {g.center[1]:.1f})",
                  "angle": f"{np.degrees(g.angle):.1f}°",
                  "object width": f"{1000 * p.width_m:.1f} mm ({g.width:.1f} px in the image)",
                  "jaw opening": f"{1000 * run.plan.width_m:.1f} mm (object width + open margin, at most the stroke)",
                  "quality": f"{p.quality:.3f}",
                  "tcp (base)": f"({xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f}) m",
                  "plan duration": f"{run.plan.trajectory.duration:.2f} s"})
    if run.replay is not None:
        d["sim"] = replay_line(run.replay)
        if len(run.trial_successes) > 1:
            k, n = sum(run.trial_successes), len(run.trial_successes)
            d["sim trials"] = f"{k}/{n} lifted ({100 * k / n:.0f} %, perturbed, seed {run.trial_seed})"
    v = run.verification
    if v is not None:
        tried = ", ".join(f"#{c.rank} {c.successes}/{v.trials}" for c in v.candidates) or "none planned"
        from gflab.verify import judged_in

        judge = ("the capture's true meshes judged the replay above" if judged_in(run.detect) == "scene.json" else
                 "the replay above was judged in the scene that chose it: no independent check")
        d["verified"] = (f"{tried} in the rebuilt scene ({v.seconds:.1f} s); executed #{v.chosen_rank}; {judge}"
                         if v.chosen_rank else tried)
    d["timings"] = ", ".join(f"{k} {v:.2f}s" for k, v in run.timings.items())
    return d


def print_run(run: "GraspRun", title: str, total_s: float) -> None:
    """The table ``gflab grasp`` prints at the end."""
    from rich.console import Console
    from rich.table import Table

    tab = Table(title=title, show_header=False)
    for k, v in summary_dict(run).items():
        tab.add_row(str(k), str(v))
    tab.add_row("outputs", f"{run.out_dir}/ grasp.json trajectory.npz geometry.npz overlay.png run.rrd")
    tab.add_row("total", f"{total_s:.2f} s")
    Console().print(tab)


def print_detections(det: "DetectResult", title: str) -> None:
    """The table of ranked 6-DoF grasps ``gflab detect`` prints (each with its object width and the jaw opening the
    planner would command for it, mm)."""
    from rich.console import Console
    from rich.table import Table

    from gflab.robot.spec import robot_spec

    gripper = robot_spec().gripper
    has_base = det.T_base_camera is not None
    frame = "base" if has_base else "camera"
    tab = Table(title=f"{len(det.poses)} grasps in {title} (poses in the {frame} frame, mounting: {det.mounting})")
    for c in ("rank", "quality", "pixel (u, v)", "angle °", "width px", "object width mm", "jaw opening mm",
              "tcp xyz (m)", "free"):
        tab.add_column(c)
    for i, (p, free) in enumerate(zip(det.poses, det.collision_free)):
        g = p.grasp2d
        T = p.T_base_tcp if has_base else p.T_camera_tcp
        tab.add_row(str(i + 1), f"{p.quality:.3f}", f"({g.center[0]:.0f}, {g.center[1]:.0f})",
                    f"{np.degrees(g.angle):.1f}", f"{g.width:.1f}", f"{1000 * p.width_m:.1f}",
                    f"{1000 * gripper.opening(p.width_m):.1f}",
                    "({:.3f}, {:.3f}, {:.3f})".format(*T[:3, 3]), "yes" if free else "no")
    Console().print(tab)
