"""From image grasps to ranked 6-DoF grasp candidates: lifting into the camera frame, refinement against the point
cloud, and the gripper's collision model.

- :mod:`gflab.lift.candidates` – :class:`Grasp2D` → :class:`GraspPose` (depth at the contacts, frames);
- :mod:`gflab.lift.refine` – closing lines refined against the object's points, rejections with reasons;
- :mod:`gflab.lift.gripper_model` – the gripper's boxes for collision checks against the cloud.
"""
