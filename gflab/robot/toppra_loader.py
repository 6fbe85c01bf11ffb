"""TOPP-RA imported without matplotlib.

``toppra.parametrizer`` and ``toppra.algorithm`` import ``matplotlib.pyplot`` at their top, for plotting helpers
(``plot_parametrization``, ``inspect``) that gflab never calls; on two cores matplotlib takes 0.3–0.5 s of the
0.4–0.6 s that importing TOPP-RA costs ``gflab grasp``. Importing this module imports ``toppra`` (and
``toppra.algorithm``, ``toppra.constraint``) while ``matplotlib`` and ``matplotlib.pyplot`` are stand-ins
(:class:`OnFirstUse`): TOPP-RA keeps the stand-in as its ``plt``, which imports the real ``matplotlib.pyplot`` the
first time one of its attributes is used. The stand-ins leave ``sys.modules`` as soon as TOPP-RA is imported, so any
other ``import matplotlib`` gets the real one. When matplotlib or TOPP-RA is already imported nothing is stood in.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

STOOD_IN = ("matplotlib", "matplotlib.pyplot")


class OnFirstUse(types.ModuleType):
    """A stand-in for the module of the same name: the first attribute asked of it imports the real module (once
    the stand-in has left ``sys.modules``) and is read from there."""

    def __getattr__(self, attr: str) -> Any:
        if sys.modules.get(self.__name__) is self:
            raise AttributeError(f"{self.__name__} is being stood in while TOPP-RA imports; {attr!r} is not there yet")
        return getattr(importlib.import_module(self.__name__), attr)


def _import_toppra() -> types.ModuleType:
    if "toppra" in sys.modules or any(name in sys.modules for name in STOOD_IN):
        import toppra
        import toppra.algorithm  # noqa: F401
        import toppra.constraint  # noqa: F401

        return toppra
    stand_ins = {name: OnFirstUse(name) for name in STOOD_IN}
    stand_ins["matplotlib"].pyplot = stand_ins["matplotlib.pyplot"]  # `import matplotlib.pyplot as plt` reads it
    sys.modules.update(stand_ins)
    try:
        import toppra
        import toppra.algorithm  # noqa: F401
        import toppra.constraint  # noqa: F401
    finally:
        for name, module in stand_ins.items():
            if sys.modules.get(name) is module:
                del sys.modules[name]
    return toppra


#: the ``toppra`` package, imported as the module docstring says
toppra = _import_toppra()
