"""The ``gflab`` command line. A thin front: every command imports its implementation lazily, so
``gflab --help`` never imports torch, open3d, sapien or pinocchio.

Commands by field: :mod:`gflab.cli.run` (grasp, detect, replay, view), :mod:`gflab.cli.learn` (synth, train, eval,
models), :mod:`gflab.cli.bench` (the benchmarks), :mod:`gflab.cli.arm` (capture, export) and
:mod:`gflab.cli.calibrate` (hand-eye calibration); shared option types in :mod:`gflab.cli.options`.
"""

from gflab.cli.app import EPILOG, EXIT_ERROR, EXIT_INTERRUPTED, app, bench_app, main
from gflab.cli import run, learn, bench, arm, calibrate  # noqa: E402,F401  (each registers its commands)

__all__ = ["EPILOG", "EXIT_ERROR", "EXIT_INTERRUPTED", "app", "bench_app", "main"]
