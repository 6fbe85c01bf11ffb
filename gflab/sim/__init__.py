"""Headless SAPIEN replay of grasp plans (physics on the CPU; frames only where Vulkan exists).

- :mod:`gflab.sim.objects` – what stands on the table (:class:`SimObject`), from ``scene.json`` or point clusters;
- :mod:`gflab.sim.scene` – one fresh SAPIEN scene per trial (table, PD-driven robot, objects);
- :mod:`gflab.sim.replay` – ``replay_plan(plan, objects, config=...) -> ReplayResult``;
- :mod:`gflab.sim.judge` – the success criterion (:class:`ReplayConfig`, :func:`judge_grasp`, outcome names).

Importing ``gflab.sim`` does not import sapien; the scene is built inside :func:`replay_plan`.
"""

from gflab.sim.judge import REPLAY_OUTCOMES, GraspEvidence, ReplayConfig, judge_grasp
from gflab.sim.objects import SimObject, objects_from_clusters, objects_from_scene_json
from gflab.sim.replay import pick_target, plan_times, replay_plan
from gflab.sim.scene import SimRobot, build_scene, vulkan_available

__all__ = [
    "SimObject", "SimRobot", "objects_from_scene_json", "objects_from_clusters", "replay_plan", "pick_target",
    "plan_times", "build_scene", "vulkan_available", "ReplayConfig", "GraspEvidence", "judge_grasp",
    "REPLAY_OUTCOMES",
]
