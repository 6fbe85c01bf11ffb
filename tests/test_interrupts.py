"""Interrupts kept through imports that drop them (gflab.interrupts)."""

from __future__ import annotations

import sys

import pytest


def test_the_command_lines_import_guard_raises_a_swallowed_ctrl_c(tmp_path, monkeypatch, default_ctrl_c):
    """The finder the command line installs (keep_interrupts_in_imports) keeps a Ctrl-C through the import of a
    library that drops it, wherever the library is imported from; other modules import as before."""
    import signal

    from gflab.interrupts import InterruptKeepingFinder, keep_interrupts_in_imports

    (tmp_path / "drops_interrupts.py").write_text(
        "import os, pathlib, signal, time\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    time.sleep(0.5)\n"
        "except BaseException:\n"
        "    (pathlib.Path(__file__).parent / 'dropped').write_text('yes')\n")
    (tmp_path / "plain_module.py").write_text("VALUE = 3\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = list(sys.meta_path)
    try:
        finder = keep_interrupts_in_imports(("drops_interrupts",))
        assert keep_interrupts_in_imports(("drops_interrupts",)) is finder  # installed once
        assert isinstance(sys.meta_path[0], InterruptKeepingFinder)
        with pytest.raises(KeyboardInterrupt):
            import drops_interrupts  # noqa: F401
        assert (tmp_path / "dropped").read_text() == "yes"  # the library did drop it; the import is interrupted
        assert "drops_interrupts" not in sys.modules
        import plain_module

        assert plain_module.VALUE == 3 and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        sys.meta_path[:] = before
        for name in ("drops_interrupts", "plain_module"):
            sys.modules.pop(name, None)
