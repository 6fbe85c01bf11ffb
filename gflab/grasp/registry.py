"""Model registry (timm style): ``@register_model`` builders, ``create_model(name)``, ``list_models()``.

Every registered model maps B×C_in×H×W float32 (H, W divisible by 32) to a dict of four B×1×H×W raw maps
``{"quality", "cos", "sin", "width"}``. Names ending in ``_test`` are tiny random-init variants for tests and are
hidden by :func:`list_models` unless ``include_test=True``.

Example::

    from gflab.grasp.registry import create_model
    net = create_model("graspformer_s", in_chans=4)

Checkpoints live one level up: :mod:`gflab.grasp.checkpoint` depends on this module, never the reverse; rebuild a
model from a file with its ``load_checkpoint(path)`` or ``create_model_from_checkpoint(name, path)``.
"""

from __future__ import annotations

import importlib
from typing import Callable

from torch import nn

from gflab.errors import GflabError

_MODELS: dict[str, Callable[..., nn.Module]] = {}
_MODEL_MODULES = ("gflab.grasp.graspformer", "gflab.grasp.ggcnn", "gflab.grasp.grconvnet", "gflab.grasp.baselines")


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


def create_model(name: str, in_chans: int = 4, **kwargs) -> nn.Module:
    """Build a registered model with fresh (random) weights.

    Args:
        name: registered name (see :func:`list_models`).
        in_chans: input channels (4 = RGB-D, 1 = depth only, 3 = RGB).
        kwargs: passed to the builder (e.g. ``attn="msa"``, ``dcm_norm="l1"``).

    Returns: the model (train mode, float32, CPU); see the module docstring for models rebuilt from checkpoints.

    Raises: UnknownModelError (a ValueError and GflabError) listing the known names.
    """
    _load_builtin_models()
    if name not in _MODELS:
        known = ", ".join(sorted(_MODELS))
        raise UnknownModelError(f"unknown model {name!r}; known models: {known}")
    return _MODELS[name](in_chans=in_chans, **kwargs)
