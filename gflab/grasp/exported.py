"""The detector's network exported to ONNX and run by ONNX Runtime: ``gflab grasp`` without importing PyTorch.

On two cores importing PyTorch takes about 1.8 s, the longest part of ``gflab grasp``'s start-up; ONNX Runtime
imports in about 0.2 s and runs the same network. A checkpoint is exported (``torch.onnx.export``, batch size
dynamic) the first time a command loads it with PyTorch, checked against PyTorch on two probe batches (every map
within :data:`MAX_ABS_DIFF`) and kept in the cache folder, ``<cache>/onnx/<sha256 of the checkpoint file>.onnx``
(:func:`gflab.caching.cache_root`; ``GFLAB_CACHE_DIR=off`` disables it). The checkpoint's config travels in the
ONNX file's metadata. Only a checkpoint that loaded with every check of :func:`gflab.grasp.checkpoint.read_checkpoint`
is ever exported, so a bad file is refused by PyTorch as before; a cache entry that is unreadable, of another
format or gflab version, or made for other bytes is ignored (the checkpoint loads with PyTorch and is exported
again).

:class:`ExportedNetwork` stands in for the PyTorch module in :class:`~gflab.grasp.predictor.GraspPredictor`:
B×C×h×w float32 in, the dict of four B×1×h×w maps out (numpy).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gflab.grasp.maps import MAP_KEYS

if TYPE_CHECKING:
    import torch

log = logging.getLogger(__name__)

#: Version of the exported file's layout (its metadata keys); another version is exported again.
EXPORT_FORMAT = 1
#: Largest difference allowed between an exported network's maps and PyTorch's on the probe batches.
MAX_ABS_DIFF = 1e-4
#: ONNX opset of the export.
OPSET = 17
#: Batch sizes of the probe inputs the export is checked on (the detector runs 1 to ~20 tiles at once).
PROBE_BATCHES = (1, 3)


def checkpoint_digest(path: str | Path) -> str:
    """SHA-256 (hex) of the checkpoint file's bytes: the cache key of its export."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def export_path(path: str | Path) -> Path | None:
    """Where the export of checkpoint ``path`` is cached, or None when the cache is disabled."""
    from gflab.caching import cache_root

    root = cache_root()
    return None if root is None else root / "onnx" / f"{checkpoint_digest(path)}.onnx"


def _gflab_version() -> str:
    """This gflab's version: an export made by another one is made again (its checkpoint checks may differ)."""
    import gflab

    return str(gflab.__version__)


def _threads() -> int:
    """ONNX Runtime's intra-op threads: ``OMP_NUM_THREADS`` when set (as PyTorch would use), else the CPU count."""
    try:
        n = int(os.environ.get("OMP_NUM_THREADS", "0"))
    except ValueError:
        n = 0
    return n if n > 0 else (os.cpu_count() or 1)


class ExportedNetwork:
    """An exported grasp network in an ONNX Runtime session (CPU): ``net(x)`` with ``x`` B×C×h×w float32 →
    ``{"quality", "cos", "sin", "width"}`` B×1×h×w float32 arrays."""

    def __init__(self, onnx_path: str | Path) -> None:
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = _threads()
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        # no busy-waiting between runs: the threads would take the core the calling command works on
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.path = Path(onnx_path)
        self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        names = tuple(o.name for o in self.session.get_outputs())
        if sorted(names) != sorted(MAP_KEYS):
            raise ValueError(f"{self.path}: outputs {names}, expected {MAP_KEYS}")
        self._input = self.session.get_inputs()[0].name

    def __call__(self, x: np.ndarray) -> dict[str, np.ndarray]:
        out = self.session.run(None, {self._input: np.ascontiguousarray(x, np.float32)})
        return {o.name: a for o, a in zip(self.session.get_outputs(), out)}

    @property
    def config(self) -> dict[str, Any]:
        """The checkpoint's config, as stored at export."""
        return json.loads(self.metadata["gflab_config"])


def load_exported(path: str | Path) -> tuple[ExportedNetwork, dict[str, Any]] | None:
    """The cached export of checkpoint ``path`` and its config, or None (no ONNX Runtime, no cache, no entry, or an
    entry that is unreadable, of another format or made for other bytes)."""
    try:
        target = export_path(path)
    except OSError:
        return None
    if target is None or not target.is_file():
        return None
    try:
        net = ExportedNetwork(target)
        meta = net.metadata
        if (int(meta.get("gflab_export_format", -1)) != EXPORT_FORMAT
                or meta.get("gflab_checkpoint_sha256") != target.stem or meta.get("gflab_version") != _gflab_version()):
            return None
        return net, net.config
    except ImportError:
        return None
    except Exception as e:  # noqa: BLE001 - a broken cache entry: the checkpoint loads with PyTorch instead
        log.warning("%s: unusable export of %s (%s); loading the checkpoint with PyTorch", target, path, e)
        return None


def export_checkpoint(model: "torch.nn.Module", config: dict[str, Any], path: str | Path) -> Path | None:
    """Export ``model`` (loaded from checkpoint ``path`` with ``config``) into the cache, checked against PyTorch;
    returns the cached file, or None when the cache is disabled, ONNX or ONNX Runtime is missing, the config is
    not JSON, or the check fails (nothing is kept then)."""
    import torch

    from gflab.fileio import atomic_path

    try:
        import onnx  # noqa: F401 - torch.onnx.export needs it
        import onnxruntime  # noqa: F401
        target = export_path(path)
        meta = {"gflab_config": json.dumps(config), "gflab_export_format": str(EXPORT_FORMAT),
                "gflab_version": _gflab_version()}
    except (ImportError, OSError, TypeError, ValueError):
        return None
    if target is None:
        return None
    meta["gflab_checkpoint_sha256"] = target.stem
    size, chans = int(config.get("size", 224)), int(config.get("in_chans", 4))
    gen = torch.Generator().manual_seed(0)
    probes = [torch.randn(b, chans, size, size, generator=gen) for b in PROBE_BATCHES]
    model = model.eval()
    try:
        with atomic_path(target) as tmp:
            with torch.inference_mode():
                expected = [model(x) for x in probes]
            with warnings.catch_warnings():  # the tracer's notes on shape checks the fixed input side makes constant
                warnings.simplefilter("ignore")
                torch.onnx.export(model, (probes[0],), str(tmp), dynamo=False, input_names=["x"],
                                  output_names=list(MAP_KEYS), dynamic_axes={"x": {0: "batch"}}, opset_version=OPSET)
            _set_metadata(tmp, meta)
            net = ExportedNetwork(tmp)
            for x, ref in zip(probes, expected):
                got = net(x.numpy())
                diff = max(float(np.max(np.abs(got[k] - ref[k].numpy()))) for k in MAP_KEYS)
                if not diff <= MAX_ABS_DIFF:
                    raise ValueError(f"exported maps differ from PyTorch's by {diff:.2e} (batch {len(x)})")
    except Exception as e:  # noqa: BLE001 - the export is an optimisation only: PyTorch keeps serving
        log.warning("%s: not exported to ONNX (%s); PyTorch serves it", path, e)
        return None
    return target


def _set_metadata(onnx_path: Path, meta: dict[str, str]) -> None:
    """Write ``meta`` into the ONNX file's ``metadata_props``."""
    import onnx

    m = onnx.load(str(onnx_path))
    for k, v in meta.items():
        m.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    onnx.save(m, str(onnx_path))
