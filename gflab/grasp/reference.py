"""The reference (oracle) predictor: the ground-truth grasps of a synthetic capture, as a detector would give them.

With it, ``gflab bench sim --oracle`` measures lifting, planning and the replay with a perfect detector (an upper bound
that separates detector errors from the rest of the chain), and the tests run the chain without depending on a
trained model.
"""

from __future__ import annotations

import math

import numpy as np

from gflab.errors import GflabError
from gflab.types import Capture, Grasp2D


class ReferencePredictor:
    """A :class:`gflab.grasp.protocol.Predictor` that returns a synthetic capture's reference grasps.

    It projects ``scene.json``'s reference antipodal grasps (``objects[*].grasps_base``: base frame, ``center`` (3,)
    m, unit closing ``axis`` (3,), ``width`` m; best first) into the image with the capture's ``T_base_camera``:
    the best ``per_object`` of every object, interleaved across objects, quality 0.99, 0.98, ...

    Args:
        per_object: reference grasps taken from each object.
        width_margin: the image width is the contact distance times this (a detector's rectangles are wider than
            the object).
        jaw_px: jaw size of the rectangles, pixels.
    """

    def __init__(self, per_object: int = 3, width_margin: float = 1.2, jaw_px: float = 10.0) -> None:
        self.per_object, self.width_margin, self.jaw_px = per_object, width_margin, jaw_px
        self.capture: Capture | None = None

    def set_capture(self, capture: Capture, cloud=None, policy: str | None = None) -> None:
        """Use ``capture`` (needs ``scene`` from scene.json and ``T_base_camera``)."""
        if capture.scene is None or capture.T_base_camera is None:
            raise GflabError(f"{capture.path}: the reference predictor needs scene.json and T_base_camera")
        self.capture = capture

    def predict(self, top_k: int = 5, threshold: float = 0.0, **_: object):
        """The reference grasps in original pixels (at most ``top_k``); the maps are empty 8×8 placeholders."""
        from gflab.geometry import inv_T, transform_points
        from gflab.grasp.predictor import ImageTransform, PredictionResult

        cap = self.capture
        if cap is None:
            raise GflabError("ReferencePredictor: call set_capture before predict")
        T_camera_base = inv_T(cap.T_base_camera)
        K = cap.intrinsics
        per_obj = []
        for o in cap.scene.get("objects", []):
            gs = []
            for g in o.get("grasps_base", [])[: self.per_object]:
                c = np.asarray(g["center"], float)
                a = np.asarray(g["axis"], float) * float(g["width"]) / 2.0
                uv = K.project(transform_points(T_camera_base, np.stack([c - a, c + a])))
                d = uv[1] - uv[0]
                gs.append((tuple(uv.mean(axis=0)), math.atan2(d[1], d[0]), float(np.hypot(*d)) * self.width_margin))
            per_obj.append(gs)
        out: list[Grasp2D] = []
        for i in range(self.per_object):
            for gs in per_obj:
                if i < len(gs):
                    c, ang, w = gs[i]
                    out.append(Grasp2D(c, ang, w, self.jaw_px, quality=round(0.99 - 0.01 * len(out), 4)))
        out = [g for g in out if g.quality >= threshold][: max(int(top_k), 1)]
        z = np.zeros((8, 8), np.float32)
        maps = {"quality": z, "cos": z, "sin": z, "width": z, "angle": z, "width_px": z}
        h, w = cap.shape
        tf = ImageTransform(scale=1.0, offset=(0.0, 0.0), original_size=(h, w), model_size=(8, 8),
                            crop_box=(0, 0, w, h))
        return PredictionResult(out, maps, tf, list(out))
