"""The ``gflab`` Typer application and its entry point; the commands live in the sibling modules.

Exit codes: 0 success; 1 a gflab error (bad input, no feasible grasp: one clear line on stderr); 2 a command-line
usage error (unknown option, bad choice: typer's message); 130 interrupted (Ctrl-C); 128 + N stopped by signal N
(143 for SIGTERM, 129 for SIGHUP). On Ctrl-C, SIGTERM and SIGHUP the command's ``finally`` blocks run, so no temporary
output is left behind.
"""

from __future__ import annotations

import signal
import sys
from typing import Any, NoReturn, Optional

import typer

from gflab.errors import GflabError

EXIT_ERROR = 1
EXIT_INTERRUPTED = 130
EPILOG = ("Exit codes: 0 success, 1 gflab error (bad input, no feasible grasp), 2 command-line usage error, "
          "130 interrupted, 143 terminated (SIGTERM).")

app = typer.Typer(
    name="gflab",
    help="gflab: a grasp lab — GraspFormer grasps from RGB-D, RM65-B planning, SAPIEN replay, Rerun recordings.",
    epilog=EPILOG,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks (models, planning, simulated grasping, ablations, data generation).",
                        epilog=EPILOG, no_args_is_help=True)
app.add_typer(bench_app, name="bench")


def version() -> str:
    """The installed gflab version (package metadata; ``gflab.__version__`` in a source tree without it)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("gflab")
    except PackageNotFoundError:
        from gflab import __version__

        return __version__


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"gflab {version()}")
        raise typer.Exit(0)


@app.callback()
def _root(_version: Optional[bool] = typer.Option(None, "--version", callback=_print_version, is_eager=True,
                                                  help="Print the gflab version and exit.")) -> None:
    """gflab: a grasp lab."""


class Terminated(KeyboardInterrupt):
    """Raised in the main thread on SIGTERM or SIGHUP, so ``finally`` blocks (temporary outputs) run as on Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _on_signal(signum: int, frame: Any) -> None:
    for s in (signal.SIGTERM, signal.SIGHUP):  # a second signal during the clean-up stops the process outright
        signal.signal(s, signal.SIG_DFL)
    raise Terminated(signum)


def install_signal_handlers() -> None:
    """SIGTERM and SIGHUP raise :class:`Terminated` (a ``KeyboardInterrupt``) in the main thread."""
    for s in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, _on_signal)


def _program_name() -> str:
    try:
        from typer._click.utils import _detect_program_name

        return _detect_program_name()
    except Exception:  # noqa: BLE001 - a private helper of typer's click; the name is only shown in usage lines
        return "gflab"


def main() -> None:
    """Console-script entry point: exit 1 with one clear line for a gflab error, 130 on Ctrl-C, 128 + N on signal N
    (SIGTERM, SIGHUP), 2 for usage errors (typer's message).

    The command is invoked through ``make_context``/``invoke`` rather than typer's ``main``, which would turn
    Ctrl-C into a silent exit 130 and an ``EOFError`` (a truncated file) into an "interrupt". The process ends
    through :func:`exit_process`.
    """
    from typer.exceptions import TyperException

    import gflab.cli  # noqa: F401  (registers the commands)
    from gflab.interrupts import keep_interrupts_in_imports

    install_signal_handlers()
    keep_interrupts_in_imports()  # a Ctrl-C during trimesh's import is not lost, whichever command imports it
    cmd = typer.main.get_command(app)
    try:
        with cmd.make_context(_program_name(), sys.argv[1:]) as ctx:
            code = cmd.invoke(ctx)
        code = code if isinstance(code, int) else 0
    except GflabError as e:
        typer.secho(f"gflab: error: {e}", fg=typer.colors.RED, err=True)
        code = EXIT_ERROR
    except typer.Exit as e:  # --help, --version, typer.Exit
        code = e.exit_code
    except Terminated as e:
        typer.secho(f"gflab: terminated ({signal.Signals(e.signum).name})", err=True)
        code = 128 + e.signum
    except (KeyboardInterrupt, typer.Abort):
        typer.secho("gflab: interrupted", err=True)
        code = EXIT_INTERRUPTED
    except EOFError as e:  # a file ended early and no check caught it: an error, not an interrupt
        typer.secho(f"gflab: error: a file ended unexpectedly (EOFError: {e})", fg=typer.colors.RED, err=True)
        code = EXIT_ERROR
    except TyperException as e:  # usage errors (typer's click): exit 2
        e.show()
        code = getattr(e, "exit_code", 2)
    exit_process(code)


def exit_process(code: int | None) -> NoReturn:
    """End the command's process with exit status ``code`` (None: 0).

    The standard streams are flushed and the ``atexit`` handlers run (what the libraries registered: Rerun's,
    multiprocessing's clean-up of child processes, temporary files); then the process ends without the
    interpreter's own teardown of every object and module it holds. After ``gflab grasp`` on a 640×480 capture
    (SAPIEN, Open3D, Pinocchio, TOPP-RA and Rerun loaded) that teardown took 0.6–0.9 s, and it does nothing a
    finished command needs: its outputs are complete and in place by then. While a thread that is not a daemon is
    still running, the interpreter's own exit is used, which waits for it.
    """
    import atexit
    import os
    import threading

    code = 0 if code is None else int(code)
    if any(t is not threading.main_thread() and t.is_alive() and not t.daemon for t in threading.enumerate()):
        sys.exit(code)
    _flush_streams()
    atexit._run_exitfuncs()
    _flush_streams()
    os._exit(code)


def _flush_streams() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (``gflab ... | head``) or a closed stream: nothing to keep
            pass
