"""The detector in a worker process, so that loading it overlaps with the other start-up work.

``gflab grasp`` spends its first seconds loading libraries: PyTorch and the checkpoint for the detector (about 2 s),
Open3D, Pinocchio, TOPP-RA, SAPIEN and Rerun for the later stages (about 3 s more). One process loads them one
after the other. :class:`DetectorProcess` starts a child process that imports PyTorch and loads the checkpoint at
once, while the calling process imports what its own stages need (:func:`gflab.pipeline.prefetch_modules`);
on two cores the two run side by side. The caller then waits for the child's word that the weights loaded (a bad
checkpoint is raised there, before any compute), builds the point cloud, and sends the capture with the objects'
pixel box (all the detector needs from the cloud); the child sends back the
:class:`~gflab.grasp.predictor.PredictionResult`.

The child runs the very predictor :func:`gflab.pipeline.load_predictor` builds, so the result is the one the
in-process predictor gives (the same network, the same decoding). It answers any number of captures and ends with
:meth:`DetectorProcess.close` (or with the parent: it is a daemon process).
"""

from __future__ import annotations

import multiprocessing
import pickle
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gflab.errors import GflabError

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

    from gflab.capture import Capture
    from gflab.grasp.predictor import PredictionResult
    from gflab.pointcloud.scene import SceneCloud

#: seconds :meth:`DetectorProcess.close` waits for the child to end before it is terminated
CLOSE_TIMEOUT_S = 5.0


class DetectorProcess:
    """A grasp predictor (``"tiles"`` policy, as :func:`gflab.pipeline.load_predictor`) served by a child process.

    It stands in for :class:`~gflab.grasp.predictor.GraspPredictor` in :func:`gflab.pipeline.run_detect`: only
    :meth:`set_capture` and :meth:`predict`. The child starts loading ``weights`` (a checkpoint path or a baseline's
    name) when this object is made; :meth:`wait_loaded` (called by the first :meth:`predict` at the latest) raises
    the loader's own error for a checkpoint it cannot load (a :class:`~gflab.errors.CheckpointError` naming the
    file), so a caller can check the weights before any compute and do something else while they load.
    """

    policy = "tiles"

    def __init__(self, weights: str | Path) -> None:
        ctx = multiprocessing.get_context("spawn")  # never fork: the parent may hold threads (rich, OpenMP)
        self._conn, child_conn = ctx.Pipe()
        self.weights = str(weights)
        self._proc = ctx.Process(target=_serve, args=(child_conn, self.weights), name="gflab-detector", daemon=True)
        self._proc.start()
        child_conn.close()
        self._pending: tuple[Any, ...] | None = None
        self._loaded = False

    def set_capture(self, capture: "Capture", cloud: "SceneCloud | None" = None, policy: str | None = None) -> None:
        """Keep the capture and its objects' pixel box (from ``cloud``) for the next :meth:`predict`."""
        from gflab.grasp.predictor import workspace_roi

        policy = policy or self.policy
        if cloud is None and policy in ("tiles", "workspace"):
            from gflab.pointcloud import build_scene_cloud

            cloud = build_scene_cloud(capture)
        roi = workspace_roi(cloud) if policy in ("tiles", "workspace") else None
        self._pending = (capture, roi, policy)

    def wait_loaded(self) -> None:
        """Wait until the child has loaded the weights; raise its error when it could not (e.g. a
        :class:`~gflab.errors.CheckpointError` naming the file). Returns at once after the first call."""
        if self._loaded:
            return
        status, value = self._receive()
        if status == "error":
            raise value
        self._loaded = True

    def predict(self, top_k: int = 5, threshold: float = 0.1, min_distance: int = 5, sigma: float = 2.0
                ) -> "PredictionResult":
        """The child's :meth:`GraspPredictor.predict` on the capture last set (same arguments, same result)."""
        if self._pending is None:
            raise RuntimeError("call set_capture before predict")
        self.wait_loaded()
        kwargs = {"top_k": int(top_k), "threshold": float(threshold), "min_distance": int(min_distance),
                  "sigma": float(sigma)}
        try:
            self._conn.send(("predict", self._pending, kwargs))
        except (BrokenPipeError, ConnectionResetError, OSError):
            self._ended()
        status, value = self._receive()
        if status == "error":
            raise value
        return value

    def _receive(self) -> tuple[str, Any]:
        try:
            return self._conn.recv()
        except (EOFError, ConnectionResetError, OSError):
            self._ended()

    def _ended(self) -> None:
        self._proc.join(CLOSE_TIMEOUT_S)
        raise GflabError(f"{self.weights}: the detector process ended without an answer "
                         f"(exit code {self._proc.exitcode})") from None

    def close(self) -> None:
        """End the child (it frees the network's memory); safe to call twice."""
        if self._proc.is_alive():
            try:
                self._conn.send(("stop", None, None))
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(CLOSE_TIMEOUT_S)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(CLOSE_TIMEOUT_S)
        self._conn.close()

    def __enter__(self) -> "DetectorProcess":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _picklable(e: BaseException) -> BaseException:
    """``e`` when it survives pickling, else a GflabError with its text (the parent raises what it gets)."""
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:
        return GflabError(f"{type(e).__name__}: {e}")


def _serve(conn: "Connection", weights: str) -> None:
    """The child: load the predictor and say so (or send the error and end), then answer ``predict`` requests until
    ``stop`` or the parent goes away."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it ends this process
    try:
        from gflab.pipeline import load_predictor

        predictor = load_predictor(weights)
    except Exception as e:
        conn.send(("error", _picklable(e)))
        return
    conn.send(("loaded", None))
    while True:
        try:
            what, capture_roi, kwargs = conn.recv()
        except (EOFError, OSError):
            return
        if what != "predict":
            return
        try:
            capture, roi, policy = capture_roi
            predictor.set_capture_roi(capture, roi, policy=policy)
            conn.send(("ok", predictor.predict(**kwargs)))
        except Exception as e:
            conn.send(("error", _picklable(e)))
