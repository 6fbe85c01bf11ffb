"""User-facing errors. Raise these (with the file and the problem in the message) for anything a user can fix.

The command line exits with status 1 on any of them (2 is left to command-line usage errors, 130 to Ctrl-C, 143 and
129 to SIGTERM and SIGHUP). An output problem is raised before any compute (:mod:`gflab.fileio`).
"""

from __future__ import annotations

from typing import Any, Sequence


class GflabError(Exception):
    """A problem with the user's input or request; the CLI prints it in one line and exits non-zero."""


class CaptureError(GflabError):
    """A capture folder is missing a file or holds invalid data."""


class CheckpointError(GflabError):
    """A checkpoint file is missing, truncated, or does not match the requested model."""


class DatasetError(GflabError):
    """A dataset root is missing or malformed."""


class PlanningError(GflabError):
    """No feasible plan; ``reason`` says which check failed: 'reach', 'ik' or 'collision'."""

    def __init__(self, message: str, reason: str = "ik") -> None:
        super().__init__(message)
        self.reason = reason


class IKError(PlanningError):
    """Inverse kinematics did not converge; ``residual`` is the best pose error found."""

    def __init__(self, message: str, residual: float = float("nan")) -> None:
        super().__init__(message, reason="ik")
        self.residual = residual


class NoGraspError(GflabError):
    """No feasible grasp was found in the capture."""


class NoFeasiblePlanError(NoGraspError):
    """Every grasp candidate failed planning; ``attempts`` (a sequence of :class:`gflab.types.PlanAttempt`) says
    why each one did."""

    def __init__(self, message: str, attempts: Sequence[Any] = ()) -> None:
        super().__init__(message)
        self.attempts: tuple[Any, ...] = tuple(attempts)
