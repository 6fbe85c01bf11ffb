"""The inspection notebook and its helpers (gflab.notebook).

- ``notebooks/inspect_scene.ipynb`` is executed headless with nbclient in a kernel of this interpreter (a
  kernelspec written to a temp ``JUPYTER_PATH``); with the shipped weights when installed, else with a
  random-init checkpoint (the notebook must then say "no grasp" or carry on with whatever it found, never fail).
- The helpers are tested in-process on ``samples/scene01`` with the oracle predictor of ``test_pipeline``
  (scene.json's reference grasps), so the candidates, the plan and the replay are real.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "notebooks" / "inspect_scene.ipynb"
SCENE = REPO / "samples" / "scene01"


def _random_checkpoint(path: Path) -> Path:
    import torch

    from gflab.grasp.checkpoint import save_checkpoint
    from gflab.grasp.preprocess import INPUT_NORM
    from gflab.grasp.registry import create_model

    torch.manual_seed(0)
    return save_checkpoint(path, create_model("graspformer_test"),
                           {"model": "graspformer_test", "in_chans": 4, "width_norm": 100.0,
                            "input_norm": INPUT_NORM, "size": 224})


def _texts(nb) -> list[str]:
    """All text the executed notebook printed or displayed (stream and text/plain outputs), per cell."""
    out = []
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        t = []
        for o in c.get("outputs", []):
            if o.output_type == "stream":
                t.append(o.text)
            elif "data" in o and "text/plain" in o["data"]:
                t.append(o["data"]["text/plain"])
        out.append("".join(t))
    return out


# ---------------------------------------------------------------------------------------------------------------
# the notebook, headless

def _execute(tmp: Path, prelude: str | None = None, force_random: bool = False):
    """Execute the notebook headless in a kernel of this interpreter; returns (executed nb, tmp, shipped)."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    from gflab.weights import DEFAULT_WEIGHTS, WEIGHTS_DIR

    # a kernelspec for THIS interpreter, found first through JUPYTER_PATH
    kdir = tmp / "jupyter" / "kernels" / "python3"
    kdir.mkdir(parents=True, exist_ok=True)
    (kdir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "gflab test kernel", "language": "python"}))
    shipped = (WEIGHTS_DIR / DEFAULT_WEIGHTS).exists() and not force_random
    env = {"JUPYTER_PATH": str(tmp / "jupyter"), "GFLAB_NOTEBOOK_OUT": str(tmp / "out"),
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2"), "GFLAB_NO_PROGRESS": "1"}
    if not shipped:
        env["GFLAB_WEIGHTS"] = str(_random_checkpoint(tmp / "random_init.pt"))
    saved = {k: os.environ.get(k) for k in [*env, "GFLAB_WEIGHTS"]}
    os.environ.update(env)
    if shipped:
        os.environ.pop("GFLAB_WEIGHTS", None)
    try:
        nb = nbformat.read(NOTEBOOK, as_version=4)
        if prelude:
            nb.cells.insert(0, nbformat.v4.new_code_cell(prelude))
        nb.cells.append(nbformat.v4.new_code_cell(
            "import sys\nprint('KERNEL_PREFIX=' + sys.prefix)\nprint('KERNEL_EXE=' + sys.executable)"))
        # the working directory is notebooks/, as when a user opens the notebook in Jupyter
        client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                         resources={"metadata": {"path": str(REPO / "notebooks")}})
        client.execute()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb, tmp, shipped


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The notebook as shipped: the shipped weights, or a random-init checkpoint through $GFLAB_WEIGHTS."""
    return _execute(tmp_path_factory.mktemp("notebook"))


ORACLE_PRELUDE = """
from gflab.grasp.reference import ReferencePredictor
import gflab.pipeline as _pipeline
_run_detect = _pipeline.run_detect
_pipeline.run_detect = lambda d, **kw: _run_detect(d, **{**kw, "predictor": ReferencePredictor()})
"""


def test_notebook_is_clean_and_uses_the_default_scene():
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.get("outputs") for c in code), "commit the notebook without outputs"
    assert 'SCENE_DIR = "samples/scene01"' in code[0].source and "resolve_weights()" in code[0].source
    assert nb.metadata["kernelspec"]["name"] == "python3"


def test_notebook_runs_headless(executed):
    nb, tmp, shipped = executed
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors, errors
    texts = _texts(nb)
    # it ran in this interpreter (the project's venv when the tests run from it)
    assert f"KERNEL_PREFIX={sys.prefix}\n" in texts[-1] and f"KERNEL_EXE={sys.executable}\n" in texts[-1]
    alltext = "\n".join(texts)
    assert "GraspFormer:" in alltext and "point cloud:" in alltext
    assert ("random_init.pt" in alltext) != shipped
    assert "plan" in alltext
    assert shipped, "the shipped weights are part of the package (gflab/weights/)"
    assert "replay: SUCCESS (ok)" in alltext, alltext[-2000:]  # the known answer: scene01 is lifted by them
    rrd = tmp / "out" / "inspect_scene.rrd"
    assert f"recording: {rrd}" in alltext
    assert rrd.exists() and rrd.read_bytes()[:4] == b"RRF2"  # Rerun's file magic
    widgets = [o for c in nb.cells for o in c.get("outputs", [])
               if "data" in o and "application/vnd.jupyter.widget-view+json" in o["data"]]
    assert len(widgets) >= 3  # capture, cloud, inspector (+ the replay plot when there is a plan)


def test_notebook_with_candidates_plans_replays_and_plots(tmp_path):
    """The candidate → plan → replay → plot path of the notebook, with the oracle standing in for the model."""
    nb, tmp, _ = _execute(tmp_path, prelude=ORACLE_PRELUDE, force_random=True)
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors, errors
    alltext = "\n".join(_texts(nb))
    assert "lifted to 6-DoF poses" in alltext and "no grasp" not in alltext
    assert "T_base_tcp (z = approach" in alltext and "width_m = 0.0" in alltext
    assert "plan for candidate #" in alltext and "duration" in alltext and "retreat" in alltext
    assert "replay: SUCCESS (ok)" in alltext  # the oracle's reference grasp of scene01 is lifted
    replay_cell = next(c for c in nb.cells if c.cell_type == "code" and "height_plot" in c.source)
    assert any("application/vnd.jupyter.widget-view+json" in o.get("data", {}) for o in replay_cell.outputs)
    assert (tmp / "out" / "inspect_scene.rrd").read_bytes()[:4] == b"RRF2"


# ---------------------------------------------------------------------------------------------------------------
# the helpers, in-process

@pytest.fixture(scope="module")
def oracle_det():
    from gflab.grasp.reference import ReferencePredictor
    from gflab.pipeline import run_detect

    det = run_detect(SCENE, predictor=ReferencePredictor(), top_k=5, analytic=False)  # the reference grasps alone
    assert len(det.poses) >= 3
    return det


def test_png_round_trip_keeps_rgb_order():
    import cv2

    from gflab.notebook import png_bytes

    img = np.zeros((4, 5, 3), np.uint8)
    img[..., 0] = 200  # pure red in RGB
    img[1, 2] = (1, 2, 3)
    back = cv2.imdecode(np.frombuffer(png_bytes(img), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert np.array_equal(back, img)
    with pytest.raises(ValueError):
        png_bytes(img.astype(np.float32))


def test_depth_image_marks_holes_and_orders_near_far():
    from gflab.notebook import depth_image

    d = np.tile(np.linspace(0.5, 1.0, 10, dtype=np.float32), (4, 1))
    d[0, 0] = 0.0
    d[0, 1] = np.nan
    img = depth_image(d)
    assert img.shape == (4, 10, 3) and img.dtype == np.uint8
    assert not img[0, :2].any()  # holes are black
    near, far = img[2, 0].astype(int), img[2, -1].astype(int)
    assert near[2] > near[0] and far[0] > far[2]  # turbo: near blue, far red


def test_scatter_view_projects_and_draws_nearest_on_top():
    from gflab.notebook import scatter_view

    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.1, 0.1, 0.0], [-0.1, -0.1, 0.0]])
    cols = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0, 0, 1.0]])
    img = scatter_view(pts, cols, (0, 1), 2, size=201, extent=(np.array([-0.1] * 3), np.array([0.1] * 3)),
                       point_px=1)
    # the extent (0.2 m, +10 %) spans 181 px; the point (0, 0) lands on the centre pixel (100, 100), where the
    # higher (z = 0.1) green point hides the red one; +x is right and +y up on screen
    assert tuple(img[100, 100]) == (0, 255, 0)
    s = 181 / 0.22
    for x, y in ((0.1, 0.1), (-0.1, -0.1)):
        assert tuple(img[round(100 - y * s), round(100 + x * s)]) == (0, 0, 255)
    assert (img == 245).all(axis=-1).mean() > 0.9  # background elsewhere


def test_resolve_weights_precedence(tmp_path, monkeypatch):
    from gflab.errors import CheckpointError
    from gflab.notebook import resolve_weights

    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    a.write_bytes(b"x")
    b.write_bytes(b"x")
    monkeypatch.setenv("GFLAB_WEIGHTS", str(a))
    assert resolve_weights() == a
    assert resolve_weights(b) == b  # an explicit path beats the environment
    monkeypatch.setenv("GFLAB_WEIGHTS", str(tmp_path / "missing.pt"))
    with pytest.raises(CheckpointError, match="missing.pt.*GFLAB_WEIGHTS"):
        resolve_weights()


def test_inspector_sliders_follow_threshold_and_candidate(oracle_det):
    from gflab.notebook import Inspector, candidate_indices

    det = oracle_det
    ins = Inspector(det, threshold=0.1, top_k=3)
    assert ins.candidates == candidate_indices(det, 0.1, 3) == [0, 1, 2]
    assert ins.selected == 0 and ins.candidate.max == 3
    before = ins.overlay.value
    ins.candidate.value = 2
    assert ins.selected == 1 and ins.overlay.value != before
    assert "candidate #2" in ins.pose.value and "T_base_tcp" in ins.pose.value
    ins.threshold.value = 0.995  # the reference grasps have qualities 0.99, 0.98, ...
    assert ins.candidates == [] and ins.selected is None and ins.candidate.max == 1
    assert "no grasp" in ins.status.value and "no grasp candidate" in ins.pose.value
    ins.plan_button.click()  # what a user's press does; with nothing selected there is nothing to plan
    assert ins.last is not None and ins.last[0].plan is None and ins.last[1] is None
    assert "no grasp candidate to plan" in ins.plan_info.value and "replay: skipped" in ins.plan_info.value
    ins.threshold.value = 0.5
    ins.top_k.value = 5
    assert ins.candidates == list(range(min(5, len(det.poses))))


def test_plan_candidate_maps_ranks_and_replays(oracle_det, tmp_path):
    from gflab.notebook import (export_recording, height_plot, plan_candidate, plan_text, pose_text,
                                replay_outcome, replay_text)

    det = oracle_det
    assert "width_m = " in pose_text(det, 0) and pose_text(det, None).startswith("no grasp")
    first = plan_candidate(det, 0)
    assert first.plan is not None and first.attempts[0].rank == 1
    # plan a later candidate first: its rank (in det.poses) is reported, not its place in the try order
    k = first.rank - 1
    sel = plan_candidate(det, k)
    assert sel.rank == k + 1 and [a.to_json() for a in sel.attempts] == [{"rank": k + 1, "ok": True}] and sel.order[0] == k
    assert np.allclose(sel.plan.T_base_tcp, first.plan.T_base_tcp)
    txt = plan_text(sel)
    assert f"candidate #{k + 1}" in txt and all(p in txt for p in ("approach", "close", "lift"))
    rep = replay_outcome(det, sel)
    assert rep is not None and rep.extra["object_source"] == "scene.json"
    # the same replay as the pipeline's (replays are deterministic within a process); the verdict itself is
    # test_pipeline's business
    from gflab.pipeline import replay

    ref = replay(sel.det, sel.plan)
    assert (rep.success, rep.reason, rep.object_id) == (ref.success, ref.reason, ref.object_id)
    assert rep.lift_height_m == pytest.approx(ref.lift_height_m, abs=1e-9)
    assert replay_text(rep).startswith(f"replay: {'SUCCESS' if ref.success else 'FAILED'} ({ref.reason})")
    img = height_plot(rep, sel.plan)
    assert img.shape == (260, 560, 3) and (img[..., 2] > img[..., 0] + 100).any()  # the blue height curve
    rrd = export_recording(det, sel, rep, tmp_path / "sub" / "x.rrd")
    assert rrd == tmp_path / "sub" / "x.rrd" and rrd.read_bytes()[:4] == b"RRF2"


def test_no_grasp_path_still_exports(oracle_det, tmp_path):
    import dataclasses

    from gflab.notebook import cloud_panel, export_recording, overlay_image, plan_candidate, plan_text, \
        replay_outcome, replay_text

    det = dataclasses.replace(oracle_det, poses=(), collision_free=())
    out = plan_candidate(det, None)
    assert out.plan is None and plan_text(out) == "plan: no grasp candidate to plan"
    rep = replay_outcome(det, out)
    assert rep is None and "skipped" in replay_text(rep)
    assert overlay_image(det, [], None).shape == det.capture.color.shape
    assert cloud_panel(det.cloud, det.T_base_camera).shape[0] == 320
    assert export_recording(det, out, None, tmp_path / "none.rrd").exists()


def test_zoomed_overlay_maps_grasps_into_the_crop(oracle_det):
    import dataclasses

    from gflab.grasp.predictor import ImageTransform
    from gflab.notebook import overlay_image

    det = oracle_det
    g = det.poses[0].grasp2d
    x0, y0 = int(g.center[0]) - 100, int(g.center[1]) - 80
    tf = ImageTransform.for_crop(x0, y0, 160, 224, det.capture.shape)
    det = dataclasses.replace(det, prediction=dataclasses.replace(det.prediction, transform=tf))
    img = overlay_image(det, [0], 0, zoom=True, out_width=640)  # 160 px crop -> 4x
    assert img.shape == (640, 640, 3)
    u, v = (np.asarray(g.center) - (x0, y0) + 0.5) * 4 - 0.5
    assert tuple(img[round(v), round(u)]) == (40, 120, 255)  # the selected grasp's centre dot, in blue
    full = overlay_image(det, [0], 0)
    assert full.shape == det.capture.color.shape
    assert tuple(full[round(g.center[1]), round(g.center[0])]) == (40, 120, 255)
