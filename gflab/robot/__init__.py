"""The RealMan RM65-B with an EG2-4C2-like parallel-jaw gripper: description, kinematics, planning.

Modules (heavy libraries – Pinocchio, coal, TOPP-RA – are imported inside functions):

* :mod:`~gflab.robot.rm65b` – gflab's own URDF (``robot_urdf_path(visual=True)``), joint and link
  names, limits (``V_MAX``, ``A_MAX``), ``Q_HOME``, gripper stroke and tcp offset;
* :mod:`~gflab.robot.kinematics` – Pinocchio FK and Jacobians (``get_robot()``, ``fk``, ``jacobian``);
* :mod:`~gflab.robot.ik` – damped-least-squares IK with seeds, limits and the gripper's 180° twin;
* :mod:`~gflab.robot.collision` – ``PlanningScene`` (table plane + object hulls) and ``CollisionChecker``;
* :mod:`~gflab.robot.timing` – TOPP-RA (``ParametrizeConstAccel``) timing and 100 Hz sampling;
* :mod:`~gflab.robot.planning` – ``plan_grasp(grasp, scene, q_start) -> GraspPlan``;
* :mod:`~gflab.robot.mounting` – ``virtual_mounting(...) -> T_base_camera`` for uncalibrated captures;
"""
