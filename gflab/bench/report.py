"""What every benchmark shares: the machine it ran on, the console its tables go to, and its JSON file.

A benchmark's JSON document carries ``machine`` (:func:`machine_info`), ``date`` and ``command`` so a figure can be
traced to where and how it was measured; :func:`write_report` writes it atomically.
"""

from __future__ import annotations

import os
import platform
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from gflab.fileio import atomic_write_json


def machine_info() -> dict[str, Any]:
    """Platform, CPU model, core count, Python, and torch's version and thread count when torch is installed."""
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info: dict[str, Any] = {"platform": platform.platform(), "cpu": cpu, "cpu_count": os.cpu_count(),
                            "python": platform.python_version()}
    if "torch" in sys.modules or _torch_importable():
        import torch

        info.update(torch=torch.__version__, threads=torch.get_num_threads())
    return info


def _torch_importable() -> bool:
    import importlib.util

    return importlib.util.find_spec("torch") is not None


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second (the ``date`` of a report)."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def report_console():
    """A rich Console for result tables: the terminal's width, or 160 columns when piped to a file."""
    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=160)


def write_report(doc: dict[str, Any], path: str | Path) -> Path:
    """Write a benchmark document as JSON to ``path`` (atomically: no half-written file)."""
    return atomic_write_json(path, doc)
