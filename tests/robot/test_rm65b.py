"""The shipped URDFs: generated from description.py, loadable, matching the reference kinematics."""

import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gflab.robot import rm65b as desc

REF = ("robots", "realman", "RM65", "urdf", "RM65-B")


@pytest.fixture(scope="module")
def official_urdf(shared):
    return shared(*REF, "urdf", "RM65-B.urdf")


@pytest.fixture(scope="module")
def official_meshes(shared):
    return shared(*REF, "meshes")


def test_assets_match_generator():
    for visual in (True, False):
        assert desc.robot_urdf_path(visual).read_text() == desc.build_urdf(visual), (
            "URDF asset out of date: run `python -m gflab.robot.rm65b`")


def test_urdf_structure():
    phys = ET.parse(desc.robot_urdf_path(False)).getroot()
    vis = ET.parse(desc.robot_urdf_path(True)).getroot()
    assert phys.findall(".//visual") == []
    assert len(vis.findall(".//visual")) == len(vis.findall(".//collision")) > 0
    joints = {j.get("name"): j for j in phys.findall("joint")}
    for i, name in enumerate(desc.ARM_JOINTS):
        lim = joints[name].find("limit")
        assert joints[name].get("type") == "revolute"
        assert float(lim.get("lower")) == desc.Q_LOWER[i] and float(lim.get("upper")) == desc.Q_UPPER[i]
        assert float(lim.get("velocity")) == pytest.approx(desc.V_MAX[i], abs=1e-6)
    assert np.allclose(np.degrees(desc.V_MAX), [180, 180, 225, 225, 225, 225])
    left, right = joints[desc.GRIPPER_JOINT], joints[desc.GRIPPER_MIMIC_JOINT]
    assert left.get("type") == right.get("type") == "prismatic"
    assert float(left.find("limit").get("upper")) == pytest.approx(desc.GRIPPER_STROKE_M / 2)
    mimic = right.find("mimic")
    assert mimic.get("joint") == desc.GRIPPER_JOINT and float(mimic.get("multiplier")) == 1.0
    assert np.dot([float(v) for v in left.find("axis").get("xyz").split()],
                  [float(v) for v in right.find("axis").get("xyz").split()]) == -1.0
    links = {link.get("name"): link for link in phys.findall("link")}
    for f in desc.FINGER_LINKS:
        geoms = links[f].findall("collision/geometry/*")
        assert [g.tag for g in geoms] == ["box"]
    assert desc.TCP_LINK in links and joints["tcp_joint"].get("type") == "fixed"
    assert desc.Q_HOME.shape == desc.V_MAX.shape == desc.A_MAX.shape == (6,)


def test_tcp_frame_and_gripper_geometry():
    from gflab.robot.kinematics import get_robot

    robot = get_robot()
    T_flange = robot.fk(desc.Q_HOME, desc.FLANGE_LINK)
    T_tcp = robot.fk(desc.Q_HOME)
    # tcp = flange + 0.130 m along the flange z, same axes (so joint 6 spins about the tcp z axis)
    assert np.allclose(np.linalg.inv(T_flange) @ T_tcp, np.array(
        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, desc.TCP_OFFSET_M], [0, 0, 0, 1]]), atol=1e-12)
    # home: tool pointing down, tcp at ~(0.30, 0, 0.30)
    assert np.allclose(T_tcp[:3, 2], [0, 0, -1], atol=1e-4)
    assert np.allclose(T_tcp[:3, 3], [0.30, 0.0, 0.30], atol=1e-4)
    # pads: inner faces open by 2 * finger joint along the tcp x axis, centred on the tcp
    for opening in (0.0, 0.04, desc.GRIPPER_STROKE_M):
        poses = robot.link_poses(desc.Q_HOME, opening)
        T_tcp_left = np.linalg.inv(poses[desc.TCP_LINK]) @ poses["finger_left"]
        T_tcp_right = np.linalg.inv(poses[desc.TCP_LINK]) @ poses["finger_right"]
        pad_l = desc.LINK_SHAPES["finger_left"][0]
        pad_r = desc.LINK_SHAPES["finger_right"][0]
        inner_l = T_tcp_left[:3, :3] @ (np.array(pad_l.xyz) - [pad_l.size[0] / 2, 0, 0]) + T_tcp_left[:3, 3]
        inner_r = T_tcp_right[:3, :3] @ (np.array(pad_r.xyz) + [pad_r.size[0] / 2, 0, 0]) + T_tcp_right[:3, 3]
        assert np.allclose(inner_l, [opening / 2, 0, 0], atol=1e-12)
        assert np.allclose(inner_r, [-opening / 2, 0, 0], atol=1e-12)


def test_fk_matches_official_link6(official_urdf):
    """Our link6 equals the reference's link_6 over 1000 random configurations (10 µm, 1e-5 rad)."""
    import pinocchio as pin

    from gflab.robot.kinematics import get_robot

    robot = get_robot()
    ref = pin.buildModelFromUrdf(str(official_urdf))
    ref_data = ref.createData()
    fid = ref.getFrameId("link_6")
    assert np.allclose(ref.lowerPositionLimit, desc.Q_LOWER) and np.allclose(ref.upperPositionLimit, desc.Q_UPPER)
    rng = np.random.default_rng(0)
    pos_err, rot_err = [], []
    for q in rng.uniform(desc.Q_LOWER, desc.Q_UPPER, size=(1000, 6)):
        pin.framesForwardKinematics(ref, ref_data, q)
        T_ref = ref_data.oMf[fid].homogeneous
        T_ours = robot.fk(q, desc.FLANGE_LINK)
        pos_err.append(np.linalg.norm(T_ref[:3, 3] - T_ours[:3, 3]))
        rot_err.append(np.linalg.norm(pin.log3(T_ref[:3, :3].T @ T_ours[:3, :3])))
    assert max(pos_err) <= 1e-5
    assert max(rot_err) <= 1e-5


def test_collision_primitives_cover_official_meshes(official_meshes):
    """≥ 97 % of the reference meshes' surface lies within 3 mm of our primitives (≥ 99.5 % within 6 mm)."""
    import trimesh

    def inside(p, s, tol):
        R = desc._rpy_to_R(s.rpy)
        loc = (p - np.array(s.xyz)) @ R
        if s.kind == "box":
            return np.all(np.abs(loc) <= np.array(s.size) / 2 + tol, axis=1)
        r, h = s.size
        return (np.hypot(loc[:, 0], loc[:, 1]) <= r + tol) & (np.abs(loc[:, 2]) <= h / 2 + tol)

    for ref_name, ours in [("base_link", "base_link")] + [(f"link_{i}", f"link{i}") for i in range(1, 7)]:
        mesh = trimesh.load(official_meshes / f"{ref_name}.STL")
        pts, _ = trimesh.sample.sample_surface(mesh, 4000, seed=0)
        for tol, need in ((0.003, 0.97), (0.006, 0.995)):
            ok = np.zeros(len(pts), bool)
            for s in desc.LINK_SHAPES[ours]:
                ok |= inside(pts, s, tol)
            assert ok.mean() >= need, f"{ours}: only {ok.mean():.3f} of {ref_name} within {tol * 1000:.0f} mm"


SAPIEN_SCRIPT = r"""
import sys, numpy as np, sapien
scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
scene.set_timestep(1 / 500)
loader = scene.create_urdf_loader()
loader.fix_root_link = True
robot = loader.load(sys.argv[1])
names = [j.name for j in robot.get_active_joints()]
for j in robot.get_active_joints()[:6]:
    j.set_drive_property(1e4, 1e3, 100)
lead = robot.get_active_joints()[names.index("finger_left_joint")]
lead.set_drive_property(1e3, 1e2, 40)
lead.set_drive_target(0.025)
robot.set_qpos(np.zeros(robot.dof))
for _ in range(1000):
    robot.set_qf(robot.compute_passive_force(gravity=True, coriolis_and_centrifugal=True))
    scene.step()
links = {l.name: l for l in robot.get_links()}
print("JOINTS", ",".join(names))
print("QPOS", ",".join(f"{v:.6f}" for v in robot.get_qpos()))
print("TCPZ", f"{links['tcp'].entity_pose.p[2]:.6f}")
"""


def test_sapien_loads_physics_urdf_and_keeps_mimic(tmp_path):
    pytest.importorskip("sapien")
    script = tmp_path / "load.py"
    script.write_text(SAPIEN_SCRIPT)
    out = subprocess.run([sys.executable, str(script), str(desc.robot_urdf_path(visual=False))],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines() if " " in line)
    assert lines["JOINTS"].split(",") == [*desc.ARM_JOINTS, desc.GRIPPER_JOINT, desc.GRIPPER_MIMIC_JOINT]
    qpos = np.array([float(v) for v in lines["QPOS"].split(",")])
    assert np.allclose(qpos[:6], 0.0, atol=2e-3)
    # only the leader is driven: the follower moves with it through the mimic tendon
    assert qpos[6] == pytest.approx(0.025, abs=1e-3)
    assert qpos[7] == pytest.approx(qpos[6], abs=1e-3)
    assert float(lines["TCPZ"]) == pytest.approx(0.2405 + 0.256 + 0.21 + 0.144 + desc.TCP_OFFSET_M, abs=2e-3)


def test_link_boxes_cover_every_geometry_link():
    boxes = desc.link_boxes()
    assert set(boxes) == set(desc.LINK_SHAPES)
    half, T = boxes["link2"][1]  # the upper-arm cylinder along x: r, r, length / 2 in its own frame
    assert np.allclose(half, [0.036, 0.036, 0.128]) and np.allclose(T[:3, 2], [1, 0, 0], atol=1e-12)
    half, T = boxes["finger_left"][0]
    assert np.allclose(half * 2, desc.PAD_SIZE_M)
