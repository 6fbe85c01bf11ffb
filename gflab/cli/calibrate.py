"""Hand-eye calibration commands: ``calibrate`` (a folder of arm poses and ChArUco images -> calibration.json) and
``calibrate-board`` (the board to print)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from gflab.calibrate import Mode
from gflab.cli.app import EPILOG, app
from gflab.cli.options import choices

HandEyeMode = choices("HandEyeMode", Mode)

BOARD_HELP = ("ChArUco board: charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT (squares counted, metres, an OpenCV "
              "dictionary), e.g. charuco:7x5:0.04:0.03:DICT_5X5_100.")


@app.command(epilog=EPILOG)
def calibrate(
    pose_dir: Path = typer.Argument(..., help="Folder of numbered pose folders NNN/, each with color.png, "
                                    "camera.json (intrinsics) and pose.json ({\"q\": six joint angles, rad} and/or "
                                    "{\"T_base_flange\": 4x4, metres})."),
    mode: HandEyeMode = typer.Option(..., "--mode", help="eye-to-hand: fixed camera, board on the flange (gives "  # type: ignore[valid-type]
                                     "T_base_camera); eye-in-hand: camera on the wrist, board fixed (gives "
                                     "T_flange_camera)."),
    board: str = typer.Option(..., "--board", help=BOARD_HELP),
    out: Optional[Path] = typer.Option(None, "--out", help="Output JSON (default DIR/calibration.json); the check "
                                       "picture goes next to it as <name>_check.png."),
    legacy_pattern: bool = typer.Option(False, "--legacy-pattern", help="The board was made with OpenCV < 4.6 "
                                        "(its pattern differs when ROWS is even)."),
) -> None:
    """ChArUco hand-eye calibration: the camera's pose in the robot base (eye-to-hand) or on the flange (eye-in-hand),
    with per-pose residuals and a check picture. Refused (exit 1, nothing written) with fewer than 5 usable poses,
    rotations spanning less than 30 degrees about two axes, or a median residual above 5 mm or 1 degree."""
    import numpy as np

    from gflab.calibrate import calibrate_folder, parse_board, write_calibration

    spec = parse_board(board, legacy_pattern=legacy_pattern)
    cal, samples = calibrate_folder(pose_dir, mode.value, spec)
    json_path, pic = write_calibration(cal, out if out is not None else pose_dir / "calibration.json", samples, spec)
    for name, reason in cal.skipped:
        typer.echo(f"skipped pose {name}: {reason}")
    mm, deg = np.asarray(cal.residual_mm), np.asarray(cal.residual_deg)
    t = cal.T[:3, 3]
    typer.echo(f"{cal.mode} ({len(cal.poses)} poses, {cal.method}): {cal.key} translation "
               f"({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m")
    typer.echo(f"residuals of {cal.board_key}: median {np.median(mm):.2f} mm / {np.median(deg):.3f} deg, max "
               f"{mm.max():.2f} mm / {deg.max():.3f} deg; cross-check (robot-world, shah) differs by "
               f"{cal.cross_check_mm:.2f} mm / {cal.cross_check_deg:.3f} deg")
    typer.echo(f"wrote {json_path} and {pic}")


@app.command("calibrate-board", epilog=EPILOG)
def calibrate_board(
    out: Path = typer.Argument(..., help="Output PNG."),
    board: str = typer.Option(..., "--board", help=BOARD_HELP),
    dpi: float = typer.Option(300.0, "--dpi", help="Print resolution, dots per inch (stored in the PNG)."),
    legacy_pattern: bool = typer.Option(False, "--legacy-pattern", help="Draw the pattern of OpenCV < 4.6."),
) -> None:
    """Write a ChArUco board to scale as a PNG for printing (print at 100 %, then measure a square)."""
    from gflab.calibrate import parse_board, write_board_png

    spec = parse_board(board, legacy_pattern=legacy_pattern)
    p = write_board_png(out, spec, dpi=dpi)
    typer.echo(f"wrote {p.path}: {p.size_px[0]}x{p.size_px[1]} px at {p.dpi:g} dpi = {p.page_mm[0]:.1f} x "
               f"{p.page_mm[1]:.1f} mm printed; board {p.board_mm[0]:.1f} x {p.board_mm[1]:.1f} mm, squares "
               f"{p.square_mm:.2f} mm, markers {spec.marker_m * 1000:g} mm nominal; print at 100 % (no fit to page) "
               "and check a square with a ruler")
