"""Headless SAPIEN replay of grasp plans (physics on the CPU; frames only where Vulkan exists).

Importing ``gflab.sim`` does not import sapien; the scene is built inside :func:`replay_plan`.
"""

from gflab.sim.objects import SimObject, objects_from_clusters, objects_from_scene_json
from gflab.sim.replay import MIN_LIFT_M, pick_target, plan_times, replay_plan
from gflab.sim.scene import SimRobot, build_scene, vulkan_available

__all__ = [
    "SimObject", "SimRobot", "objects_from_scene_json", "objects_from_clusters", "replay_plan", "pick_target",
    "plan_times", "build_scene", "vulkan_available", "MIN_LIFT_M",
]
