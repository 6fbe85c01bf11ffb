"""Safe file output: a reader sees either the old file or folder (or none) or the complete new one, never half of it.

Every file gflab writes for a user goes through here: the data is written to a temporary file in the same folder
(same filesystem, so the final :func:`os.replace` is atomic) and renamed over the destination; on any error the
temporary file is removed and the destination is left as it was.

A folder of outputs (a run folder, an export, a capture) is written by :func:`atomic_dir`: into a temporary sibling
folder ``.<name>.tmp-*`` that is put in place as a whole — renamed when ``out_dir`` does not exist, or swapped with
the existing folder by Linux's ``renameat2(RENAME_EXCHANGE)`` (atomic; a plain rename cannot replace a non-empty
folder) and the old content removed after the swap. A non-empty existing folder is replaced only with
``overwrite=True``; a capture folder (it holds ``camera.json``) is never replaced by anything but a capture.

Writers of one folder exclude each other with an ``flock`` on ``.<name>.lock`` beside it (:func:`lock_dir`; the OS
releases it when the process dies, and the lock file is removed when the writer is done). A command takes it before
its compute (:func:`claim_output_dir`), so a second run into the same folder fails at once with "another gflab run
is writing this folder". While holding the lock, temporary siblings left by a killed writer are removed.

:func:`check_output_dir` / :func:`check_output_file` check an output path before any compute: a path that is a file
(or a folder), lies under a file, is a dangling link, or cannot be written.

Test hook: the environment variable ``GFLAB_TEST_WRITE_DELAY`` (seconds, a float) makes :func:`atomic_path` and
:func:`atomic_dir` sleep before each file is put in place and before a folder is swapped in, so tests can kill a
writer in the middle of its write phase. It is read only here and has no other effect.

Only the standard library is imported here.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from gflab.errors import GflabError

#: A file whose presence marks a capture folder (:mod:`gflab.capture`); such a folder is never written over.
CAPTURE_MARKER = "camera.json"
#: Environment variable of the write-phase delay used by the fault-injection tests (seconds).
WRITE_DELAY_ENV = "GFLAB_TEST_WRITE_DELAY"

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _test_delay() -> None:
    """Sleep ``$GFLAB_TEST_WRITE_DELAY`` seconds (tests only; unset: no delay)."""
    v = os.environ.get(WRITE_DELAY_ENV)
    if v:
        try:
            time.sleep(max(0.0, float(v)))
        except ValueError:
            pass


# --------------------------------------------------------------------------------------------------------------
# single files
# --------------------------------------------------------------------------------------------------------------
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
        _test_delay()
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


# --------------------------------------------------------------------------------------------------------------
# checks before compute
# --------------------------------------------------------------------------------------------------------------
def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (a dangling link counts as existing)."""
    p = path
    while not (p.exists() or p.is_symlink()):
        if p.parent == p:
            break
        p = p.parent
    return p


def _check_parent(path: Path, shown: str) -> None:
    """The folder ``path`` will be created in must be a folder (or creatable) and writable."""
    anc = _nearest_existing(path.parent if path.parent != path else path)
    if anc.is_symlink() and not anc.exists():
        raise GflabError(f"{shown}: {anc} is a dangling symbolic link")
    if not anc.is_dir():
        raise GflabError(f"{shown}: {anc} is a file, not a folder")
    if not _writable(anc):
        raise GflabError(f"{shown}: cannot write in {anc} (read-only or permission denied)")


def _writable(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` now (a real probe: also catches read-only file systems and
    immutable folders, which ``os.access`` misses for root)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, probe = tempfile.mkstemp(prefix=".gflab-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def is_capture_dir(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a capture folder (it holds ``camera.json``)."""
    return (Path(path) / CAPTURE_MARKER).exists()


def check_output_dir(path: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """Check, before any compute, that ``path`` can become an output folder written from scratch; returns it.

    Refused (:class:`GflabError` naming the path and the problem): a dangling symbolic link, a file, a path under a
    file, a folder that cannot be created or written, a capture folder (holds ``camera.json``), a non-empty folder
    unless ``overwrite``. A link to a folder stands for that folder.
    """
    path = Path(path)
    shown = str(path)
    if path.is_symlink() and not path.exists():
        raise GflabError(f"{shown}: is a dangling symbolic link (to {os.readlink(path)})")
    if path.exists():
        if not path.is_dir():
            raise GflabError(f"{shown}: is a file, not a folder; give a folder for the output")
        real = path.resolve()
        if is_capture_dir(real):
            raise GflabError(f"{shown}: is a capture folder (holds {CAPTURE_MARKER}); gflab never writes its "
                             "outputs into one — give another --out")
        if any(real.iterdir()) and not overwrite:
            raise GflabError(f"{shown}: folder exists and is not empty; pass --overwrite to replace it")
        _check_parent(real, shown)
        if not _writable(real):
            raise GflabError(f"{shown}: cannot write in {real} (read-only or permission denied)")
        return path
    _check_parent(path, shown)
    return path


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """Check, before any compute, that a file can be written at ``path``; returns it.

    Refused (:class:`GflabError` naming the path): a folder, a dangling symbolic link, a path under a file, or a
    folder that cannot be written.
    """
    path = Path(path)
    shown = str(path)
    if path.is_symlink() and not path.exists():
        raise GflabError(f"{shown}: is a dangling symbolic link (to {os.readlink(path)})")
    if path.is_dir():
        raise GflabError(f"{shown}: is a folder; give a file name for the output")
    _check_parent(path.resolve() if path.exists() else path, shown)
    return path


# --------------------------------------------------------------------------------------------------------------
# the writer's lock
# --------------------------------------------------------------------------------------------------------------
_HELD: dict[Path, int] = {}  # lock file -> how many nested holders in this process


def lock_file_for(out_dir: str | os.PathLike[str]) -> Path:
    """The lock file of an output folder: ``.<name>.lock`` beside it."""
    out = Path(os.path.abspath(out_dir))
    return out.parent / f".{out.name}.lock"


@contextmanager
def lock_dir(out_dir: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the writer's lock of ``out_dir`` for the block (re-entrant within a process); yields the lock file.

    Missing parent folders are created (and removed again at the end when they are still empty). While the lock is
    held, temporary siblings ``.<name>.tmp-*`` left by a killed writer are removed.

    Raises:
        GflabError: another process holds the lock ("another gflab run is writing this folder").
    """
    lock = lock_file_for(out_dir)
    if lock in _HELD:
        _HELD[lock] += 1
        try:
            yield lock
        finally:
            _HELD[lock] -= 1
        return
    created: list[Path] = []
    p = lock.parent
    while not p.exists():
        created.append(p)
        p = p.parent
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise GflabError(f"{out_dir}: cannot create the folder {lock.parent} ({e.strerror})") from None
    fd = _acquire(lock, out_dir)
    _HELD[lock] = 1
    try:
        _remove_stale_temporaries(Path(os.path.abspath(out_dir)))
        yield lock
    finally:
        del _HELD[lock]
        try:
            os.unlink(lock)  # while still holding it: a waiter that opened the old file sees it replaced and retries
        except OSError:
            pass
        os.close(fd)
        for d in created:  # innermost first
            try:
                d.rmdir()
            except OSError:
                break


def _acquire(lock: Path, out_dir: str | os.PathLike[str]) -> int:
    """Open and ``flock`` ``lock`` (non-blocking); the file must still be the one at ``lock`` once locked."""
    for _ in range(100):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as e:
            raise GflabError(f"{out_dir}: cannot create the lock file {lock} ({e.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise GflabError(f"{out_dir}: another gflab run is writing this folder (lock {lock})") from None
            raise GflabError(f"{out_dir}: cannot lock {lock} ({e.strerror})") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)  # the previous holder removed the file between our open and our lock: try again
    raise GflabError(f"{out_dir}: cannot lock {lock} (it keeps changing)")


def _remove_stale_temporaries(out: Path) -> None:
    """Remove ``.<name>.tmp-*`` siblings of ``out`` (only called while holding its lock: they are a dead writer's)."""
    prefix = f".{out.name}.tmp-"
    try:
        stale = [p for p in out.parent.iterdir() if p.name.startswith(prefix)]  # no glob: names may hold [ or *
    except OSError:
        return
    for t in stale:
        if t.is_dir() and not t.is_symlink():
            shutil.rmtree(t, ignore_errors=True)


@contextmanager
def claim_output_dir(out_dir: str | os.PathLike[str], overwrite: bool = False) -> Iterator[Path]:
    """:func:`check_output_dir` then :func:`lock_dir` for the block: what a command does before its compute."""
    check_output_dir(out_dir, overwrite)
    with lock_dir(out_dir):
        yield Path(out_dir)


# --------------------------------------------------------------------------------------------------------------
# folders
# --------------------------------------------------------------------------------------------------------------
def _exchange(a: Path, b: Path) -> None:
    """Swap two existing paths atomically: ``renameat2(RENAME_EXCHANGE)`` (Linux ≥ 3.15, glibc ≥ 2.28); without it,
    rename ``b`` aside, ``a`` to ``b`` and the old ``b`` to ``a`` (a short window where ``b`` is missing)."""
    fn = getattr(_libc(), "renameat2", None) if _libc() is not None else None
    if fn is not None:
        fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
        fn.restype = ctypes.c_int
        if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
            raise OSError(err, os.strerror(err), str(b))
    aside = Path(tempfile.mkdtemp(prefix=f".{b.name}.tmp-", dir=b.parent))
    os.rmdir(aside)
    os.rename(b, aside)
    try:
        os.rename(a, b)
    except BaseException:
        os.rename(aside, b)
        raise
    os.rename(aside, a)


_LIBC: list[Any] = []


def _libc() -> Any:
    if not _LIBC:
        try:
            _LIBC.append(ctypes.CDLL(None, use_errno=True))
        except OSError:
            _LIBC.append(None)
    return _LIBC[0]


@contextmanager
def atomic_dir(out_dir: str | os.PathLike[str], overwrite: bool = False) -> Iterator[Path]:
    """Yield an empty temporary folder next to ``out_dir``; after the block it is put in place as a whole.

    ``out_dir`` missing: the temporary folder is renamed to it. ``out_dir`` an empty folder, or a non-empty one with
    ``overwrite``: the two are swapped atomically and the old content removed after the swap. A reader (or a crash
    at any moment) sees the old folder or the complete new one. On an error in the block nothing reaches ``out_dir``
    and the temporary folder is removed. The writer's lock (:func:`lock_dir`) is held throughout (taken here unless
    the caller holds it already).

    Raises:
        GflabError: ``out_dir`` fails :func:`check_output_dir` (a non-empty folder without ``overwrite``: "OUT: folder
            exists and is not empty; pass --overwrite to replace it"), is a capture folder and the new content is not
            a capture, or another process is writing it.
    """
    out_dir = Path(out_dir)
    _check_dir_target(out_dir, overwrite, replacing_with_capture=None)
    with lock_dir(out_dir):
        target = out_dir.resolve() if out_dir.is_symlink() else out_dir
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
        try:
            _umask_mode(tmp)
            yield tmp
            _test_delay()
            _check_dir_target(out_dir, overwrite, replacing_with_capture=(tmp / CAPTURE_MARKER).exists())
            if not target.exists():
                os.rename(tmp, target)
            else:
                _exchange(tmp, target)  # tmp now holds the old content
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _check_dir_target(out_dir: Path, overwrite: bool, replacing_with_capture: bool | None) -> None:
    """:func:`check_output_dir`, except that a capture folder may be replaced by a capture (``replacing_with_capture``
    True; None before the content is known: allowed then, checked again before the swap)."""
    if replacing_with_capture is not False and out_dir.exists() and is_capture_dir(out_dir.resolve()):
        if any(out_dir.iterdir()) and not overwrite:
            raise GflabError(f"{out_dir}: folder exists and is not empty; pass --overwrite to replace it")
        return
    check_output_dir(out_dir, overwrite)


def _umask_mode(folder: Path) -> None:
    """Give a ``mkdtemp`` folder (0700) the mode an ordinary ``mkdir`` would (0777 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(folder, 0o777 & ~mask)


@contextmanager
def kept_dir(path: str | os.PathLike[str], overwrite: bool = False) -> Iterator[Path]:
    """A folder a long command fills as it goes (a benchmark's ``--keep``): checked before any compute
    (:func:`check_output_dir`: a non-empty one only with ``overwrite``, never a capture folder), locked for the block
    (:func:`lock_dir`), created, and with ``overwrite`` emptied first (its old content is removed, not merged)."""
    path = Path(path)
    check_output_dir(path, overwrite)
    with lock_dir(path):
        if path.is_dir() and overwrite:
            for child in list(path.iterdir()):
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        path.mkdir(parents=True, exist_ok=True)
        yield path
