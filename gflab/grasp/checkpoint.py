"""gflab checkpoints: one ``torch.save`` file holding the model's config, weights and optional extras.

File content (a dict, loadable with ``torch.load(weights_only=True)``)::

    {"format": "gflab-checkpoint", "version": 1,
     "config": {"model": "graspformer_s", "in_chans": 4, "model_kwargs": {...},      # needed to rebuild
                "width_norm": 150.0, "input_norm": "...", "size": 224,              # preprocessing contract
                "dataset": {...}, "epoch": 37, "metrics": {...}, ...},               # provenance (free form)
     "state_dict": {name: tensor},      # float32, or float16 when saved with half=True
     "dtype": "float32" | "float16",
     "extra": {...} | None}             # e.g. optimizer state; tensors/containers/primitives only

``config`` must be JSON-serialisable (it is checked with ``json.dumps`` when saving). Files are written to a
temporary file in the same folder and renamed, so a crash never leaves a half-written checkpoint under the
final name.
"""

from __future__ import annotations

import json
import math
import os
import pickle
from pathlib import Path
from typing import Any

import torch
from torch import nn

from gflab.errors import CheckpointError
from gflab.fileio import atomic_path
from gflab.grasp.preprocess import check_input_norm
from gflab.grasp.registry import UnknownModelError, create_model

FORMAT = "gflab-checkpoint"
VERSION = 1


def save_checkpoint(path: str | Path, model: nn.Module, config: dict, extra: dict | None = None,
                    half: bool = False) -> Path:
    """Write ``model``'s weights with ``config`` (and ``extra``) to ``path`` atomically.

    Args:
        path: destination file (parent folders are created).
        model: the network; its ``state_dict()`` is stored (moved to CPU).
        config: JSON-serialisable dict; must contain ``"model"`` (a registered name) and ``"in_chans"``.
        extra: optional dict of tensors/containers/primitives (e.g. ``{"optimizer": opt.state_dict()}``).
        half: store floating-point tensors as float16 (about half the size); loading converts back to float32.

    Returns: the path written.
    Raises: CheckpointError if ``config`` lacks ``model``/``in_chans`` or is not JSON-serialisable.
    """
    path = Path(path)
    if not isinstance(config, dict) or "model" not in config or "in_chans" not in config:
        raise CheckpointError(f"{path}: config must be a dict with 'model' and 'in_chans' keys")
    try:
        config = json.loads(json.dumps(config))  # a plain-JSON copy (tuples → lists)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: config is not JSON-serialisable: {exc}") from exc
    state = {}
    for k, v in model.state_dict().items():
        v = v.detach().cpu()
        if half and v.is_floating_point():
            v = v.half()
        state[k] = v.clone()
    payload = {"format": FORMAT, "version": VERSION, "config": config, "state_dict": state,
               "dtype": "float16" if half else "float32", "extra": extra}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        torch.save(payload, fh)
        fh.flush()
        os.fsync(fh.fileno())
    return path


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read and validate a checkpoint file; returns the payload dict with a float32 ``state_dict``.

    Raises: CheckpointError (missing, unreadable/truncated, not a gflab checkpoint, unsupported version, or trained
        with an input normalisation this gflab does not prepare: :func:`gflab.grasp.preprocess.check_input_norm`).
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        if "GLOBAL" not in str(exc):  # not a refused Python object: garbage or a truncated legacy pickle
            raise CheckpointError(f"{path}: cannot read checkpoint (truncated or corrupt: not a file written by "
                                  "torch.save)") from None
        # a pickle of Python objects: refused, never executed
        raise CheckpointError(f"{path}: not a gflab checkpoint (it holds Python objects that a safe load refuses"
                              f"{_refused_global(exc)})") from None
    except Exception as exc:  # truncated zip, other read errors
        raise CheckpointError(f"{path}: cannot read checkpoint (truncated or corrupt?): {_first_line(exc)}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a gflab checkpoint (no 'format': '{FORMAT}' entry)")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path}: unsupported checkpoint version {payload.get('version')!r} (expected {VERSION})")
    config, state = payload.get("config"), payload.get("state_dict")
    if not isinstance(config, dict) or "model" not in config or not isinstance(state, dict):
        raise CheckpointError(f"{path}: checkpoint lacks a config with 'model' or a state_dict")
    try:
        check_input_norm(config)
    except ValueError as exc:
        raise CheckpointError(f"{path}: {exc}") from None
    _check_config(config, path)
    payload["state_dict"] = {k: (v.float() if torch.is_tensor(v) and v.is_floating_point() else v)
                             for k, v in state.items()}
    bad = [k for k, v in payload["state_dict"].items()
           if torch.is_tensor(v) and v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise CheckpointError(f"{path}: weights are not finite ({len(bad)} tensor(s) hold NaN or inf, e.g. "
                              f"{bad[0]!r}: a diverged training run?)")
    return payload


#: Input channels a gflab model can take (4 = depth + RGB, 1 = depth, 3 = RGB; :mod:`gflab.grasp.predictor`).
IN_CHANS = (1, 3, 4)
#: Model input sides a checkpoint may declare (pixels; a multiple of 32, the encoder's coarsest stride).
SIZE_RANGE = (32, 2048)


def _check_config(config: dict, path: Path) -> None:
    """The config entries detection relies on: ``in_chans`` in :data:`IN_CHANS`, ``size`` a multiple of 32 within
    :data:`SIZE_RANGE`, ``width_norm`` a positive number, ``model_kwargs`` an object (each optional)."""
    def refuse(why: str) -> None:
        raise CheckpointError(f"{path}: not a gflab checkpoint ({why})")

    c = config.get("in_chans", 4)
    if isinstance(c, bool) or not isinstance(c, int) or c not in IN_CHANS:
        refuse(f"in_chans {c!r}; gflab models take {', '.join(map(str, IN_CHANS))} input channels")
    size = config.get("size", 224)
    lo, hi = SIZE_RANGE
    sides = size if isinstance(size, list) and len(size) == 2 else [size]  # a side, or [height, width]
    if any(isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi or v % 32 for v in sides):
        refuse(f"size {size!r}; the model input side must be a multiple of 32 from {lo} to {hi} px")
    w = config.get("width_norm", 150.0)
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w <= 0:
        refuse(f"width_norm {w!r}; it must be a positive number of pixels")
    if not isinstance(config.get("model_kwargs") or {}, dict):
        refuse("model_kwargs is not an object")


def _first_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message (at most 200 characters)."""
    return next((ln.strip() for ln in str(exc).splitlines() if ln.strip()), type(exc).__name__)[:200]


def _refused_global(exc: BaseException) -> str:
    """The Python object a refused pickle names (for the one-line message; torch's hint to load it unsafely is not
    repeated)."""
    import re

    m = re.search(r"Unsupported global: GLOBAL ([\w.]+)", str(exc)) or re.search(r"GLOBAL ([\w.]+)", str(exc))
    return f": {m.group(1)}" if m else ""


def load_state_into(model: nn.Module, state_dict: dict, path: str | Path) -> None:
    """``model.load_state_dict(state_dict, strict=True)``, raising CheckpointError naming ``path`` on mismatch."""
    try:
        model.load_state_dict(state_dict, strict=True)
    except RuntimeError as exc:
        msg = str(exc).split("\n")
        detail = "; ".join(m.strip() for m in msg[1:4] if m.strip())
        raise CheckpointError(f"{path}: weights do not match the model: {detail or msg[0]}") from exc


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> tuple[nn.Module, dict]:
    """Rebuild the model stored in ``path`` and load its weights.

    The model is ``create_model(config["model"], in_chans=config["in_chans"], **config.get("model_kwargs", {}))``.

    Returns: (model in eval mode, float32 on ``map_location``; the config dict). ``extra`` is available via
        :func:`read_checkpoint`.
    Raises: CheckpointError for a missing/corrupt/foreign file, an unknown model name or mismatching weights.
    """
    payload = read_checkpoint(path, map_location=map_location)
    config = payload["config"]
    try:
        model = create_model(config["model"], in_chans=int(config.get("in_chans", 4)),
                             **dict(config.get("model_kwargs") or {}))
    except UnknownModelError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
    except TypeError as exc:
        raise CheckpointError(f"{path}: model_kwargs do not fit model {config['model']!r}: {exc}") from exc
    load_state_into(model, payload["state_dict"], path)
    model.to(map_location)
    model.eval()
    return model, config


def create_model_from_checkpoint(name: str, path: str | Path, in_chans: int = 4, **kwargs) -> nn.Module:
    """Build registered model ``name`` with the checkpoint's ``model_kwargs`` (``kwargs`` override them) and load its
    weights; the checkpoint must hold model ``name`` trained with ``in_chans`` input channels.

    Returns: the model (train mode, float32, CPU), like :func:`gflab.grasp.registry.create_model`.
    Raises: CheckpointError for a bad file, another model name, another ``in_chans`` or mismatching weights;
        UnknownModelError for an unregistered ``name``.
    """
    ckpt = read_checkpoint(path)
    config = ckpt["config"]
    if config.get("model") != name:
        raise CheckpointError(f"{path}: checkpoint holds model {config.get('model')!r}, not the requested {name!r}")
    if int(config.get("in_chans", 4)) != in_chans:
        raise CheckpointError(
            f"{path}: checkpoint was trained with in_chans={config.get('in_chans')}, "
            f"not in_chans={in_chans}; pass in_chans={config.get('in_chans')}"
        )
    model_kwargs = dict(config.get("model_kwargs") or {})
    model_kwargs.update(kwargs)
    model = create_model(name, in_chans=in_chans, **model_kwargs)
    load_state_into(model, ckpt["state_dict"], path)
    return model
