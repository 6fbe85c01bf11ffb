"""Atomic file output: a reader sees either the old file (or none) or the complete new one, never half of it.

Every file gflab writes for a user goes through here: the data is written to a temporary file in the same folder
(same filesystem, so the final :func:`os.replace` is atomic) and renamed over the destination; on any error the
temporary file is removed and the destination is left as it was. :func:`atomic_dir` does the same for a folder of
outputs.

Only the standard library is imported here.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; after the block it is renamed to ``path``.

    For writers that need a file name rather than bytes (``np.savez``, ``cv2.imwrite``, Rerun's ``save``). The
    temporary name keeps the final suffix (``.tmp-<pid>-<name>``) so suffix-sniffing writers still work. Parent
    folders are created.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    try:
        yield tmp
        if not tmp.exists():
            raise OSError(f"{path}: the writer produced no file")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], doc: Any, indent: int | None = 2) -> Path:
    """Write ``doc`` as JSON to ``path`` atomically (the document is serialised before anything is written)."""
    return atomic_write_text(path, json.dumps(doc, indent=indent) + "\n")


@contextmanager
def atomic_dir(out_dir: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield an empty temporary folder next to ``out_dir``; after the block its files are moved into ``out_dir``.

    ``out_dir`` is created if needed; files already there that the block did not write are kept (a re-run writes
    over its own outputs). On an error nothing reaches ``out_dir`` and the temporary folder is removed.
    """
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        yield tmp
        out_dir.mkdir(parents=True, exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, out_dir / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
