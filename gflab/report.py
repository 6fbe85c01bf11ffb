"""What every benchmark shares: the machine it ran on, the console its tables go to, and its JSON file.

A benchmark's JSON document carries ``machine`` (:func:`machine_info`), ``date``, ``command`` and ``provenance``
(:func:`provenance`: gflab's version and git commit, the weights' SHA-256, the physics preset, the thread count, the
duration) so a figure can be traced to where, how and with what it was measured; :func:`write_report` writes it
atomically with its ``schema`` version (:data:`REPORT_SCHEMA`).
"""

from __future__ import annotations

import os
import platform
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from gflab.fileio import atomic_write_json

#: Version of the benchmark documents' layout (2: provenance, per-item results for `gflab bench compare`; 3: the
#: executed candidate of `bench captures` says object_width_m, its centre-of-mass share and perturbation share).
REPORT_SCHEMA = 3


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
    """Write a benchmark document as JSON to ``path`` (atomically: no half-written file), with its ``schema``."""
    return atomic_write_json(path, {"schema": REPORT_SCHEMA, **doc})


def git_commit(repo: Path | None = None) -> str | None:
    """The commit the gflab source runs from (with ``+dirty`` when the work tree differs), or None outside a git
    checkout."""
    import subprocess

    root = repo or Path(__file__).resolve().parents[1]  # gflab/report.py -> the checkout
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("+dirty" if dirty else "")


def file_sha256(path: str | Path | None) -> str | None:
    """SHA-256 of a file (e.g. the weights), or None when there is no such file (a baseline's name)."""
    import hashlib

    if path is None or not Path(path).is_file():
        return None
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def provenance(weights: str | Path | None = None, physics: str | None = None,
               started: float | None = None) -> dict[str, Any]:
    """What a figure was measured with: gflab's version and git commit, the weights' path and SHA-256, the physics
    preset, torch's and OpenMP's thread counts, and the duration since ``started`` (a ``time.perf_counter()``)."""
    import time

    from gflab import __version__

    threads = None
    if "torch" in sys.modules:
        threads = sys.modules["torch"].get_num_threads()
    return {"gflab": __version__, "commit": git_commit(), "weights": None if weights is None else str(weights),
            "weights_sha256": file_sha256(weights), "physics": physics, "torch_threads": threads,
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
            "duration_s": None if started is None else round(time.perf_counter() - started, 2)}
