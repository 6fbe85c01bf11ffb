"""Model registry (timm style): ``@register_model`` builders, ``create_model(name)``, ``list_models()``.

Every registered model maps B×C_in×H×W float32 (H, W divisible by 32) to a dict of four B×1×H×W raw maps
``{"quality", "cos", "sin", "width"}``. Names ending in ``_test`` are tiny random-init variants for tests and are
hidden by :func:`list_models` unless ``include_test=True``.

Example::

    from gflab.grasp.registry import create_model
    net = create_model("graspformer_s", in_chans=4)
    net = create_model("graspformer_s", checkpoint="runs/a/best.pt")  # rebuilt from the file's config + weights
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Callable

from torch import nn

from gflab.errors import CheckpointError, GflabError

_MODELS: dict[str, Callable[..., nn.Module]] = {}
_MODEL_MODULES = ("gflab.grasp.graspformer", "gflab.grasp.ggcnn", "gflab.grasp.grconvnet")


class UnknownModelError(GflabError, ValueError):
    """A model name that is not registered (also a ValueError)."""


def register_model(fn: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
    """Register a builder ``fn(in_chans: int = 4, **kwargs) -> nn.Module`` under ``fn.__name__``."""
    name = fn.__name__
    if name in _MODELS and _MODELS[name] is not fn and _MODELS[name].__module__ != fn.__module__:
        raise ValueError(f"model {name!r} is already registered by {_MODELS[name].__module__}")
    _MODELS[name] = fn
    return fn


def _load_builtin_models() -> None:
    for mod in _MODEL_MODULES:
        importlib.import_module(mod)


def list_models(include_test: bool = False) -> list[str]:
    """Sorted names of the registered models; ``*_test`` variants only with ``include_test=True``."""
    _load_builtin_models()
    return sorted(n for n in _MODELS if include_test or not n.endswith("_test"))


def is_model(name: str) -> bool:
    """True when ``name`` is a registered model (test variants included)."""
    _load_builtin_models()
    return name in _MODELS


def create_model(name: str, in_chans: int = 4, checkpoint: str | Path | None = None, **kwargs) -> nn.Module:
    """Build a registered model.

    Args:
        name: registered name (see :func:`list_models`).
        in_chans: input channels (4 = RGB-D, 1 = depth only, 3 = RGB).
        checkpoint: optional gflab checkpoint (see :mod:`gflab.grasp.checkpoint`); the model is rebuilt with the
            checkpoint's ``in_chans`` and ``model_kwargs`` (``kwargs`` given here override them) and its weights
            are loaded. The checkpoint's model name must equal ``name`` and its ``in_chans`` must equal ``in_chans``.
        kwargs: passed to the builder (e.g. ``attn="msa"``, ``dcm_norm="l1"``).

    Returns: the model (train mode, float32, CPU).

    Raises: UnknownModelError (a ValueError and GflabError) listing the known names; CheckpointError for a bad or
        mismatching checkpoint.
    """
    _load_builtin_models()
    if name not in _MODELS:
        known = ", ".join(sorted(_MODELS))
        raise UnknownModelError(f"unknown model {name!r}; known models: {known}")
    if checkpoint is None:
        return _MODELS[name](in_chans=in_chans, **kwargs)
    from gflab.grasp.checkpoint import read_checkpoint, load_state_into

    ckpt = read_checkpoint(checkpoint)
    config = ckpt["config"]
    if config.get("model") != name:
        raise CheckpointError(
            f"{checkpoint}: checkpoint holds model {config.get('model')!r}, not the requested {name!r}"
        )
    if int(config.get("in_chans", 4)) != in_chans:
        raise CheckpointError(
            f"{checkpoint}: checkpoint was trained with in_chans={config.get('in_chans')}, "
            f"not in_chans={in_chans}; pass in_chans={config.get('in_chans')}"
        )
    model_kwargs = dict(config.get("model_kwargs") or {})
    model_kwargs.update(kwargs)
    model = _MODELS[name](in_chans=in_chans, **model_kwargs)
    load_state_into(model, ckpt["state_dict"], checkpoint)
    return model
