"""``notebooks/inspect_scene.ipynb`` in JupyterLab, in a real browser: a JupyterLab server (temp config, data and
runtime dirs; news, update checks and the announcements plugin off) serves a copy of the notebook; Debian's chromium
driven by Playwright opens it, runs all cells from the Run menu and waits for the kernel (this interpreter, through a
kernelspec in a temp ``JUPYTER_PATH``, as in ``test_notebook``) to finish. Then:

- no output shows an error (a traceback or an exception name) and no widget failed to display;
- the Inspector's sliders rendered, and every picture it shows is a loaded image (no broken-image icon);
- the embedded Rerun viewer (rerun-notebook) loaded and opened the recording the notebook exported: the viewer's
  ``recording_open`` event, which the widget sends to the kernel over the kernel websocket, names the recording id
  of the ``.rrd`` file; its canvas is not blank, and it shows no failure message (the test first waits with the
  page untouched, then moves the mouse over the viewer as a user would; a pass that needed the input is a warning);
- pressing *plan + replay selected* plans and replays in the kernel, shows the result and the height plot, and
  opens that run's recording in the viewer (a second ``recording_open`` with a new recording id);
- the page logged no console error and threw no exception (the one expected kind is filtered, see below).

The page's screenshot (the whole notebook) and the viewer's are kept as artefacts (``$GFLAB_TEST_ARTIFACTS`` or the
test's temp folder). Every request that leaves this machine is answered with a local 404. The wall time is printed
(``pytest -s`` shows it).
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tests.browser_util import NO_CHROMIUM, artifact_path, block_external, collect_errors, have_chromium, launch

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "notebooks" / "inspect_scene.ipynb"
KERNEL_NAME = "gflab test kernel"
PLAN_BUTTON = "plan + replay selected"
RUN_TIMEOUT_MS = 600_000  # the grasp pipeline on CPU (tens of seconds here; generous for a loaded machine)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _api(base: str, token: str, path: str, method: str = "GET"):
    req = urllib.request.Request(f"{base}{path}", method=method, headers={"Authorization": f"token {token}"})
    with urllib.request.urlopen(req, timeout=10) as r:
        body = r.read()
    return json.loads(body) if body else None


@dataclass(frozen=True)
class Lab:
    base: str  # http://127.0.0.1:PORT
    token: str
    out: Path  # $GFLAB_NOTEBOOK_OUT: where the notebook writes its recording
    log: Path  # the server's output
    started: float  # time.perf_counter() when the fixture began


@pytest.fixture
def lab(tmp_path):
    """A JupyterLab server on a free localhost port serving a copy of the notebook. Nothing of the user's Jupyter
    settings is read or written: config, data and runtime dirs are temp folders."""
    started = time.perf_counter()
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install -e '.[dev]')")
    pytest.importorskip("jupyterlab", reason="jupyterlab is not installed (pip install -e '.[dev]')")
    pytest.importorskip("ipykernel")
    from gflab.weights import DEFAULT_WEIGHTS, WEIGHTS_DIR

    assert (WEIGHTS_DIR / DEFAULT_WEIGHTS).exists(), "the shipped weights are part of the repository"
    root, out = tmp_path / "root", tmp_path / "out"
    cfg, data, runtime, jpath = (tmp_path / d for d in ("config", "data", "runtime", "jupyter_path"))
    tracker = cfg / "lab" / "user-settings" / "@jupyterlab" / "notebook-extension"
    for d in (root, out, cfg / "labconfig", tracker, data, runtime, jpath / "kernels" / "python3"):
        d.mkdir(parents=True)
    shutil.copy(NOTEBOOK, root / NOTEBOOK.name)  # the repository's notebook is never opened, so never saved
    # a kernelspec for THIS interpreter, found first through JUPYTER_PATH (the notebook asks for "python3")
    (jpath / "kernels" / "python3" / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": KERNEL_NAME, "language": "python"}))
    # the announcements plugin (news feed, update checks) is not loaded at all
    (cfg / "labconfig" / "page_config.json").write_text(json.dumps(
        {"disabledExtensions": {"@jupyterlab/apputils-extension:announcements": True}}))
    # every cell attached to the page whatever this JupyterLab's default windowing mode, so the test sees them all
    (tracker / "tracker.jupyterlab-settings").write_text(json.dumps({"windowingMode": "none"}))
    env = {k: v for k, v in os.environ.items() if k != "GFLAB_WEIGHTS"}  # the shipped weights, as a user gets them
    env.update({"JUPYTER_CONFIG_DIR": str(cfg), "JUPYTER_DATA_DIR": str(data), "JUPYTER_RUNTIME_DIR": str(runtime),
                "JUPYTER_PATH": str(jpath), "JUPYTER_PLATFORM_DIRS": "1", "IPYTHONDIR": str(tmp_path / "ipython"),
                "GFLAB_NOTEBOOK_OUT": str(out), "GFLAB_NO_PROGRESS": "1",
                "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2")})
    port, token = _free_port(), secrets.token_hex(16)
    base = f"http://127.0.0.1:{port}"
    args = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}",
            "--ServerApp.port_retries=0", f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root}",
            "--ServerApp.terminals_enabled=False",
            # nothing from the internet: no news feed, no update check, no PyPI listing of extensions
            "--LabApp.news_url=None", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
            "--LabApp.extension_manager=readonly"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        args.append("--allow-root")  # CI and the dev machines run as root
    log = tmp_path / "jupyterlab.log"
    with open(log, "wb") as f:
        proc = subprocess.Popen(args, env=env, cwd=root, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                _api(base, token, "/api/status")
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(f"JupyterLab did not start:\n{log.read_text()[-3000:]}")
                time.sleep(0.5)
        yield Lab(base, token, out, log, started)
    finally:
        try:  # shuts the kernels down, then the server
            _api(base, token, "/api/shutdown", method="POST")
            proc.wait(timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            pass
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        print(f"\n[test_notebook_browser] wall time {time.perf_counter() - started:.1f} s "
              "(server start to shutdown)")


def _custom_comm_content(payload: str | bytes):
    """The ``content`` of an ipywidgets custom message (``{"method": "custom", "content": ...}``) carried by one
    kernel websocket frame, or None for any other frame."""
    if isinstance(payload, bytes):  # the v1 kernel websocket protocol (JupyterLab's default)
        from jupyter_server.services.kernels.connection.base import deserialize_msg_from_ws_v1

        _channel, parts = deserialize_msg_from_ws_v1(payload)
        header, content = json.loads(parts[0]), json.loads(parts[3])
    else:  # the legacy JSON protocol
        msg = json.loads(payload)
        header, content = msg.get("header", {}), msg.get("content", {})
    if header.get("msg_type") != "comm_msg":
        return None
    data = content.get("data") or {}
    return data.get("content") if data.get("method") == "custom" else None


def _viewer_events(payload: str | bytes) -> list[dict]:
    """The Rerun viewer's events in one websocket frame that the page sent to the kernel: rerun-notebook's widget
    forwards each viewer event (JSON text) as a custom comm message, ``{"method": "custom", "content": "{...}"}``;
    its start-up message ``"ready"`` (the viewer is running, the kernel may send recordings) becomes
    ``{"type": "ready"}``."""
    content = _custom_comm_content(payload)
    if content == "ready":
        return [{"type": "ready"}]
    if not isinstance(content, str):
        return []
    try:
        event = json.loads(content)
    except ValueError:
        return []
    return [event] if isinstance(event, dict) and "type" in event else []


def _kernel_messages(payload: str | bytes) -> list[dict]:
    """The custom messages the kernel sent to a widget in one websocket frame (e.g. ``{"type": "rrd"}``: a
    recording for the Rerun viewer), as dicts."""
    content = _custom_comm_content(payload)
    return [content] if isinstance(content, dict) and "type" in content else []


def _wait_looking_at(page, canvas, done, timeout_s: float, untouched_s: float = 60.0) -> str:
    """Wait up to ``timeout_s`` for ``done()``: first ``untouched_s`` as the page is, then with the viewer's
    ``canvas`` scrolled into view and the mouse moving over it every 5 s, and the window widened by a pixel and
    back every 10 s, as a user looking at the viewer does.
    Returns how it ended ("by itself", "after input" or "never"), for the test's report.

    The viewer (egui) paints, and so takes in the recordings it was sent, when something asks for a frame; in
    headless chromium under load it was seen to stay on its welcome screen at its first, narrow width for 180 s
    with the recording received (the kernel had sent it 0.2 s after the viewer's ``ready``): not painting. An
    input event asks for a frame, and so does a resize. CI saw it once more with the page untouched and the mouse
    moving (2026-12-18): the resize is the stronger request, since the viewer lays out again."""
    start = time.monotonic()
    step = 0
    size = page.viewport_size
    while not done():
        waited = time.monotonic() - start
        if waited > timeout_s:
            return "never"
        if waited > untouched_s:
            if step % 10 == 0:
                page.bring_to_front()
                canvas.scroll_into_view_if_needed()
                box = canvas.bounding_box()
                if box:
                    page.mouse.move(box["x"] + box["width"] * 0.5 + step % 20, box["y"] + box["height"] * 0.5)
                if size and step % 20 == 10:  # a window resized by a pixel and back: the viewer lays out again
                    page.set_viewport_size({"width": size["width"] + 1, "height": size["height"]})
                    page.wait_for_timeout(200)
                    page.set_viewport_size(size)
            step += 1
        page.wait_for_timeout(500)
    return "by itself" if step == 0 else "after input"


def _viewer_failure(what: str, page, tmp_path: Path, events: list[dict], received: list[dict], errors) -> str:
    """The message of a failed viewer check: what the viewer sent (``ready`` means its WebAssembly started), what
    the kernel sent it, the viewer's own failure text and the page's console errors; a screenshot of the page is
    kept as an artefact."""
    shot = artifact_path("gflab_notebook_lab_failure.png", tmp_path)
    try:
        page.screenshot(path=str(shot))
        fail = page.locator(".rerun-fail-message").all_inner_texts()
    except Exception as e:  # noqa: BLE001 - the message must still be written
        fail = [f"(page not readable: {e})"]
    return (f"{what} (viewer events, _t in s since the server started: {events}; "
            f"kernel to widgets: {received}; viewer failure text: {fail}; console errors: {errors}; "
            f"screenshot: {shot})")


_PROMPTS = "() => [...document.querySelectorAll('.jp-Notebook .jp-CodeCell .jp-InputPrompt')].map(e => e.textContent.trim())"

# the kernel is idle (the status bar names the kernel, so it is ours) and either all code cells have an execution
# count, or a cell failed (Run All then stops: the cells after it never run)
_RUN_ENDED = """([kernel]) => {
    const prompts = [...document.querySelectorAll('.jp-Notebook .jp-CodeCell .jp-InputPrompt')]
        .map(e => e.textContent.trim());
    const idle = [...document.querySelectorAll('.jp-StatusBar-Widget')]
        .some(e => e.innerText.includes(kernel + ' | Idle'));
    const failed = [...document.querySelectorAll('.jp-Notebook .jp-OutputArea-output')]
        .some(e => e.innerText.includes('Traceback'));
    return idle && (failed || (prompts.length > 0 && prompts.every(t => /^\\[\\d+\\]:$/.test(t))));
}"""


@pytest.mark.skipif(not have_chromium(), reason=NO_CHROMIUM)
def test_notebook_runs_in_jupyterlab(lab, tmp_path):
    import cv2
    from playwright import sync_api as playwright
    from rerun.chunk import RrdReader

    t0 = lab.started
    base, token, out = lab.base, lab.token, lab.out
    t_server = time.perf_counter() - t0
    events: list[dict] = []
    with playwright.sync_playwright() as pw:
        browser = launch(pw)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            blocked = block_external(page, (base + "/",))
            errors = collect_errors(page)
            received: list[dict] = []  # what the kernel sent to the widgets (for the failure messages)

            def stamp(items):  # seconds since the server started, for the failure messages
                return [{**e, "_t": round(time.perf_counter() - t0, 1)} for e in items]

            def on_websocket(ws):
                ws.on("framesent", lambda p: events.extend(stamp(_viewer_events(p))))
                ws.on("framereceived", lambda p: received.extend(stamp(_kernel_messages(p))))

            page.on("websocket", on_websocket)
            page.goto(f"{base}/lab/tree/{NOTEBOOK.name}?token={token}")
            page.wait_for_function(f"() => [...document.querySelectorAll('.jp-StatusBar-Widget')]"
                                   f".some(e => e.innerText.includes('{KERNEL_NAME} | Idle'))", timeout=120_000)
            n_code = page.locator(".jp-Notebook .jp-CodeCell").count()
            assert n_code == sum(c["cell_type"] == "code" for c in json.loads(NOTEBOOK.read_text())["cells"])
            t_open = time.perf_counter() - t0

            # Run → Run All Cells
            page.locator(".lm-MenuBar-item", has_text=re.compile(r"^Run$")).click()
            page.locator(".lm-Menu-item:has(.lm-Menu-itemLabel:text-is('Run All Cells'))").click()
            page.wait_for_function(_RUN_ENDED, arg=[KERNEL_NAME], timeout=RUN_TIMEOUT_MS, polling=1000)
            t_run = time.perf_counter() - t0

            # no error output, no widget that failed to display
            texts = page.locator(".jp-OutputArea-output").all_inner_texts()
            stderr = page.locator('.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]')
            bad = [t for t in texts + stderr.all_inner_texts() if re.search(r"Traceback|\w*Error\b", t)]
            assert not bad, bad
            prompts = page.evaluate(_PROMPTS)
            assert len(prompts) == n_code and all(re.fullmatch(r"\[\d+\]:", p) for p in prompts), prompts
            notebook_text = page.locator(".jp-Notebook").inner_text()
            assert "Error displaying widget" not in notebook_text
            rrd = out / "inspect_scene.rrd"
            assert f"recording: {rrd}" in notebook_text  # the kernel got this test's environment
            assert "plan for candidate #" in notebook_text and "replay: " in notebook_text

            # the Inspector: its three sliders, and every picture shown is loaded (hidden ones are display: none)
            sliders = page.locator(".jupyter-widgets.widget-slider")
            assert sliders.count() >= 1
            labels = [t.strip() for t in page.locator(".widget-slider .widget-label").all_inner_texts()]
            assert {"quality ≥", "top-k", "candidate"} <= set(labels), labels
            assert page.get_by_role("button", name=PLAN_BUTTON).is_visible()
            images = page.evaluate("""() => [...document.querySelectorAll('.jp-Notebook img.widget-image')]
                .map(e => ({shown: getComputedStyle(e).display !== 'none', w: e.naturalWidth, ok: e.complete}))""")
            shown = [i for i in images if i["shown"]]
            assert len(shown) >= 5 and all(i["ok"] and i["w"] > 0 for i in shown), images  # capture, cloud, inspector

            # the embedded Rerun viewer opened the exported recording
            (entry,) = RrdReader(rrd).recordings()
            page.wait_for_function("() => document.querySelector('.jp-OutputArea-output canvas') !== null",
                                   timeout=120_000)
            viewer = page.locator(".jp-OutputArea-output canvas").first
            how_opened = _wait_looking_at(page, viewer,
                                          lambda: any(e.get("type") == "recording_open" for e in events), 240)
            opened = [e for e in events if e.get("type") == "recording_open"]
            assert opened, _viewer_failure("the Rerun viewer never reported an open recording", page, tmp_path,
                                           events, received, errors)
            assert opened[0]["recording_id"] == entry.recording_id, (opened, entry.recording_id)
            page.wait_for_timeout(3000)  # a few frames painted on SwiftShader
            assert page.locator(".rerun-fail-message").count() == 0
            assert not page.get_by_text("Loading Rerun…").is_visible()
            box = viewer.bounding_box()
            assert box and box["width"] > 400 and box["height"] > 400, box
            viewer_shot = artifact_path("gflab_notebook_lab_viewer.png", tmp_path)
            viewer.screenshot(path=str(viewer_shot))
            img = cv2.imread(str(viewer_shot))
            assert img is not None and float(np.std(img)) > 10.0  # the viewer's panels, not a blank canvas
            t_viewer = time.perf_counter() - t0

            # the Inspector's button: plan + replay in the kernel, result and plot shown, that run in the viewer
            page.get_by_role("button", name=PLAN_BUTTON).click()
            info = page.locator(".widget-html pre", has_text=re.compile(r"replay: |^error:"))
            info.wait_for(timeout=RUN_TIMEOUT_MS)
            result = info.inner_text()
            assert "error:" not in result and "plan for candidate #" in result, result
            # the known answer: the shipped weights' grasp of scene01 is lifted with a pinch
            assert "replay: SUCCESS (ok)" in result, result
            page.wait_for_function(
                "() => [...document.querySelectorAll('.jp-Notebook img.widget-image')]"
                ".every(e => getComputedStyle(e).display !== 'none' && e.complete && e.naturalWidth > 0)",
                timeout=30_000)
            def pressed_run_opened():
                return [e for e in events if e.get("type") == "recording_open"
                        and e.get("recording_id") != entry.recording_id]

            how_opened += ", pressed run: " + _wait_looking_at(page, viewer, pressed_run_opened, 180)
            assert pressed_run_opened(), _viewer_failure("the pressed run's recording never opened", page,
                                                         tmp_path, events, received, errors)
            t_press = time.perf_counter() - t0
            page.wait_for_timeout(2000)

            # the whole notebook in one picture: a viewport as tall as the notebook's cells, scrolled to the top
            height = page.evaluate("""() => {
                const outer = document.querySelector('.jp-WindowedPanel-outer');
                const cells = outer.querySelectorAll('.jp-Cell');
                return cells[cells.length - 1].getBoundingClientRect().bottom - outer.getBoundingClientRect().top
                    + outer.scrollTop; }""")
            page.evaluate("() => document.querySelector('.jp-WindowedPanel-outer').scrollTo(0, 0)")
            page.set_viewport_size({"width": 1280, "height": min(int(height) + 180, 16000)})
            page.wait_for_timeout(2000)
            shot = artifact_path("gflab_notebook_lab.png", tmp_path)
            page.screenshot(path=str(shot))
        finally:
            browser.close()

    full = cv2.imread(str(shot))
    assert full is not None and float(np.std(full)) > 10.0
    # The viewer asks api.github.com for its latest release (an update notice); block_external answers it 404 and
    # chromium logs "Failed to load resource" for it. Only failed loads of the URLs we answered are filtered.
    filtered = [e for e in errors if e.text.startswith("Failed to load resource") and e.url in blocked]
    real = [e for e in errors if e not in filtered]
    assert not real, (real, blocked, lab.log.read_text()[-3000:])
    if "after input" in how_opened:  # passed, but only once looked at: shown in pytest's warnings summary
        warnings.warn(f"the embedded Rerun viewer opened a recording only after input events ({how_opened})")
    print(f"\n[test_notebook_browser] server {t_server:.1f} s, lab open {t_open - t_server:.1f} s, "
          f"run all {t_run - t_open:.1f} s, viewer {t_viewer - t_run:.1f} s, button {t_press - t_viewer:.1f} s; "
          f"the viewer opened the recordings: {how_opened}; "
          f"screenshots {shot} and {viewer_shot}; answered 404: {blocked}; filtered console errors: "
          f"{[(e.text, e.url) for e in filtered]}")
