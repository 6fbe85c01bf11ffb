"""GraspPredictor: the one ImageTransform maps model pixels back to original pixels exactly (fake models with known
peaks), crop policies, the preprocessing contract, and output shapes of a real (tiny, random) model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from gflab.errors import CheckpointError
from gflab.grasp.predictor import GraspPredictor, ImageTransform, square_crop
from gflab.types import Grasp2D

CONFIG = {"width_norm": 100.0, "size": 224}


def gaussian(h: int, w: int, x: float, y: float, sigma: float) -> torch.Tensor:
    yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                            indexing="ij")
    return torch.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma ** 2))


class PeakModel(nn.Module):
    """Outputs a Gaussian quality peak at a fixed model pixel with a fixed angle and normalised width."""

    def __init__(self, x: float, y: float, angle: float, width: float, sigma: float = 4.0) -> None:
        super().__init__()
        self.x, self.y, self.angle, self.width, self.sigma = x, y, angle, width, sigma
        self.seen: list[tuple[int, ...]] = []

    def forward(self, inp: torch.Tensor) -> dict[str, torch.Tensor]:
        self.seen.append(tuple(inp.shape))
        B, _, h, w = inp.shape
        q = gaussian(h, w, self.x, self.y, self.sigma)[None, None].repeat(B, 1, 1, 1)
        one = torch.ones_like(q)
        return {"quality": q, "cos": one * math.cos(2 * self.angle), "sin": one * math.sin(2 * self.angle),
                "width": one * self.width}


class MarkerModel(nn.Module):
    """Finds the depth bump in its input (channel 0, normalised depth) and puts the quality peak on its centroid."""

    def forward(self, inp: torch.Tensor) -> dict[str, torch.Tensor]:
        d = inp[0, 0]
        wts = torch.clamp(d.median() - d, min=0.0)
        wts = torch.where(wts > 0.2 * wts.max(), wts, torch.zeros_like(wts))
        h, w = d.shape
        yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                                indexing="ij")
        cx, cy = float((wts * xx).sum() / wts.sum()), float((wts * yy).sum() / wts.sum())
        q = gaussian(h, w, cx, cy, 8.0)[None, None]
        z = torch.zeros_like(q)
        return {"quality": q, "cos": z + 1.0, "sin": z, "width": z + 0.3}


def marker_image(H: int, W: int, u: float, v: float) -> tuple[np.ndarray, np.ndarray]:
    rgb = np.full((H, W, 3), 120, np.uint8)
    vv, uu = np.mgrid[0:H, 0:W]
    depth = (0.8 - 0.05 * np.exp(-((uu - u) ** 2 + (vv - v) ** 2) / (2 * 6.0 ** 2))).astype(np.float32)
    depth[5:9, 5:40] = 0.0  # a hole: inpainted by the preprocessing
    return rgb, depth


def test_transform_round_trip_and_cv2_convention() -> None:
    tf = ImageTransform.for_crop(100, 37, 300, 224, (480, 640))
    uv = np.array([[0.0, 0.0], [123.4, 456.7], [639.0, 479.0]])
    np.testing.assert_allclose(tf.to_original_points(tf.to_model_points(uv)), uv, atol=1e-9)
    g = Grasp2D((250.3, 180.9), 0.7, 40.0, 20.0, 0.9)
    g2 = tf.to_original(tf.to_model(g))
    np.testing.assert_allclose(g2.center, g.center, atol=1e-9)
    assert math.isclose(g2.width, g.width) and math.isclose(g2.angle, g.angle) and g2.quality == 0.9
    # cv2.resize's pixel-centre convention: a smooth blob's centroid lands where the transform says
    import cv2

    vv, uu = np.mgrid[0:480, 0:640]
    img = np.exp(-((uu - 190.3) ** 2 + (vv - 187.6) ** 2) / (2 * 5.0 ** 2)).astype(np.float32)
    crop = img[37:337, 100:400]
    small = cv2.resize(crop, (224, 224), interpolation=cv2.INTER_AREA)
    yy, xx = np.mgrid[0:224, 0:224]
    centroid = np.array([(small * xx).sum(), (small * yy).sum()]) / small.sum()
    np.testing.assert_allclose(tf.to_original_points(centroid), [190.3, 187.6], atol=0.02)


@pytest.mark.parametrize("roi, policy", [((200, 150, 330, 260), "workspace"), (None, "center"),
                                         ((500, 380, 639, 479), "workspace"), (None, "full")])
def test_known_model_peak_maps_back(roi, policy) -> None:
    """A fake model's peak at a known model pixel comes back at the expected original pixel (≤ 0.5 px)."""
    x_m, y_m, angle, wn = 150.0, 80.0, 0.4, 0.35
    model = PeakModel(x_m, y_m, angle, wn)
    pred = GraspPredictor(model, CONFIG)
    rgb, depth = marker_image(480, 640, 320.0, 240.0)
    pred.set_image(rgb, depth, roi=roi, policy=policy)
    tf = pred.transform
    x0, y0, x1, y1 = tf.crop_box
    if policy == "full":
        assert model.seen[-1] == (1, 4, 480, 640) and tf.scale == 1.0
        expected = np.array([x_m, y_m])
    else:
        assert model.seen[-1] == (1, 4, 224, 224)
        side = x1 - x0
        s = 224 / side
        expected = (np.array([x_m, y_m]) + 0.5) / s - 0.5 + np.array([x0, y0])  # cv2.resize convention
    res = pred.predict(top_k=3, threshold=0.1)
    assert len(res.grasps) == 1
    g = res.grasps[0]
    assert np.linalg.norm(np.array(g.center) - expected) <= 0.5
    assert abs(g.angle - angle) < 1e-3
    assert math.isclose(g.width, wn * CONFIG["width_norm"] / tf.scale, rel_tol=1e-3)
    assert res.maps["quality"].shape == tf.model_size
    full = res.maps_original()
    assert full["quality"].shape == (480, 640)
    iy, ix = np.unravel_index(np.nanargmax(full["quality"]), (480, 640))
    assert abs(ix - expected[0]) <= 1.0 and abs(iy - expected[1]) <= 1.0
    assert abs(np.nanmedian(full["width_px"]) - g.width) < 1e-2


@pytest.mark.parametrize("u, v, policy, roi", [(321.3, 207.6, "workspace", (280, 170, 360, 250)),
                                               (101.7, 402.2, "workspace", (40, 350, 160, 470)),
                                               (101.7, 402.2, "workspace", (0, 0, 639, 479)),  # padded crop
                                               (300.2, 250.9, "center", None),
                                               (211.4, 133.3, "full", None)])
def test_marker_found_in_original_pixels(u: float, v: float, policy: str, roi) -> None:
    """End to end: a depth bump drawn at a sub-pixel original position is found there (≤ 0.5 px), through crop,
    resize, inpainting, normalisation, the model and decoding."""
    pred = GraspPredictor(MarkerModel(), CONFIG)
    rgb, depth = marker_image(480, 640, u, v)
    pred.set_image(rgb, depth, roi=roi, policy=policy)
    res = pred.predict(top_k=1, threshold=0.0)
    assert np.linalg.norm(np.array(res.grasps[0].center) - [u, v]) <= 0.5


def test_full_policy_pads_to_multiple_of_32() -> None:
    model = PeakModel(10.0, 10.0, 0.0, 0.2)
    pred = GraspPredictor(model, CONFIG, policy="full")
    rgb, depth = marker_image(200, 300, 150.0, 100.0)
    pred.set_image(rgb, depth)
    assert model.seen[-1] == (1, 4, 224, 320)
    # a peak in the padding (outside the 300×200 image) is dropped
    model.x, model.y = 310.0, 215.0
    pred.set_image(rgb, depth)
    assert pred.predict(threshold=0.1).grasps == []


def test_square_crop_policy() -> None:
    # small ROI: at least half the short side, centred on the ROI, inside the image
    x0, y0, side = square_crop((300, 200, 340, 240), (480, 640))
    assert side == 240 and 0 <= x0 <= 640 - side and 0 <= y0 <= 480 - side
    assert x0 <= 300 and x0 + side >= 341 and y0 <= 200 and y0 + side >= 241
    # large ROI: grown by the padding, capped at the long side, may extend beyond the short side
    x0, y0, side = square_crop((0, 0, 639, 479), (480, 640))
    assert side == 640 and x0 == 0 and y0 < 0
    assert square_crop(None, (480, 640)) == (80, 0, 480)


def test_preprocessing_contract() -> None:
    from gflab.grasp.preprocess import INPUT_NORM

    with pytest.raises(CheckpointError, match="normalisation"):
        GraspPredictor(PeakModel(1, 1, 0, 0.1), {**CONFIG, "input_norm": "depth-minus-median"})
    GraspPredictor(PeakModel(1, 1, 0, 0.1), {**CONFIG, "input_norm": INPUT_NORM})
    # depth-only models get the depth channel only
    model = PeakModel(100.0, 100.0, 0.0, 0.2)
    pred = GraspPredictor(model, {**CONFIG, "in_chans": 1})
    rgb, depth = marker_image(480, 640, 320.0, 240.0)
    pred.set_image(rgb, depth)
    assert model.seen[-1] == (1, 1, 224, 224)
    assert np.all(np.isfinite(pred.input))  # holes were inpainted


def test_tiny_real_model_shapes() -> None:
    registry = pytest.importorskip("gflab.grasp.registry")
    torch.manual_seed(0)
    net = registry.create_model("graspformer_test")
    pred = GraspPredictor(net, CONFIG)
    rgb, depth = marker_image(480, 640, 320.0, 240.0)
    pred.set_image(rgb, depth, roi=(250, 180, 400, 300))
    res = pred.predict(top_k=5, threshold=0.0)
    assert 1 <= len(res.grasps) <= 5
    for k in ("quality", "cos", "sin", "width", "angle", "width_px"):
        assert res.maps[k].shape == (224, 224) and res.maps[k].dtype == np.float32
    for g in res.grasps:
        assert -0.5 <= g.center[0] < 639.5 and -0.5 <= g.center[1] < 479.5
    q = [g.quality for g in res.grasps]
    assert q == sorted(q, reverse=True)
    pred.set_image(rgb, depth, policy="full")
    assert pred.predict(threshold=0.0).maps["quality"].shape == (480, 640)


class RecordingModel(nn.Module):
    """Keeps a copy of every input batch; outputs flat maps."""

    def __init__(self) -> None:
        super().__init__()
        self.inputs: list[torch.Tensor] = []

    def forward(self, inp: torch.Tensor) -> dict[str, torch.Tensor]:
        self.inputs.append(inp.detach().clone())
        z = torch.zeros(inp.shape[0], 1, *inp.shape[2:])
        return {"quality": z + 0.5, "cos": z + 1.0, "sin": z, "width": z + 0.2}


def _holey_rgbd(H: int, W: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A textured RGB-D image with scattered single-pixel holes and a hole patch (NaN and 0 both mark holes)."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    vv, uu = np.mgrid[0:H, 0:W]
    depth = (0.7 + 0.05 * np.sin(uu / 17.0) * np.cos(vv / 11.0)).astype(np.float32)
    depth[rng.random((H, W)) < 0.3] = np.nan  # dense holes: a resize threshold on the valid share matters
    depth[10:30, 40:90] = 0.0
    return rgb, depth


@pytest.mark.parametrize("shape, roi, policy", [((480, 640), None, "center"),  # shrink 480 → 224
                                                ((480, 640), (0, 0, 639, 479), "workspace"),  # padded crop
                                                ((480, 640), (250, 180, 330, 250), "workspace"),
                                                ((120, 160), None, "center"),  # enlarge 120 → 224
                                                ((200, 300), None, "full")])  # padded to 224 × 320, no resize
def test_predictor_input_equals_dataset_input(shape, roi, policy) -> None:
    """The tensor the predictor feeds the network is the one the dataset path (crop_resize_sample, then
    normalize_rgbd, as in eval_view / GraspMapDataset) makes from the same RGB-D image and crop: bit-identical."""
    from gflab.data.common import GraspSample, clean_depth, crop_resize_sample
    from gflab.data.dataset import eval_view
    from gflab.grasp.preprocess import normalize_rgbd

    rgb, depth = _holey_rgbd(*shape)
    model = RecordingModel()
    pred = GraspPredictor(model, CONFIG)
    pred.set_image(rgb, depth, roi=roi, policy=policy)
    seen = model.inputs[-1][0].numpy()
    tf = pred.transform
    x0, y0, x1, y1 = tf.crop_box

    sample = GraspSample(rgb=rgb, depth=clean_depth(depth), mask=None, grasps=[Grasp2D((60.0, 50.0), 0.3, 30.0, 10.0)],
                         object_id="o", image_id="i", path="")
    view, M = crop_resize_sample(sample, (x0, y0, x1 - x0, y1 - y0), tf.model_size)
    x_data = normalize_rgbd(view.rgb, view.depth)
    assert seen.shape == x_data.shape == (4, *tf.model_size)
    np.testing.assert_array_equal(seen, x_data)
    np.testing.assert_array_equal(pred.input, x_data)
    np.testing.assert_allclose(M, tf.matrix, atol=1e-12)  # the same original → model pixel map
    if policy == "center":  # and it is the evaluation view of the whole image
        x_eval, _, vt = eval_view(sample, CONFIG["size"])
        np.testing.assert_array_equal(seen, x_eval)
        np.testing.assert_allclose(vt.M, tf.matrix, atol=1e-12)


def test_tiles_input_equals_dataset_input() -> None:
    """Each tile of the metric "tiles" policy is prepared by the same path."""
    from gflab.data.common import GraspSample, clean_depth, crop_resize_sample
    from gflab.grasp.preprocess import normalize_rgbd
    from gflab.types import CameraIntrinsics, Capture

    rgb, depth = _holey_rgbd(480, 640, seed=1)
    cap = Capture(rgb, depth, CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5))
    model = RecordingModel()
    pred = GraspPredictor(model, CONFIG, tile_m=0.2)
    tfs = pred.tiles_for(cap, (60, 50, 600, 430))
    assert len(tfs) > 1
    pred._run_tiles(rgb, depth, tfs)
    batch = model.inputs[-1].numpy()
    sample = GraspSample(rgb=rgb, depth=clean_depth(depth), mask=None, grasps=[], object_id="o", image_id="i", path="")
    for b, tf in enumerate(tfs):
        x0, y0, x1, y1 = tf.crop_box
        view, _ = crop_resize_sample(sample, (x0, y0, x1 - x0, y1 - y0), tf.model_size)
        np.testing.assert_array_equal(batch[b], normalize_rgbd(view.rgb, view.depth))


class TwoPeakModel(nn.Module):
    """A strong quality peak (1.0) at one model pixel and a weak one (0.3) at another."""

    def __init__(self, strong: tuple[float, float], weak: tuple[float, float]) -> None:
        super().__init__()
        self.strong, self.weak = strong, weak

    def forward(self, inp: torch.Tensor) -> dict[str, torch.Tensor]:
        _, _, h, w = inp.shape
        q = (gaussian(h, w, *self.strong, 6.0) + 0.3 * gaussian(h, w, *self.weak, 6.0))[None, None]
        z = torch.zeros_like(q)
        return {"quality": q, "cos": z + 1.0, "sin": z, "width": z + 0.3}


def test_each_object_gets_its_own_grasps_whatever_the_others_score() -> None:
    """The global list's single peak is the strong object's; each object's own pixels give the weak one its peak
    too, and an object where the quality stays below the threshold gets none."""
    H, W = 480, 640
    strong, weak = (200.0, 150.0), (420.0, 330.0)
    pred = GraspPredictor(TwoPeakModel(strong, weak), CONFIG)
    rgb, depth = marker_image(H, W, 320.0, 240.0)
    pred.set_image(rgb, depth, policy="full")  # model pixels are original pixels
    (top,) = pred.predict(top_k=1, threshold=0.1).grasps
    assert top.center == pytest.approx(strong, abs=0.5)
    yy, xx = np.mgrid[0:H, 0:W]
    labels = np.full((H, W), -1, np.int32)
    labels[(xx - strong[0]) ** 2 + (yy - strong[1]) ** 2 < 40 ** 2] = 0
    labels[(xx - weak[0]) ** 2 + (yy - weak[1]) ** 2 < 30 ** 2] = 1
    labels[(xx - 600) ** 2 + (yy - 60) ** 2 < 20 ** 2] = 2  # no quality there
    got = pred.predict_objects(labels, per_object=1, threshold=0.1)
    assert [g.center for g in got] == [pytest.approx(strong, abs=0.5), pytest.approx(weak, abs=0.5)]
    # the same smoothing as the global list (sigma 2 px on peaks of sigma 6 px: 1 / (1 + 4/36) of the height)
    assert got[0] == top and got[1].quality == pytest.approx(0.3 * 0.9, abs=0.01)
    assert pred.predict_objects(labels, per_object=1, threshold=0.5) == [got[0]]  # the weak one is below 0.5


def test_object_grasps_fill_up_objects_without_repeating_a_grasp() -> None:
    from gflab.pipeline import with_object_grasps

    labels = np.full((100, 100), -1, np.int32)
    labels[:, :50] = 0
    labels[:, 50:90] = 1

    def g(x: float, y: float) -> Grasp2D:
        return Grasp2D((x, y), 0.0, 20.0, 10.0, 0.5)

    listed = [g(10, 10), g(20, 20), g(60, 10)]  # object 0 twice, object 1 once
    own = [g(30, 30),  # object 0: already has two
           g(62, 12),  # object 1, 2.8 px from a listed grasp: the same grasp
           g(70, 40),  # object 1: its second
           g(80, 80),  # object 1: a third, over the cap
           g(95, 50)]  # on no object
    out = with_object_grasps(listed, own, labels, per_object=2, same_px=5.0)
    assert out[:3] == listed and [k.center for k in out[3:]] == [(70, 40)]
