"""Commands between gflab and the hardware: ``capture`` (a RealSense camera or recording -> a capture folder) and
``export`` (a run's trajectory -> ROS 2, the RealMan SDK or CSV). Heavy imports stay inside the commands."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Any, Optional

import typer

from gflab.cli.app import EPILOG, app
from gflab.cli.options import OverwriteOpt


class Size(str, Enum):
    """Colour and depth stream size."""

    vga = "640x480"
    hd = "1280x720"


class ExportFormat(str, Enum):
    """What ``gflab export`` writes."""

    ros2 = "ros2"
    realman = "realman"
    csv = "csv"


def read_T_base_camera(path: Path) -> Any:
    """``T_base_camera`` (4×4, checked rigid) from a ``calibration.json`` (key ``T_base_camera``) or a 4×4 JSON."""
    import json

    from gflab.capture import check_rigid
    from gflab.errors import GflabError

    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GflabError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise GflabError(f"{path}: not a readable JSON file ({e})") from None
    if isinstance(doc, dict):
        if "T_base_camera" not in doc:
            hint = (" (an eye-in-hand calibration: pass --calibration FILE --arm-pose FILE)"
                    if "T_flange_camera" in doc else "")
            raise GflabError(f"{path}: has no 'T_base_camera' key{hint}")
        doc = doc["T_base_camera"]
    return check_rigid(doc, str(path))


@app.command(epilog=EPILOG)
def capture(
    out: Path = typer.Argument(..., help="The capture folder to write (color.png, depth.png, camera.json)."),
    size: Size = typer.Option(Size.vga, "--size", help="Colour and depth stream size (both the same)."),
    fps: int = typer.Option(30, "--fps", min=1, help="Frame rate of both streams."),
    serial: Optional[str] = typer.Option(None, "--serial", help="The camera's serial number (to pick one of several)."),
    recording: Optional[Path] = typer.Option(None, "--recording", help="Read a RealSense recording (.db3 of "
                                             "librealsense 2.59, .bag of older versions) instead of a camera."),
    frame: int = typer.Option(0, "--frame", min=0, help="With --recording: the frame to keep, counted from 0 among "
                              "the frames that have both colour and depth."),
    T_base_camera: Optional[Path] = typer.Option(None, "--T-base-camera", help="The camera's pose in the robot base "
                                                 "frame: a calibration.json (key T_base_camera) or a 4x4 JSON."),
    calibration: Optional[Path] = typer.Option(None, "--calibration", help="A calibration.json of `gflab calibrate`; "
                                               "eye-in-hand needs --arm-pose too."),
    arm_pose: Optional[Path] = typer.Option(None, "--arm-pose", help="With an eye-in-hand --calibration: the arm's "
                                            "pose at capture time ({\"q\": [6 rad]} or {\"T_base_flange\": 4x4})."),
    filters: Optional[list[str]] = typer.Option(None, "--filters", help="Depth post-processing filters, off by "
                                                "default: decimation, spatial, temporal, hole_filling (repeat the "
                                                "option or separate with commas)."),
    overwrite: OverwriteOpt = False,
) -> None:
    """Write a capture folder from a RealSense camera (or a RealSense recording): depth aligned to colour,
    intrinsics from the colour stream, the camera's serial and lens distortion, optionally T_base_camera."""
    from gflab.devices.realsense import SIZES, capture_frame, parse_filters, read_recording, save_frame
    from gflab.errors import GflabError

    names = parse_filters(filters)
    if T_base_camera is not None and calibration is not None:
        raise GflabError("pass either --T-base-camera or --calibration, not both")
    if arm_pose is not None and calibration is None:
        raise GflabError("--arm-pose needs --calibration")
    T = None
    if T_base_camera is not None:
        T = read_T_base_camera(T_base_camera)
    elif calibration is not None:
        from gflab.calibrate import camera_pose_from_arm
        from gflab.capture import check_rigid

        T = check_rigid(camera_pose_from_arm(calibration, arm_pose), str(calibration))
    if recording is not None:
        if serial is not None:
            raise GflabError("--serial picks a connected camera; it does not apply to --recording")
        shot = read_recording(recording, frame=frame, filters=names)
    else:
        if frame != 0:
            raise GflabError("--frame applies only to --recording")
        shot = capture_frame(size=SIZES[size.value], fps=fps, serial=serial, filters=names)
    save_frame(shot, out, T_base_camera=T, overwrite=overwrite)
    K = shot.intrinsics
    extra = f", filters {'+'.join(names)}" if names else ""
    typer.echo(f"wrote {out}: {K.width}x{K.height}, fx {K.fx:.1f} fy {K.fy:.1f}, depth_scale {shot.depth_scale:g}, "
               f"{shot.device}, depth {shot.alignment}{extra}"
               + (", T_base_camera set" if T is not None else " (no T_base_camera: the grasp uses a virtual base)"))


@app.command("export", epilog=EPILOG)
def export_cmd(
    run_dir: Path = typer.Argument(..., help="A run folder written by `gflab grasp`."),
    fmt: ExportFormat = typer.Option(..., "--format", help="ros2 (rosbag2 MCAP + FollowJointTrajectory goal), "
                                     "realman (plan.json + run_on_arm.py for RealMan's SDK) or csv."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output (default RUN/export/ros2/, RUN/export/realman/, "
                                       "RUN/export/trajectory.csv)."),
    speed_scale: float = typer.Option(0.25, "--speed-scale", help="Slow the whole trajectory uniformly: times / S, "
                                      "velocities x S, accelerations x S^2 (0 < S <= 1)."),
    allow_virtual_base: bool = typer.Option(False, "--allow-virtual-base", help="Export a run whose robot base is "
                                            "virtual, for inspection only (marked so in each file; the RealMan "
                                            "script then refuses to connect)."),
    overwrite: OverwriteOpt = False,
) -> None:
    """Export a run's trajectory for a real arm (only a run whose robot base came from the capture), slowed down by
    the speed scale and checked against the joint limits first."""
    from gflab.export import DEFAULT_OUT, load_export_plan

    plan = load_export_plan(run_dir, speed_scale=speed_scale, allow_virtual_base=allow_virtual_base)
    dst = out if out is not None else run_dir / DEFAULT_OUT[fmt.value]
    if fmt is ExportFormat.ros2:
        from gflab.export.ros2 import write_ros2

        write_ros2(plan, dst, overwrite=overwrite)
    elif fmt is ExportFormat.realman:
        from gflab.export.realman import write_realman

        write_realman(plan, dst, overwrite=overwrite)
    else:
        from gflab.export.csv import write_csv

        write_csv(plan, dst, overwrite=overwrite)
    note = " — INSPECTION ONLY (virtual robot base)" if plan.inspection_only else ""
    typer.echo(f"wrote {dst}: {fmt.value}, {len(plan.t)} samples, {plan.duration:.2f} s at speed scale "
               f"{plan.speed_scale:g}{note}")
