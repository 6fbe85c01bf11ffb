"""The robot declaration: one place every stage reads (kinematics, planning, gripper check, simulator, labels)."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.errors import GflabError
from gflab.robot import rm65b
from gflab.robot.spec import robot_spec


def test_spec_matches_the_urdf_and_the_tables():
    spec = robot_spec()
    assert spec.name == "rm65b" and spec.dof == 6 and spec.arm_joints == rm65b.ARM_JOINTS
    np.testing.assert_array_equal(spec.v_max, rm65b.V_MAX)
    g = spec.gripper
    assert g.stroke_m == 0.066 and g.pad_size_m == rm65b.PAD_SIZE_M and g.finger_links == rm65b.FINGER_LINKS
    # the URDF's finger joint range is half the declared stroke (two fingers)
    from gflab.sim.scene import urdf_joint_limits

    lim = urdf_joint_limits(spec.urdf_path(visual=False))[g.joint]
    assert lim["upper"] * 2 == pytest.approx(g.stroke_m)
    assert lim["effort"] == pytest.approx(g.force_n)


def test_link_boxes_read_from_the_urdf_equal_the_description():
    ours, ref = robot_spec().link_boxes(), rm65b.link_boxes()
    for link, boxes in ref.items():
        assert len(ours[link]) == len(boxes)
        for (h1, T1), (h2, T2) in zip(ours[link], boxes):
            np.testing.assert_allclose(h1, h2, atol=1e-6)
            np.testing.assert_allclose(T1, T2, atol=1e-5)


def test_every_stage_uses_the_same_gripper_opening():
    from gflab.lift.gripper_model import GripperModel
    from gflab.lift.candidates import gripper_stroke, pad_length
    from gflab.data.synth.labels import LabelGripper
    from gflab.sim.scene import SimRobot

    g = robot_spec().gripper
    box = GripperModel.default()
    for w in (0.0, 0.02, 0.05, 0.07):
        assert box.opening(w) == g.opening(w) == min(w + g.open_margin_m, g.stroke_m)
    assert gripper_stroke() == box.stroke == LabelGripper.for_robot().max_open == SimRobot.default().stroke_m
    assert pad_length() == box.pad_size[2] == g.pad_length_m
    assert LabelGripper.for_robot().jaw == g.pad_size_m[1]
    assert LabelGripper.for_robot(max_open=0.085).max_open == 0.085


def test_planner_opens_as_declared_and_lifts_the_judges_height():
    from gflab.robot.planning import PlannerSettings, plan_grasp
    from gflab.bench.plan import top_down_grasp
    from gflab.sim.judge import ReplayConfig

    assert PlannerSettings().min_lift_m == ReplayConfig().min_lift_m
    grasp, scene = top_down_grasp(0.3, 0.0, 0.0, width=0.03)
    plan = plan_grasp(grasp, scene)
    assert plan.width_m == pytest.approx(robot_spec().gripper.opening(0.03))
    assert plan.lift_m >= ReplayConfig().min_lift_m


def test_unknown_robot_is_a_clear_error():
    with pytest.raises(GflabError, match="unknown robot 'ur5'"):
        robot_spec("ur5")
