"""Ctrl-C, SIGTERM and SIGHUP kept through code that catches ``BaseException`` and drops them.

Some libraries catch ``BaseException`` while they import their optional dependencies (trimesh does), so a Ctrl-C
that falls into their import is dropped and the command runs on to its end (exit 0: ``gflab grasp`` did so in the
safe-outputs test). :func:`signals_kept` notes the signals that arrive in its body and raises them again when the
body is over; :func:`keep_interrupts_in_imports` (the command line installs it) runs the imports of
:data:`INTERRUPT_SWALLOWING_IMPORTS` that way wherever a command makes them. Only the standard library is imported
here.
"""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager
from typing import Callable, Iterator, Sequence


@contextmanager
def signals_kept() -> Iterator[None]:
    """Run the body with SIGINT, SIGTERM and SIGHUP noted as well as handled: if one arrived, its handler is called
    again when the body ends, so the interrupt is raised even when code in the body caught and dropped it (only in
    the main thread, and only for signals that have a Python handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[tuple[Callable[[int, object], object], int]] = []
    previous: dict[int, object] = {}
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        handler = signal.getsignal(sig)
        if callable(handler):
            def noted(signum: int, frame: object, handler: Callable[[int, object], object] = handler) -> object:
                got.append((handler, signum))
                return handler(signum, frame)

            previous[sig] = signal.signal(sig, noted)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if got:
        handler, signum = got[0]
        handler(signum, None)


#: libraries whose import catches ``BaseException`` (trimesh's optional imports), so that a Ctrl-C during it is lost
INTERRUPT_SWALLOWING_IMPORTS = ("trimesh",)


class _KeptSignalsLoader:
    """A module loader that runs another's ``exec_module`` under :func:`signals_kept`."""

    def __init__(self, loader: object) -> None:
        self._loader = loader

    def __getattr__(self, name: str) -> object:  # resources, source, file names: the wrapped loader's
        return getattr(self._loader, name)

    def create_module(self, spec: object) -> object:
        return self._loader.create_module(spec)  # type: ignore[attr-defined]

    def exec_module(self, module: object) -> None:
        with signals_kept():
            self._loader.exec_module(module)  # type: ignore[attr-defined]


class InterruptKeepingFinder:
    """An import finder (``sys.meta_path``) for :data:`INTERRUPT_SWALLOWING_IMPORTS`: it finds them as the other
    finders do and runs their import under :func:`signals_kept`, wherever a command imports them. The command line
    installs it (:func:`keep_interrupts_in_imports`)."""

    def __init__(self, names: Sequence[str] = INTERRUPT_SWALLOWING_IMPORTS) -> None:
        self.names = frozenset(names)

    def find_spec(self, fullname: str, path: object, target: object = None) -> object:
        if fullname not in self.names:
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                if spec.loader is not None and hasattr(spec.loader, "exec_module"):
                    spec.loader = _KeptSignalsLoader(spec.loader)
                return spec
        return None


def keep_interrupts_in_imports(names: Sequence[str] = INTERRUPT_SWALLOWING_IMPORTS) -> InterruptKeepingFinder:
    """Install an :class:`InterruptKeepingFinder` for ``names`` first in ``sys.meta_path`` (once per process)."""
    for finder in sys.meta_path:
        if isinstance(finder, InterruptKeepingFinder) and finder.names == frozenset(names):
            return finder
    finder = InterruptKeepingFinder(names)
    sys.meta_path.insert(0, finder)
    return finder
