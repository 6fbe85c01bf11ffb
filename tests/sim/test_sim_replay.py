"""Physics replays of grasp plans on the project's RM65-B URDF (headless SAPIEN, CPU only)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gflab.errors import GflabError
from gflab.geometry import make_T
from gflab.sim import ReplayConfig, SimObject, objects_from_clusters, replay_plan, vulkan_available
from gflab.materials import NOMINAL_DENSITY
from tests.sim.sim_plans import cube_vertices, rm65_topdown_plan

CUBE_AT = np.array([0.30, 0.0, 0.02])  # a 4 cm cube resting on the table, 30 cm in front of the base


def cube(name="cube", at=CUBE_AT, **kw) -> SimObject:
    return SimObject(name, make_T(p=at), vertices=cube_vertices(0.04), **kw)


@pytest.fixture(scope="module")
def good_plan():
    # tcp between the pads, 1 cm above the cube's centre: the pads (4 cm tall) clear the table by 1 cm
    return rm65_topdown_plan(CUBE_AT + [0.0, 0.0, 0.01], yaw=0.0, width=0.06)


@pytest.fixture(scope="module")
def good_result(good_plan):
    return replay_plan(good_plan, [cube()], seed=0)


def test_centred_grasp_lifts_the_cube(good_result, good_plan):
    r = good_result
    assert r.success, (r.reason, r.extra)
    assert r.reason == "ok" and r.object_id == "cube"
    assert r.lift_height_m >= 0.05
    assert r.lift_height_m == pytest.approx(good_plan.lift_m, abs=0.01)  # it rises with the tool
    # the jaw stops on the 4 cm cube, and is open (6 cm) before the close
    assert r.extra["gap_at_close_m"] == pytest.approx(0.04, abs=0.002)
    assert r.finger_gap[0] == pytest.approx(0.06, abs=1e-4)
    assert r.extra["touching_at_end"] == ["finger_left", "finger_right"]
    # a pinch: the cube's centre between the pads (x), on the closing line (y), below the tcp by the 1 cm offset
    x, y, z = r.extra["com_in_tcp_at_end_m"]
    assert abs(x) < 0.002 and abs(y) < 0.002 and z == pytest.approx(0.01, abs=0.004)
    assert r.extra["gap_at_end_m"] == pytest.approx(0.04, abs=0.002)
    assert r.extra["object_mass_kg"] == pytest.approx(NOMINAL_DENSITY * 0.04**3, rel=1e-3)  # the nominal density
    assert r.extra["tcp_err_at_grasp_m"] < 0.003  # PD + gravity compensation track the plan
    assert len(r.t) == len(r.object_height) == len(r.finger_gap)


def test_frames_match_pinocchio_kinematics(good_result):
    """The recorded link poses agree with Pinocchio FK of the recorded joint positions."""
    import pinocchio as pin

    from gflab.robot import rm65b as d

    f = good_result.frames
    M = len(f.t)
    assert f.link_T.shape == (M, len(f.link_names), 4, 4)
    assert f.object_T.shape == (M, 1, 4, 4) and f.q.shape == (M, len(f.joint_names))
    model = pin.buildModelFromUrdf(str(d.robot_urdf_path(visual=False)))
    data = model.createData()
    fid = model.getFrameId(d.TCP_LINK)
    for k in range(0, M, max(1, M // 7)):
        q = pin.neutral(model)
        for name, v in zip(f.joint_names, f.q[k]):
            jid = model.getJointId(name)
            q[model.joints[jid].idx_q] = v
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(f.tcp_T[k], data.oMf[fid].homogeneous, atol=2e-5)
    # the follower finger mimics the driven one (SAPIEN builds the URDF <mimic> as a fixed tendon)
    jn = f.joint_names
    gap_l, gap_r = f.q[:, jn.index(d.GRIPPER_JOINT)], f.q[:, jn.index(d.GRIPPER_MIMIC_JOINT)]
    assert np.max(np.abs(gap_l - gap_r)) < 1e-3
    # the object is carried by the tool: at the end it sits between the pads (tcp frame, x = closing)
    p_tcp = np.linalg.solve(f.tcp_T[-1], f.object_T[-1, 0][:, 3])[:3]
    assert abs(p_tcp[0]) < 0.005 and abs(p_tcp[1]) < 0.01


def test_offset_grasp_misses(good_plan):
    plan = rm65_topdown_plan(CUBE_AT + [0.10, 0.0, 0.01], yaw=0.0, width=0.06)
    r = replay_plan(plan, [cube()])
    assert not r.success and r.reason == "missed"
    assert r.extra["gap_at_close_m"] < 0.002  # closed fully on nothing
    assert abs(r.lift_height_m) < 1e-3


def test_replay_is_deterministic(good_plan, good_result):
    r2 = replay_plan(good_plan, [cube()], seed=0)
    assert r2.success == good_result.success and r2.reason == good_result.reason
    np.testing.assert_array_equal(r2.object_height, good_result.object_height)
    np.testing.assert_array_equal(r2.finger_gap, good_result.finger_gap)
    np.testing.assert_array_equal(r2.frames.link_T, good_result.frames.link_T)
    np.testing.assert_array_equal(r2.frames.object_T, good_result.frames.object_T)


def test_seeded_pose_noise_is_reproducible(good_plan):
    a = replay_plan(good_plan, [cube()], seed=3, config=ReplayConfig(pose_noise_m=0.005))
    b = replay_plan(good_plan, [cube()], seed=3, config=ReplayConfig(pose_noise_m=0.005))
    c = replay_plan(good_plan, [cube()], seed=4, config=ReplayConfig(pose_noise_m=0.005))
    np.testing.assert_array_equal(a.frames.object_T, b.frames.object_T)
    assert not np.array_equal(a.frames.object_T[0], c.frames.object_T[0])


def test_grip_force_obeys_coulomb_friction(good_plan):
    """0.2 kg at the nominal mu 0.5 with each finger pressing F/2: it holds still iff 2 * 0.5 * F/2 > 0.2 * 9.81
    (F > 3.9 N); carried home on the retreat it needs a margin for the accelerations."""
    weak = replay_plan(good_plan, [cube(mass=0.2)], config=ReplayConfig(grip_force_n=3.0))
    strong = replay_plan(good_plan, [cube(mass=0.2)], config=ReplayConfig(grip_force_n=10.0))
    assert not weak.success and weak.reason == "not lifted"
    assert weak.extra["touching_at_close"] == ["finger_left", "finger_right"]  # it was gripped, then slid
    assert strong.success


def test_target_is_the_object_nearest_the_grasp():
    other = cube("left_cube", at=CUBE_AT + [0.0, 0.12, 0.0])
    plan = rm65_topdown_plan(CUBE_AT + [0.0, 0.12, 0.01], yaw=0.0, width=0.06)
    r = replay_plan(plan, [cube(), other])
    assert r.object_id == "left_cube" and r.success
    assert r.frames.object_T.shape[1] == 2
    # the other cube stayed on the table
    z_still = r.frames.object_T[:, 0, 2, 3]
    assert np.ptp(z_still) < 1e-3


def test_cluster_object_is_grasped():
    """A real-capture-like object: the top-face points of a 4 x 3 x 5 cm box, extended to the table."""
    rng = np.random.default_rng(1)
    top = np.column_stack([rng.uniform(0.28, 0.32, 200), rng.uniform(-0.015, 0.015, 200),
                           0.05 + rng.normal(0, 0.0005, 200)])
    objs = objects_from_clusters([top])
    plan = rm65_topdown_plan(np.array([0.30, 0.0, 0.035]), yaw=0.0, width=0.06)
    r = replay_plan(plan, objs)
    assert r.success and r.object_id == "cluster_0"
    assert r.extra["gap_at_close_m"] == pytest.approx(0.04, abs=0.003)


@pytest.mark.skipif(not vulkan_available(), reason="no Vulkan device for SAPIEN cameras")
def test_render_frames_when_vulkan_exists(good_plan, good_result):
    r = replay_plan(good_plan, [cube()], render=True, image_every=25, image_size=(96, 72))
    imgs = r.frames.images
    assert len(imgs) >= 3 and len(imgs) == len(r.frames.image_t)
    assert all(im.shape == (72, 96, 3) and im.dtype == np.uint8 for im in imgs)
    assert np.std(imgs[0].astype(float)) > 5  # not a blank frame
    assert not np.array_equal(imgs[0], imgs[-1])  # the robot moved
    assert r.success == good_result.success


@pytest.mark.skipif(not vulkan_available(), reason="no Vulkan device for SAPIEN cameras")
def test_a_warmed_up_renderer_draws_the_same_frames(good_plan):
    """The renderer started beforehand (what gflab grasp does while its detector works) changes no pixel of a
    replay's frames, and leaves SAPIEN's camera shader setting as it was."""
    import sapien

    from gflab.sim.scene import warm_up_renderer

    before = replay_plan(good_plan, [cube()], render=True, image_every=25, image_size=(96, 72)).frames.images
    shader = sapien.render.get_camera_shader_dir()
    assert warm_up_renderer((96, 72))
    assert sapien.render.get_camera_shader_dir() == shader
    after = replay_plan(good_plan, [cube()], render=True, image_every=25, image_size=(96, 72)).frames.images
    assert len(before) == len(after) >= 3
    assert all(np.array_equal(a, b) for a, b in zip(before, after))


def test_bad_inputs_raise(good_plan):
    with pytest.raises(GflabError, match="at least one object"):
        replay_plan(good_plan, [])
    tr = good_plan.trajectory
    bad = replace(good_plan, trajectory=replace(tr, q=tr.q[:, :5]))
    with pytest.raises(GflabError, match=r"q \(N, 6\)"):
        replay_plan(bad, [cube()])


def test_dropped_during_hold_is_slipped(good_plan):
    """The gripper opens as the lift ends: the cube was raised, then falls during the hold."""
    tr = good_plan.trajectory
    g = tr.gripper.copy()
    g[-3:] = 0.06
    r = replay_plan(replace(good_plan, trajectory=replace(tr, gripper=g)), [cube()])
    assert not r.success and r.reason == "slipped"
    assert r.extra["max_lift_m"] >= 0.05 and r.lift_height_m < 0.01


def test_a_jaw_that_never_closes_misses(good_plan):
    """The gripper stays open at 6 cm through the whole plan: the cube stays on the table."""
    tr = good_plan.trajectory
    r = replay_plan(replace(good_plan, trajectory=replace(tr, gripper=np.full_like(tr.gripper, 0.06))), [cube()])
    assert not r.success and r.reason == "missed"
    assert r.extra["gap_at_close_m"] == pytest.approx(0.06, abs=1e-3) and r.lift_height_m < 0.01


def test_closing_on_another_object_is_wrong_object():
    target = cube("target", is_target=True)
    other = cube("other", at=CUBE_AT + [0.0, 0.12, 0.0])
    plan = rm65_topdown_plan(CUBE_AT + [0.0, 0.12, 0.01], yaw=0.0, width=0.06)
    r = replay_plan(plan, [target, other])
    assert r.object_id == "target" and not r.success and r.reason == "wrong object"
    assert r.extra["gripped_other_at_close"] == ["other"]


def test_static_walls_are_never_the_target_and_never_perturbed() -> None:
    """A wall (``meta["static"]``) right at the grasp point is not the target, the cube beside it is; perturbed
    trials move the cube and leave the wall where it was seen; a scene of walls only has no target."""
    from gflab.sim.replay import _trial_objects, pick_target

    wall = SimObject("wall_0", make_T(p=(0.30, 0.0, 0.0)), cube_vertices(0.02), meta={"static": True})
    cube = SimObject("cube", make_T(p=(0.33, 0.0, 0.0)), cube_vertices(0.03))
    T_grasp = make_T(p=(0.30, 0.0, 0.02))
    assert pick_target([wall, cube], T_grasp) == 1
    moved = _trial_objects([wall, cube], replace(ReplayConfig(), pose_noise_m=0.005), seed=3)
    assert np.array_equal(moved[0].T_base_object, wall.T_base_object)
    assert not np.array_equal(moved[1].T_base_object, cube.T_base_object)
    with pytest.raises(GflabError, match="static"):
        pick_target([wall], T_grasp)


def test_a_static_wall_stays_put_beside_a_lifted_cube(good_plan):
    """A wall piece (``meta["static"]``, 100 kg recorded) 6 cm beside the cube: the cube is lifted as without it and
    the wall's recorded pose never changes."""
    wall = SimObject("wall_0", make_T(p=CUBE_AT + [0.0, 0.06, 0.0]), cube_vertices(0.04), mass=100.0,
                     meta={"static": True})
    r = replay_plan(good_plan, [cube(), wall])
    assert r.success and r.object_id == "cube"
    names = list(r.frames.object_names)
    w = r.frames.object_T[:, names.index("wall_0")]
    assert np.array_equal(w, np.broadcast_to(w[0], w.shape))
