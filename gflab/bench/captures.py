"""The whole chain on capture folders a user brings: ``gflab bench captures DIR [DIR ...]``.

Each capture runs through ``gflab grasp`` (:func:`gflab.pipeline.run_grasp`, shipped weights unless told otherwise);
a capture where the chain stops with a gflab error (no object to grasp, no feasible plan) counts as completed with
that answer — the chain said something true and clear — while any other exception is a failure of the chain.

JSON (``--json PATH``, written atomically)::

    {"captures": [{"name", "path", "completed", "error", "wall_s",
                   "top": {"rank", "quality", "height_above_table_m", "object_width_m", "stroke_m", "collision_free",
                           "source", "com_share", "com_offset_m", "perturbation_share"} | null,
                   "sim": {"success", "reason", "lift_height_m", "object_id"[, "trials", "successes", "success_rate",
                           "seed"]} | null},
                  ...],
     "completed", "lifted", "n", "weights", "trials", "seed"[, "trial_success_rate"], "machine", "date", "command"}

``top`` is the executed (planned) candidate; its height is that of the tcp above the detected table plane. With
``--trials N`` (N > 1) the executed grasp is also replayed perturbed (:mod:`gflab.sim.trials`, ``--seed`` picks the
perturbations): ``success_rate`` per capture and ``trial_success_rate`` over all the trials — a finer measure than
"lifted" once every capture lifts. ``success``/``lifted`` stay the exact, unperturbed replay.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path
from typing import Any


from gflab.stats import wilson_interval
from gflab.report import machine_info, provenance, report_console, utc_now, write_report
from gflab.errors import GflabError, NoFeasiblePlanError, NoGraspError
from gflab.sim.judge import physics_preset


def _top(run) -> dict[str, Any] | None:
    """The executed candidate of a run, as a ``top`` record."""
    from gflab.robot.spec import robot_spec

    p = run.chosen_pose
    if p is None:
        return None
    plane = run.detect.cloud.plane
    h = float(plane.height(p.T_camera_tcp[:3, 3][None])[0]) if plane is not None else None
    free = bool(run.detect.collision_free[run.chosen_rank - 1])
    r = p.robustness
    return {"rank": run.chosen_rank, "quality": round(float(p.quality), 4),
            "height_above_table_m": None if h is None else round(h, 4), "object_width_m": round(float(p.width_m), 4),
            "stroke_m": robot_spec().gripper.stroke_m, "collision_free": free, "source": p.source,
            "com_share": None if r is None else round(r.com_share, 4),
            "com_offset_m": None if r is None else round(r.com_offset_m, 4),
            "perturbation_share": None if r is None else round(r.perturbation_share, 4)}


def capture_sha256(path: Path) -> str | None:
    """SHA-256 of a capture's content (``color.png``, ``depth.png``, ``camera.json``, in that order): the identity
    `gflab bench compare` pairs captures by, wherever the folder lies; None when a file is missing."""
    import hashlib

    h = hashlib.sha256()
    for name in ("color.png", "depth.png", "camera.json"):
        f = Path(path) / name
        if not f.is_file():
            return None
        h.update(name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def run_capture(path: Path, out_dir: Path, weights: str | Path | None = None, predictor=None,
                physics: str = "nominal", trials: int = 1, seed: int = 0) -> dict[str, Any]:
    """One capture through the chain; never raises for a failed capture (the row says what happened)."""
    from gflab.pipeline import run_grasp
    from gflab.runs import replay_json

    t0 = time.perf_counter()
    row: dict[str, Any] = {"name": path.name, "path": str(path), "content_sha256": capture_sha256(path),
                           "completed": False, "outcome": "error", "error": None, "top": None, "sim": None}
    try:
        run = run_grasp(path, out=out_dir, weights=weights, predictor=predictor, verbose=False, render=False,
                        replay_config=physics_preset(physics), trials=trials, seed=seed)
    except NoFeasiblePlanError as e:
        row.update(completed=True, outcome="no feasible grasp", error=str(e))
    except NoGraspError as e:
        row.update(completed=True, outcome="no object" if "no object" in str(e) else "no feasible grasp",
                   error=str(e))
    except GflabError as e:
        row.update(completed=True, error=str(e))
    except Exception as e:  # noqa: BLE001 - one broken capture must not lose the others; reported as not completed
        row.update(error=f"{type(e).__name__}: {e}")
    else:
        row.update(completed=True, outcome="executed", top=_top(run))
        if run.replay is not None:  # grasp.json's sim block (with the trials' counts when there were several)
            row["sim"] = replay_json(run.replay, run.trial_successes, run.trial_seed)
            row["sim"]["lift_height_m"] = round(row["sim"]["lift_height_m"], 4)
            row["sim"]["trial_successes"] = [bool(x) for x in (run.trial_successes or (run.replay.success,))]
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    return row


def reconstruction_picture(run_dir: Path, out_png: Path) -> Path:
    """The capture beside the replay's scene rendered from the capture's camera (``out_png``)."""
    import cv2

    from gflab.capture import load_capture
    from gflab.fileio import atomic_path
    from gflab.runs import load_run
    from gflab.sim.objects import objects_for_replay
    from gflab.viz.scene_pictures import render_objects, side_by_side

    saved = load_run(run_dir)
    cap = load_capture(saved.doc["scene"])
    scene = objects_for_replay(saved.geometry, saved.doc["scene"], calibrated=saved.doc["mounting"] == "capture")
    img = render_objects(scene.objects, saved.T_base_camera, cap.intrinsics, table_z=scene.table_z)
    with atomic_path(out_png) as tmp:  # the temporary name keeps the .png suffix OpenCV needs
        if not cv2.imwrite(str(tmp), side_by_side(cap.color, img)[..., ::-1]):
            raise GflabError(f"{out_png}: could not write the picture")
    return out_png


def run_captures_bench(dirs: list[Path], weights: str | Path | None = None, keep: Path | None = None,
                       predictor=None, physics: str = "nominal", pictures: Path | None = None, trials: int = 1,
                       seed: int = 0, overwrite: bool = False) -> dict[str, Any]:
    """Run every capture folder of ``dirs``; returns the JSON document (see the module docstring). A non-empty
    ``keep`` is refused unless ``overwrite`` (then emptied first), before any compute."""
    from gflab.pipeline import resolve_weights

    if not dirs:
        raise GflabError("bench captures: give at least one capture folder")
    for d in dirs:
        if not (Path(d) / "camera.json").is_file():
            raise GflabError(f"{d}: not a capture folder (no camera.json)")
    wdesc = None
    started = time.perf_counter()
    from contextlib import ExitStack

    from gflab.fileio import check_output_dir, kept_dir

    if keep is not None:  # a non-empty --keep is refused unless overwrite (then emptied), before any compute
        check_output_dir(keep, overwrite)
    if predictor is None:
        wdesc = str(resolve_weights(weights))
    keeping = ExitStack()
    if keep is not None:
        keeping.enter_context(kept_dir(keep, overwrite))  # locked while the benchmark fills it
    root = Path(keep) if keep is not None else Path(tempfile.mkdtemp(prefix="gflab-bench-captures-"))
    con = report_console()
    rows = []
    try:
        for d in dirs:
            d = Path(d)
            row = run_capture(d, root / d.name, weights=wdesc, predictor=predictor, physics=physics, trials=trials,
                              seed=seed)
            rows.append(row)
            if pictures is not None and row["top"] is not None:
                row["picture"] = str(reconstruction_picture(root / d.name, Path(pictures) / f"{d.name}.png"))
            what = (f"[red]{row['error'][:90]}[/]" if row["error"] else
                    ("[green]lifted[/]" if row["sim"] and row["sim"]["success"] else
                     f"[yellow]{row['sim']['reason'] if row['sim'] else 'no replay'}[/]"))
            if row["sim"] and "successes" in row["sim"]:
                what += f" ({row['sim']['successes']}/{row['sim']['trials']} perturbed trials)"
            con.print(f"[dim]{len(rows)}/{len(dirs)}[/] {d.name}: {what} [dim]{row['wall_s']:.1f} s[/]")
    finally:
        keeping.close()
        if keep is None:
            shutil.rmtree(root, ignore_errors=True)
    doc = {"captures": rows, "completed": sum(r["completed"] for r in rows),
           "lifted": sum(bool(r["sim"] and r["sim"]["success"]) for r in rows), "n": len(rows),
           "weights": wdesc, "physics": physics, "trials": trials, "seed": seed,
           "kept": None if keep is None else str(Path(keep).resolve()),
           "machine": machine_info(), "date": utc_now(),
           "provenance": provenance(wdesc, physics, started),
           "command": f"gflab bench captures --physics {physics} --trials {trials} --seed {seed} "
                      + " ".join(str(d) for d in dirs)}
    if trials > 1:
        done = [r["sim"] for r in rows if r["sim"] and "trials" in r["sim"]]
        n_trials = sum(s["trials"] for s in done)
        doc["trial_success_rate"] = round(sum(s["successes"] for s in done) / n_trials, 4) if n_trials else None
    return doc


def print_captures_table(doc: dict[str, Any], console=None) -> None:
    """One row per capture and the totals (rich)."""
    from rich.table import Table

    con = console or report_console()
    tab = Table(title=f"gflab bench captures — {doc['n']} captures")
    perturbed = doc.get("trials", 1) > 1
    cols = ["capture", "completed", "top: height cm", "object width / stroke mm", "from CoM", "free", "replay",
            "lift cm"]
    for c in cols + (["perturbed trials"] if perturbed else []) + ["error"]:
        tab.add_column(c)
    for r in doc["captures"]:
        t, s = r["top"], r["sim"]
        tab.add_row(r["name"], "yes" if r["completed"] else "[red]no[/]",
                    "" if not t or t["height_above_table_m"] is None else f"{100 * t['height_above_table_m']:.1f}",
                    "" if not t else f"{1000 * t.get('object_width_m', t.get('width_m', 0.0)):.0f} / "
                                     f"{1000 * t['stroke_m']:.0f}",
                    "" if not t or t.get("com_share") is None else f"{100 * t['com_share']:.0f} %",
                    "" if not t else ("yes" if t["collision_free"] else "[red]no[/]"),
                    "" if not s else ("[green]lifted[/]" if s["success"] else s["reason"]),
                    "" if not s else f"{100 * s['lift_height_m']:.1f}",
                    *([f"{s['successes']}/{s['trials']}" if s and "trials" in s else ""] if perturbed else []),
                    (r["error"] or "")[:70])
    con.print(tab)
    lo, hi = wilson_interval(doc["lifted"], doc["n"])
    line = (f"completed {doc['completed']}/{doc['n']}, lifted {doc['lifted']}/{doc['n']} "
            f"(95 % Wilson {100 * lo:.0f}–{100 * hi:.0f} %)")
    if perturbed and doc.get("trial_success_rate") is not None:
        n_t = sum(len((r["sim"] or {}).get("trial_successes", [])) for r in doc["captures"])
        k_t = sum(sum((r["sim"] or {}).get("trial_successes", [])) for r in doc["captures"])
        lo, hi = wilson_interval(k_t, n_t)
        line += (f", perturbed trials lifted {100 * doc['trial_success_rate']:.1f} % "
                 f"(95 % Wilson {100 * lo:.0f}–{100 * hi:.0f} %)")
    con.print(f"[bold]{line}[/]")


def run_captures_cli(dirs: list[Path], json_out: Path | None, weights: Path | None, keep: Path | None,
                     physics: str = "nominal", pictures: Path | None = None, trials: int = 1, seed: int = 0,
                     overwrite: bool = False) -> dict:
    """`gflab bench captures`: run, print, optionally write the JSON (``overwrite``: replace a non-empty --keep)."""
    doc = run_captures_bench(dirs, weights=weights, keep=keep, physics=physics, pictures=pictures, trials=trials,
                             seed=seed, overwrite=overwrite)
    con = report_console()
    print_captures_table(doc, con)
    if json_out is not None:
        con.print(f"wrote {write_report(doc, json_out)}")
    return doc


__all__ = ["run_captures_bench", "run_capture", "print_captures_table", "run_captures_cli"]
