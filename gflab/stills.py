"""Stills for reports: PNG pictures of a run's 3-D view at the key moments of the grasp (pre-grasp, closed, lifted),
rendered from its recording by Rerun's headless viewer (on the CPU's Vulkan driver, Mesa lavapipe; ~5 s per run).

The moments are the ends of the plan's ``pregrasp``, ``close`` and ``lift`` phases on the ``sim_time`` timeline;
the pictures are written next to ``overlay.png`` as ``still_<moment>.png``.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path

from gflab.errors import GflabError

MOMENTS = {"pregrasp": "pregrasp", "closed": "close", "lifted": "lift"}
"""Still name -> the plan phase whose end it shows."""
VIEW_NAME = "scene (base frame)"
"""The blueprint view the stills show (:func:`gflab.record.default_blueprint`)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def write_stills(rrd: str | Path, out_dir: str | Path, phases: dict[str, tuple[float, float]]) -> list[Path]:
    """Render the 3-D view of recording ``rrd`` at the ends of the plan's phases; returns the PNG paths.

    Raises:
        GflabError: the headless viewer could not start or render (no Vulkan device) or the view is missing.
    """
    import rerun.experimental as rx

    from gflab.fileio import atomic_path

    exe = Path(sys.executable).parent / "rerun"
    # the viewer process logs its start-up (telemetry, gRPC port, software rasteriser, each file it loads) to the
    # terminal; only its errors are of interest here, unless the user asked for more with RUST_LOG
    quiet = "RUST_LOG" not in os.environ
    if quiet:
        os.environ["RUST_LOG"] = "error"
    try:
        viewer = rx.ViewerClient.spawn(headless=True, port=_free_port(), hide_welcome_screen=True,
                                       executable_path=str(exe) if exe.is_file() else None)
    except Exception as e:  # noqa: BLE001 - the viewer reports start failures in several ways
        raise GflabError(f"stills: Rerun's headless viewer did not start ({e})") from e
    finally:
        if quiet:
            del os.environ["RUST_LOG"]
    out = []
    try:
        viewer.open(str(Path(rrd).resolve()))
        view_id = None
        t0 = time.monotonic()
        while view_id is None and time.monotonic() - t0 < 60:
            st = viewer.get_state()
            view_id = next((v.view_id for v in st.views if v.name == VIEW_NAME), None) if st.recordings else None
            if view_id is None:
                time.sleep(0.5)
        if view_id is None:
            raise GflabError(f"stills: the recording {rrd} shows no {VIEW_NAME!r} view")
        for name, phase in MOMENTS.items():
            if phase not in phases:
                continue
            viewer.set_time("sim_time", duration=float(phases[phase][1]), play_state="paused")
            time.sleep(0.5)
            path = Path(out_dir) / f"still_{name}.png"
            with atomic_path(path) as tmp:
                viewer.save_screenshot(str(tmp), view_id)
            out.append(path)
    finally:
        try:
            viewer.quit()
        except Exception:  # noqa: BLE001 - already gone
            pass
    return out
