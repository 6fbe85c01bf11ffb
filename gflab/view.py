"""Review runs in a browser: ``gflab view RUN_DIR|RECORDING.rrd ...`` hosts Rerun's web viewer and the recordings.

The ``rerun`` binary of the ``rerun-sdk`` wheel serves the viewer's own assets (nothing is fetched from the internet
to show a recording) over HTTP on ``--port`` and the recordings over gRPC on ``--grpc-port``; several recordings open
side by side in one viewer. On a remote machine, forward both ports (the printed ``ssh -L`` line) and open the
printed URL on the laptop.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from gflab.errors import GflabError

RRD_MAGIC = b"RRF2"
"""First bytes of a Rerun recording file."""


def recordings(paths: list[Path]) -> list[Path]:
    """The ``.rrd`` files to show: a run folder's ``run.rrd``, or the file itself; clear errors otherwise."""
    if not paths:
        raise GflabError("gflab view: give a run folder or a recording (.rrd)")
    out = []
    for p in paths:
        p = Path(p)
        f = p / "run.rrd" if p.is_dir() else p
        if not f.is_file():
            raise GflabError(f"{f}: no recording there" + (" (is it a folder written by `gflab grasp`?)"
                                                           if p.is_dir() else ""))
        with open(f, "rb") as fh:
            head = fh.read(len(RRD_MAGIC))
        if head != RRD_MAGIC:
            raise GflabError(f"{f}: not a Rerun recording (corrupt or another format)")
        out.append(f.resolve())
    return out


LOOPBACK = ("127.0.0.1", "localhost", "::1")
"""Addresses only this machine can reach; any other ``--bind`` exposes the recordings to the network."""


def port_free(bind: str, port: int) -> bool:
    """Whether ``bind:port`` can be listened on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def check_bind(bind: str) -> None:
    """Raise :class:`GflabError` when ``bind`` is not an IPv4 address (or host name) of this machine."""
    try:
        addr = socket.gethostbyname(bind)
    except (socket.gaierror, UnicodeError, ValueError) as e:
        raise GflabError(f"--bind {bind}: not an address or host name this machine can resolve ({e})") from None
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((addr, 0))
        except OSError as e:
            raise GflabError(f"--bind {bind}: not an address of this machine ({e.strerror}); use 127.0.0.1 (this "
                             "machine only) or 0.0.0.0 (every interface)") from None


def check_port(bind: str, port: int, what: str) -> None:
    """Raise :class:`GflabError` when ``port`` cannot be listened on at ``bind`` (in use, or not allowed)."""
    import errno

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((socket.gethostbyname(bind), port))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise GflabError(f"{what} {port}: the port is in use on {bind} (choose another with {what})") from None
            raise GflabError(f"{what} {port}: cannot listen on {bind}:{port} ({e.strerror})") from None


def exposure_warning(bind: str) -> str | None:
    """The warning for a ``--bind`` other than the loopback address (None for 127.0.0.1 / localhost)."""
    if bind in LOOPBACK:
        return None
    where = "every network interface" if bind in ("0.0.0.0", "") else bind
    return (f"gflab view: warning: --bind {bind} serves on {where}: anyone who can reach this machine on the network "
            "can read the recordings (no password); bind 127.0.0.1 and use the ssh -L line below for remote review")


def viewer_url(host: str, port: int, grpc_port: int) -> str:
    """The URL that opens the web viewer connected to the served recordings."""
    return f"http://{host}:{port}/?url={quote(f'rerun+http://{host}:{grpc_port}/proxy', safe='')}"


def serve_command(files: list[Path], port: int, grpc_port: int, bind: str) -> list[str]:
    """The ``rerun`` command line that hosts the web viewer and ``files``."""
    exe = Path(sys.executable).parent / "rerun"
    rerun = str(exe) if exe.is_file() else shutil.which("rerun")
    if rerun is None:
        raise GflabError("the `rerun` viewer binary (from the rerun-sdk wheel) is not installed")
    return [rerun, "--serve-web", "--web-viewer-port", str(port), "--port", str(grpc_port), "--bind", bind,
            *[str(f) for f in files]]


def view(paths: list[Path], port: int = 9090, grpc_port: int = 9876, bind: str = "127.0.0.1",
         wait: bool = True) -> subprocess.Popen:
    """Host the viewer for ``paths`` (run folders or ``.rrd`` files); with ``wait``, until Ctrl-C.

    Returns the running server process (for ``wait=False``: the caller stops it).

    A ``bind`` other than the loopback address prints a warning first (:func:`exposure_warning`): the viewer and the
    recordings are then readable by anyone on the network.

    Raises:
        GflabError: a missing or corrupt recording, a port out of range or in use, a ``bind`` that is not an address
            of this machine, or a server that does not start.
    """
    files = recordings(paths)
    for what, p in (("--port", port), ("--grpc-port", grpc_port)):
        if not 1 <= int(p) <= 65535:
            raise GflabError(f"{what} {p}: a port is a number from 1 to 65535")
    check_bind(bind)
    warning = exposure_warning(bind)
    if warning:
        print(warning, file=sys.stderr)
    for what, p in (("--port", port), ("--grpc-port", grpc_port)):
        check_port(bind, p, what)
    cmd = serve_command(files, port, grpc_port, bind)
    # its own process group: the `rerun` entry point runs the viewer binary as a child, and both must stop together
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    t0 = time.monotonic()
    while port_free(bind, port) and time.monotonic() - t0 < 20:
        if proc.poll() is not None:
            raise GflabError(f"the viewer server stopped at once: {(proc.stderr.read() or '').strip()[-500:]}")
        time.sleep(0.2)
    host = "localhost" if bind in ("127.0.0.1", "0.0.0.0") else bind
    print(f"gflab view: {len(files)} recording(s): " + ", ".join(str(f) for f in files))
    print(f"open {viewer_url(host, port, grpc_port)}")
    print(f"from a laptop: ssh -L {port}:localhost:{port} -L {grpc_port}:localhost:{grpc_port} <user>@<this machine>"
          f", then open the URL above there")
    print("stop with Ctrl-C")
    if not wait:
        return proc
    import signal

    def _terminated(signum, frame):  # a `kill` stops the server too, like Ctrl-C
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        proc.wait()
    finally:
        stop(proc)
        signal.signal(signal.SIGTERM, previous)
    if proc.returncode not in (0, -15, None):
        raise GflabError(f"the viewer server exited with status {proc.returncode}")
    return proc


def stop(proc: subprocess.Popen) -> None:
    """Stop a server started by :func:`view` (its whole process group)."""
    import os
    import signal

    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=10)
            break
        except subprocess.TimeoutExpired:
            continue
