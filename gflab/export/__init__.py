"""Exports of a run's trajectory for a real arm: ROS 2 bag + goal (:mod:`gflab.export.ros2`, the ``ros`` extra),
RealMan SDK plan + script (:mod:`gflab.export.realman`) and CSV (:mod:`gflab.export.csv`).

All start from :func:`gflab.export.trajectory.load_export_plan`: only a run whose robot base came from the capture,
slowed down uniformly by a speed scale and checked against the limits before anything is written.
"""

from gflab.export.trajectory import (DEFAULT_SPEED_SCALE, ExportError, ExportPlan,  # noqa: F401
                                     load_export_plan)

#: The formats ``gflab export --format`` writes and their default output, relative to the run folder.
DEFAULT_OUT: dict[str, str] = {"ros2": "export/ros2", "realman": "export/realman", "csv": "export/trajectory.csv"}

__all__ = ["DEFAULT_OUT", "DEFAULT_SPEED_SCALE", "ExportError", "ExportPlan", "load_export_plan"]
