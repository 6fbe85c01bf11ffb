"""Results remembered by the content of their inputs (arrays by their bytes), for work one run asks for twice.

:func:`content_key` is the digest, :func:`content_cached` a function's memory of its last few answers under it.
:func:`cache_root` is the folder of what is kept on disk between runs (convex decompositions, exported networks).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import inspect
from pathlib import Path
from typing import Any, Callable, TypeVar

import numpy as np

CACHE_ENV = "GFLAB_CACHE_DIR"
"""Environment variable: the cache folder (convex decompositions go to ``<it>/convex``, exported networks to
``<it>/onnx``); ``off`` disables the disk cache. Default ``$XDG_CACHE_HOME/gflab`` or ``~/.cache/gflab``."""

_F = TypeVar("_F", bound=Callable[..., Any])


def _digest(h: Any, value: Any) -> None:
    """Feed ``value`` (arrays, numbers, None, text, and lists or tuples of them) into ``h`` by content."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"a{a.dtype.str}{a.shape}|".encode() + a.tobytes())
    elif isinstance(value, (list, tuple)):
        h.update(f"l{len(value)}|".encode())
        for v in value:
            _digest(h, v)
    else:
        h.update(f"v{value!r}|".encode())


def content_cached(ignore: tuple[str, ...] = ()) -> Callable[[_F], _F]:
    """Remember a function's results by the content of its arguments (``ignore``: arguments that do not change the
    result, e.g. names used only in error messages), a few at a time; each call gets its own copy. Planning and the
    replay of one run rebuild the same scene from the same points: the second asks the first's answer."""
    def wrap(fn: _F) -> _F:
        sig = inspect.signature(fn)
        cache: dict[str, Any] = {}

        @functools.wraps(fn)
        def cached(*args: Any, **kwargs: Any) -> Any:
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            key = content_key(*((name, value) for name, value in bound.arguments.items() if name not in ignore))
            if key not in cache:
                if len(cache) >= 8:
                    cache.clear()
                cache[key] = fn(*args, **kwargs)
            return copy.deepcopy(cache[key])

        cached.cache_clear = cache.clear  # type: ignore[attr-defined]
        return cached  # type: ignore[return-value]
    return wrap


def content_key(*values: Any) -> str:
    """A SHA-1 digest of ``values`` by content: arrays by dtype, shape and bytes; lists and tuples item by item;
    anything else (numbers, text, None) by its ``repr``."""
    h = hashlib.sha1()
    _digest(h, values)
    return h.hexdigest()


def cache_root() -> Path | None:
    """The folder of gflab's disk cache (:data:`CACHE_ENV`), or None when it is disabled."""
    import os

    env = os.environ.get(CACHE_ENV)
    if env is not None and env.strip().lower() in ("", "0", "off", "none", "false"):
        return None
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "gflab"
