"""`gflab view` in a real browser: Debian's chromium driven by Playwright renders the recording of
`gflab grasp samples/scene01` in Rerun's web viewer (WebGL2 on SwiftShader), with no panic and no console error.
The viewer's state must name the recording (its id) and the ``sim_time`` timeline. The screenshot is kept as a test
artefact (``$GFLAB_TEST_ARTIFACTS`` or the test's temp folder)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gflab.errors import GflabError
from gflab.view import recordings, view, stop
from tests.browser_util import NO_CHROMIUM, artifact_path, block_external, collect_errors, have_chromium, launch

REPO = Path(__file__).resolve().parents[1]


def test_bad_inputs_are_clear_errors(tmp_path):
    with pytest.raises(GflabError, match="no recording there"):
        recordings([tmp_path])
    bad = tmp_path / "x.rrd"
    bad.write_bytes(b"not a recording")
    with pytest.raises(GflabError, match="not a Rerun recording"):
        recordings([bad])


@pytest.fixture(scope="module")
def scene01_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "scene01"
    r = subprocess.run([str(Path(sys.executable).parent / "gflab"), "grasp", str(REPO / "samples" / "scene01"),
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


@pytest.mark.skipif(not have_chromium(), reason=NO_CHROMIUM)
def test_recording_renders_in_a_real_browser(scene01_run, tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    from rerun.chunk import RrdReader

    (entry,) = RrdReader(scene01_run / "run.rrd").recordings()
    proc = view([scene01_run], port=9391, grpc_port=9392, wait=False)
    try:
        with playwright.sync_playwright() as pw:
            browser = launch(pw)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            blocked = block_external(page)  # the viewer's optional internet requests, answered locally (404)
            errors = collect_errors(page)
            page.goto("http://localhost:9391/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9392%2Fproxy")
            page.wait_for_function("() => window._handle !== undefined", timeout=90_000)
            page.wait_for_function("id => new TextDecoder('latin1').decode(window._handle.viewer_state())"
                                   ".includes(id)", arg=entry.recording_id, timeout=120_000)
            state = page.evaluate("() => new TextDecoder('latin1').decode(window._handle.viewer_state())")
            page.wait_for_timeout(3000)
            assert not page.evaluate("() => window._handle.has_panicked()")
            shot = artifact_path("gflab_view_scene01.png", tmp_path)
            page.screenshot(path=str(shot))
            browser.close()
    finally:
        stop(proc)
    assert "sim_time" in state
    import cv2

    img = cv2.imread(str(shot))
    assert img is not None and float(np.std(img)) > 10.0  # not a blank page
    # the answered optional requests (fonts, telemetry, examples list) show as failed resources; anything else is real
    real = [e for e in errors if "Failed to load resource" not in e.text]
    assert not real, (real, blocked)
