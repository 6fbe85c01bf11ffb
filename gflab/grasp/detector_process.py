"""The detector in a worker process, so that loading it overlaps with the other start-up work.

``gflab grasp`` spends its first seconds loading libraries: the detector (PyTorch and the checkpoint, about 2 s on
two cores, or about 0.3 s for the checkpoint's cached ONNX export run by ONNX Runtime, :mod:`gflab.grasp.exported`),
Open3D, Pinocchio, TOPP-RA, SAPIEN and Rerun for the later stages (about 2 s more). One process loads them one after
the other. :class:`DetectorProcess` starts a child process that loads the detector at once, while the calling
process imports what its own stages need (:func:`gflab.pipeline.prefetch_modules`); on two cores the two run side by
side. The caller then waits for the child's word that the weights loaded (a bad checkpoint is raised there, before
any compute: a checkpoint is only ever exported after PyTorch loaded it with every check), builds the point cloud,
and sends the capture with the objects' pixel box (all the detector needs from the cloud); the child sends back the
:class:`~gflab.grasp.predictor.PredictionResult`. ``gflab grasp`` sends the cloud too
(:meth:`DetectorProcess.detect_and_refine`): the child then also decodes each object's own grasps, the analytic
grasps, and refines them all into 6-DoF poses while the caller imports its later stages' libraries, and the caller
only checks the gripper against the cloud and ranks (:func:`gflab.lift.refine.refine_candidates` with ``refined``).

The child runs the predictor :func:`gflab.pipeline.load_predictor` builds with ``exported=True``: the cached export
when there is one (its maps are PyTorch's within 1e-4; the decoded grasps agree to 1e-5 px on the sample scene and
the shared captures), else the PyTorch module — then the in-process predictor's answer bit for bit — which the child
exports into the cache while the caller plans (:meth:`DetectorProcess.prepare_recording`), for the next command.
:attr:`DetectorProcess.backend` says which ran. It answers any number of captures and ends after
:meth:`DetectorProcess.close`, or when the parent goes away (its pipe closes).

After the detection the child is idle while the caller plans and replays on its one core, so ``gflab grasp`` has it
write the run's Rerun recording: :meth:`DetectorProcess.prepare_recording` right after the detection (the child
imports Rerun and builds the robot model meanwhile), :meth:`DetectorProcess.start_recording` with the arguments of
:func:`gflab.record.record_run` when the run is complete, and :meth:`DetectorProcess.finish_recording` once the
caller has written the other files (:func:`gflab.runs.write_run_files`). The recording is the one the caller would
have written itself: the same function on the same (pickled) data.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from gflab.errors import GflabError

if TYPE_CHECKING:
    import numpy as np

    from gflab.capture import Capture
    from gflab.types import Grasp2D
    from gflab.grasp.predictor import PredictionResult
    from gflab.pointcloud.scene import SceneCloud

#: what the predictor imports on its first image (the crops' resizing, the peak search) and what refining the
#: image grasps imports (:meth:`DetectorProcess.detect_and_refine`): the child imports them right after the weights
#: load
PREDICT_MODULES = ("cv2", "scipy.ndimage", "gflab.pointcloud.scene", "gflab.lift.refine", "gflab.lift.candidates",
                   "gflab.lift.gripper_model", "gflab.lift.analytic", "gflab.lift.robustness")

#: what the child imports when told to prepare a recording (Rerun, the robot model's libraries, the meshes)
RECORD_MODULES = ("gflab.record", "gflab.robot.kinematics", "gflab.sim.objects", "trimesh")

#: seconds a dead child is waited for, to report its exit code
EXIT_WAIT_S = 5.0


class DetectorProcess:
    """A grasp predictor (``"tiles"`` policy, as :func:`gflab.pipeline.load_predictor`) served by a child process.

    It stands in for :class:`~gflab.grasp.predictor.GraspPredictor` in :func:`gflab.pipeline.run_detect`: only
    :meth:`set_capture`, :meth:`predict` and :meth:`predict_objects`. The child starts loading ``weights`` (a
    checkpoint path or a baseline's name) when this object is made; :meth:`wait_loaded` (called by the first
    :meth:`predict` at the latest) raises the loader's own error for a checkpoint it cannot load (a
    :class:`~gflab.errors.CheckpointError` naming the file), so a caller can check the weights before any compute
    and do something else while they load.
    """

    policy = "tiles"

    def __init__(self, weights: str | Path) -> None:
        # A fresh interpreter running this module (not multiprocessing's spawn, which re-imports the caller's main
        # script: a script without a __main__ guard would run again), talking over two pipes of its own.
        import gflab

        self.weights = str(weights)
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        env = dict(os.environ)
        root = str(Path(gflab.__file__).resolve().parents[1])  # the child imports this very gflab
        env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "gflab.grasp.detector_process", str(to_child_r), str(from_child_w),
                 self.weights], pass_fds=(to_child_r, from_child_w), stdin=subprocess.DEVNULL, env=env)
        except OSError as e:
            for fd in (to_child_r, to_child_w, from_child_r, from_child_w):
                os.close(fd)
            raise GflabError(f"{self.weights}: could not start the detector process ({e})") from None
        os.close(to_child_r)
        os.close(from_child_w)
        self._to_child = Connection(to_child_w, readable=False)
        self._from_child = Connection(from_child_r, writable=False)
        self._pending: tuple[Any, ...] | None = None
        self._loaded = False
        #: what runs the network once loaded: "onnx" (the checkpoint's cached export) or "torch"
        self.backend: str | None = None
        self._meanwhile: Callable[[], None] | None = None

    def set_capture(self, capture: "Capture", cloud: "SceneCloud | None" = None, policy: str | None = None) -> None:
        """Keep the capture and its objects' pixel box (from ``cloud``) for the next :meth:`predict`."""
        from gflab.grasp.predictor import capture_roi

        policy = policy or self.policy
        self._pending = (capture, capture_roi(capture, cloud, policy), policy)

    def wait_loaded(self) -> None:
        """Wait until the child has loaded the weights; raise its error when it could not (e.g. a
        :class:`~gflab.errors.CheckpointError` naming the file). Returns at once after the first call."""
        if self._loaded:
            return
        status, value = self._receive()
        if status == "error":
            raise value
        self._loaded = True
        self.backend = value

    def poll_loaded(self) -> bool:
        """Whether the child has loaded the weights, without waiting; raises its error as :meth:`wait_loaded` does
        once the child has reported one."""
        if not self._loaded and self._from_child.poll():
            self.wait_loaded()
        return self._loaded

    def meanwhile(self, work: Callable[[], None]) -> None:
        """Run ``work`` once, in this process, while the child computes its answer to the next request (a command
        imports the later stages' libraries there instead of waiting)."""
        self._meanwhile = work

    def predict(self, top_k: int = 5, threshold: float = 0.1, min_distance: int = 5, sigma: float = 2.0
                ) -> "PredictionResult":
        """The child's :meth:`GraspPredictor.predict` on the capture last set (same arguments, same result)."""
        if self._pending is None:
            raise RuntimeError("call set_capture before predict")
        kwargs = {"top_k": int(top_k), "threshold": float(threshold), "min_distance": int(min_distance),
                  "sigma": float(sigma)}
        return self._ask("predict", self._pending, kwargs)

    def predict_objects(self, labels: "np.ndarray", per_object: int = 2, threshold: float = 0.1,
                        min_distance: int = 5, sigma: float = 2.0) -> list["Grasp2D"]:
        """The child's :meth:`GraspPredictor.predict_objects` on the maps of the last :meth:`predict`."""
        kwargs = {"per_object": int(per_object), "threshold": float(threshold), "min_distance": int(min_distance),
                  "sigma": float(sigma)}
        return self._ask("predict_objects", labels, kwargs)

    def detect_and_refine(self, cloud: "SceneCloud", top_k: int, analytic: bool = True) -> tuple[Any, ...]:
        """:func:`gflab.pipeline.detect_and_refine` in the child, on the capture last set and ``cloud``: the
        detection, each object's own grasps, the analytic grasps and the refinement of them all, in one request
        while this process does the :meth:`meanwhile` work. Returns what that function returns."""
        if self._pending is None:
            raise RuntimeError("call set_capture before detect_and_refine")
        return self._ask("detect_refine", (self._pending, cloud), {"top_k": int(top_k), "analytic": bool(analytic)})

    def prepare_recording(self) -> None:
        """Have the child import :data:`RECORD_MODULES` and build the robot model now, without waiting for it: a
        later :meth:`start_recording` finds them loaded. A failure there is left for the recording to report. A
        child serving a checkpoint with PyTorch first exports it into the cache (:mod:`gflab.grasp.exported`)."""
        self.wait_loaded()
        self._send(("prepare_recording", None, None))

    def start_recording(self, path: str | Path, kwargs: dict[str, Any]) -> None:
        """Have the child write ``path`` with :func:`gflab.record.record_run` (``kwargs``: its keyword arguments,
        :func:`gflab.runs.recording_args`) and return at once; :meth:`finish_recording` waits for it."""
        self.wait_loaded()
        self._send(("record", (str(path), kwargs), None))

    def finish_recording(self) -> Path:
        """Wait for the recording of :meth:`start_recording`; returns its path, or raises the child's error (e.g.
        a :class:`~gflab.errors.GflabError` naming the file it could not write)."""
        return Path(self._answer())

    def abort(self) -> None:
        """End the child now (killed, and waited for) and close the pipes: after an error or Ctrl-C the caller
        removes the folder the child may be writing into."""
        try:
            self._proc.kill()
            self._proc.wait(EXIT_WAIT_S)
        except (OSError, subprocess.TimeoutExpired):
            pass
        self._to_child.close()  # no word to a killed child
        self._from_child.close()

    def _send(self, message: tuple[str, Any, Any]) -> None:
        try:
            self._to_child.send(message)
        except OSError:
            self._ended()
        except BaseException:  # e.g. Ctrl-C in the middle of a message: the child could only misread what follows
            self.abort()
            raise

    def _ask(self, what: str, payload: Any, kwargs: dict[str, Any]) -> Any:
        self.wait_loaded()
        self._send((what, payload, kwargs))
        work, self._meanwhile = self._meanwhile, None
        if work is not None:
            work()
        return self._answer()

    def _answer(self) -> Any:
        """The child's answer to the oldest request not yet answered, or its error raised."""
        status, value = self._receive()
        if status == "error":
            raise value
        return value

    def _receive(self) -> tuple[str, Any]:
        try:
            return self._from_child.recv()
        except (EOFError, OSError):
            self._ended()

    def _ended(self) -> None:
        try:
            code = self._proc.wait(EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            code = None
        raise GflabError(f"{self.weights}: the detector process ended without an answer (exit code {code})") from None

    def close(self) -> None:
        """Tell the child to end (it frees the network's memory) without waiting for it: PyTorch takes a while to
        exit and the caller has better things to do. Safe to call twice."""
        if not self._to_child.closed:
            try:
                self._to_child.send(("stop", None, None))
            except OSError:
                pass
            finally:
                self._to_child.close()
                self._from_child.close()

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


def _prepare_recording() -> None:
    """Import :data:`RECORD_MODULES` and build the robot model (what :func:`gflab.record.record_run` needs first);
    an error is left for the recording itself to raise."""
    import importlib

    try:
        for name in RECORD_MODULES:
            importlib.import_module(name)
        from gflab.robot.kinematics import get_robot

        get_robot()
    except Exception:  # noqa: BLE001 - record_run imports and builds these again and reports the error
        pass


def _serve(conn_in: Connection, conn_out: Connection, weights: str) -> None:
    """The child: load the predictor and say so (or send the error and end), then answer ``predict`` requests until
    ``stop`` or the parent goes away."""
    try:
        from gflab.grasp.exported import ExportedNetwork
        from gflab.pipeline import load_predictor

        predictor = load_predictor(weights, exported=True)
    except Exception as e:
        conn_out.send(("error", _picklable(e)))
        return
    backend = "onnx" if isinstance(predictor.model, ExportedNetwork) else "torch"
    conn_out.send(("loaded", backend))
    to_export = backend == "torch" and Path(weights).is_file()  # a checkpoint (not a baseline) PyTorch serves
    import importlib

    for name in PREDICT_MODULES:  # while the parent builds the point cloud, not in the first request's time
        importlib.import_module(name)
    while True:
        try:
            what, payload, kwargs = conn_in.recv()
        except (EOFError, OSError):
            return
        try:
            if what == "predict":
                capture, roi, policy = payload
                predictor.set_capture_roi(capture, roi, policy=policy)
                answer = predictor.predict(**kwargs)
            elif what == "predict_objects":
                answer = predictor.predict_objects(payload, **kwargs)
            elif what == "detect_refine":
                from gflab.pipeline import detect_and_refine

                (capture, roi, policy), cloud = payload
                predictor.set_capture_roi(capture, roi, policy=policy)
                answer = detect_and_refine(predictor, capture, cloud, **kwargs)
            elif what == "prepare_recording":  # no answer: the caller goes on planning
                if to_export:  # once: the next command loads without PyTorch
                    from gflab.grasp.exported import export_checkpoint

                    export_checkpoint(predictor.model, predictor.config, weights)
                    to_export = False
                _prepare_recording()
                continue
            elif what == "record":
                from gflab.record import record_run

                path, record_kwargs = payload
                answer = str(record_run(path, **record_kwargs))
            else:  # "stop"
                return
        except Exception as e:
            conn_out.send(("error", _picklable(e)))
            continue
        conn_out.send(("ok", answer))


if __name__ == "__main__":  # the child: python -m gflab.grasp.detector_process FD_IN FD_OUT WEIGHTS
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; its exit ends this process
    try:
        _serve(Connection(int(sys.argv[1]), writable=False), Connection(int(sys.argv[2]), readable=False),
               sys.argv[3])
    except (BrokenPipeError, EOFError):  # the parent went away
        pass
