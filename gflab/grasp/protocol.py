"""What the pipeline needs from a grasp detector: the :class:`Predictor` protocol.

:class:`gflab.grasp.predictor.GraspPredictor` (a trained network) and :class:`gflab.grasp.reference.ReferencePredictor`
(the ground-truth grasps of a synthetic capture) both satisfy it, so the chain, the benchmarks and the tests can run
with either. Only typing is imported here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:  # pragma: no cover
    from gflab.grasp.predictor import PredictionResult
    from gflab.pointcloud.scene import SceneCloud
    from gflab.types import Capture


@runtime_checkable
class Predictor(Protocol):
    """A detector of image grasps, used as ``set_capture(...)`` then ``predict(...)`` (SamPredictor's shape).

    ``set_capture`` takes the RGB-D capture and its scene cloud (table plane, object clusters; used to choose where
    to look); ``predict`` returns the ranked grasps in the capture's original pixels with the maps behind them.

    A detector with maps may also offer ``predict_objects(labels, per_object, threshold)`` (each object's own best
    grasps, :meth:`gflab.grasp.predictor.GraspPredictor.predict_objects`); :func:`gflab.pipeline.run_detect` adds
    them when it is there. The reference predictor has none: its list already holds every object's grasps.
    """

    def set_capture(self, capture: "Capture", cloud: "SceneCloud | None" = None, policy: str | None = None) -> None:
        """Prepare the predictions for ``capture`` (the expensive part, done once per capture)."""
        ...

    def predict(self, top_k: int = 5, threshold: float = 0.1) -> "PredictionResult":
        """At most ``top_k`` grasps of quality ≥ ``threshold``, best first."""
        ...
