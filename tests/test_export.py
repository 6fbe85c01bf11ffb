"""``gflab export``: the ROS 2 bag read back with rosbags sample by sample, the RealMan plan and script, the CSV, and
the refusals (virtual base, limits over the scaled ones, an existing output).

One ``gflab grasp samples/scene01 --no-sim`` run per module (its capture has a measured ``T_base_camera``, so the
run's mounting is "capture"); the virtual-base case is a copy of that run whose ``grasp.json`` says ``virtual`` (what
``gflab grasp`` writes for a capture without ``T_base_camera``), and the over-the-limits case a copy whose
``trajectory.npz`` moves a joint faster than its published speed.
"""

from __future__ import annotations

import csv
import importlib.util
import inspect
import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tests.conftest import REPO

from gflab.export import load_export_plan  # noqa: E402
from gflab.export.trajectory import ExportError  # noqa: E402
from gflab.robot.spec import robot_spec  # noqa: E402
from gflab.runs import load_plan  # noqa: E402

SPEC = robot_spec()
GFLAB = [sys.executable, "-m", "gflab"]


def gflab(*args: str, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    env.update(env_extra or {})
    return subprocess.run([*GFLAB, *args], capture_output=True, text=True, cwd=REPO, env=env, timeout=300)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "scene01"
    r = gflab("grasp", str(REPO / "samples" / "scene01"), "--no-sim", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "grasp.json").read_text())["mounting"] == "capture"
    return out


def copy_run(run_dir: Path, dst: Path, mounting: str | None = None) -> Path:
    shutil.copytree(run_dir, dst, ignore=shutil.ignore_patterns("export", "run.rrd"))
    if mounting is not None:
        doc = json.loads((dst / "grasp.json").read_text())
        doc["mounting"] = mounting
        (dst / "grasp.json").write_text(json.dumps(doc))
    return dst


@pytest.fixture()
def fake_sdk_path(tmp_path) -> Path:
    """A ``Robotic_Arm`` package that fails on import: on PYTHONPATH it proves a script never imported the SDK."""
    pkg = tmp_path / "fake_sdk" / "Robotic_Arm"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("raise ImportError('the RealMan SDK was imported')\n")
    return pkg.parent


# ------------------------------------------------------------------------------------------------------------------
# ROS 2
# ------------------------------------------------------------------------------------------------------------------
def test_ros2_bag_reads_back_sample_by_sample(run_dir):
    rosbag2 = pytest.importorskip("rosbags.rosbag2", reason="rosbags (the ros extra) is not installed")
    from rosbags.typesys import Stores, get_typestore

    S = 0.5
    r = gflab("export", str(run_dir), "--format", "ros2", "--speed-scale", str(S))
    assert r.returncode == 0, r.stderr
    out = run_dir / "export" / "ros2"
    assert (out / "metadata.yaml").is_file() and list(out.glob("*.mcap"))
    plan = load_plan(run_dir).trajectory
    ts = get_typestore(Stores.ROS2_HUMBLE)
    msgs = {}
    with rosbag2.Reader(out) as reader:
        assert reader.message_count == 2
        for conn, _stamp, raw in reader.messages():
            assert conn.msgtype == "trajectory_msgs/msg/JointTrajectory"
            msgs[conn.topic] = ts.deserialize_cdr(raw, conn.msgtype)
    assert set(msgs) == {"/gflab/arm_trajectory", "/gflab/gripper_trajectory"}
    yaml = pytest.importorskip("yaml")
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert meta["custom_data"]["gflab.speed_scale"] == "0.5" and meta["custom_data"]["gflab.inspection_only"] == "false"

    urdf_joints = [j.get("name") for j in ET.parse(SPEC.urdf_path()).getroot().iter("joint")]
    arm, grip = msgs["/gflab/arm_trajectory"], msgs["/gflab/gripper_trajectory"]
    assert list(arm.joint_names) == list(SPEC.arm_joints) and set(arm.joint_names) <= set(urdf_joints)
    assert list(grip.joint_names) == [SPEC.gripper.joint] and SPEC.gripper.joint in urdf_joints
    assert len(arm.points) == len(grip.points) == len(plan.t)
    for i, (p, g) in enumerate(zip(arm.points, grip.points)):
        t_ns = p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
        assert abs(t_ns - plan.t[i] / S * 1e9) <= 1.0
        np.testing.assert_array_equal(p.positions, plan.q[i])
        np.testing.assert_allclose(p.velocities, plan.qd[i] * S, rtol=1e-15, atol=0)
        np.testing.assert_allclose(p.accelerations, plan.qdd[i] * S * S, rtol=1e-15, atol=0)
        assert g.positions.tolist() == [plan.gripper[i] / 2.0]  # the finger joint is half the opening
        assert g.time_from_start == p.time_from_start

    text = (out / "goal.yaml").read_text()
    assert len(text.encode()) < 128 * 1024  # one command-line argument of `ros2 action send_goal`
    goal = yaml.safe_load(text)["trajectory"]
    assert goal["joint_names"] == list(SPEC.arm_joints)
    pts = goal["points"]
    assert 2 <= len(pts) <= 200
    assert all(isinstance(v, float) for p in pts for k in ("positions", "velocities", "accelerations") for v in p[k])
    np.testing.assert_allclose(pts[0]["positions"], plan.q[0], atol=1e-8)
    np.testing.assert_allclose(pts[-1]["positions"], plan.q[-1], atol=1e-8)
    last = pts[-1]["time_from_start"]
    assert abs(last["sec"] + last["nanosec"] * 1e-9 - plan.t[-1] / S) < 1e-6
    doc = json.loads((out / "export.json").read_text())
    assert doc["speed_scale"] == S and doc["tcp_offset_m"] == pytest.approx(0.130) and doc["schema_version"] == 1


# ------------------------------------------------------------------------------------------------------------------
# refusals
# ------------------------------------------------------------------------------------------------------------------
def test_virtual_base_is_refused_by_default(run_dir, tmp_path):
    virt = copy_run(run_dir, tmp_path / "virtual", mounting="virtual")
    r = gflab("export", str(virt), "--format", "realman")
    assert r.returncode == 1
    assert "virtual" in r.stderr and "--allow-virtual-base" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (virt / "export").exists()
    with pytest.raises(ExportError, match="virtual"):
        load_export_plan(copy_run(run_dir, tmp_path / "none", mounting="none"))


def test_virtual_base_allowed_is_marked_in_each_file_and_the_script_refuses_to_connect(run_dir, tmp_path,
                                                                                      fake_sdk_path):
    from gflab.export.csv import write_csv
    from gflab.export.ros2 import write_ros2

    virt = copy_run(run_dir, tmp_path / "virtual", mounting="virtual")
    r = gflab("export", str(virt), "--format", "realman", "--allow-virtual-base")
    assert r.returncode == 0, r.stderr
    assert "INSPECTION ONLY" in r.stdout
    plan = load_export_plan(virt, allow_virtual_base=True)
    assert plan.inspection_only
    write_csv(plan, virt / "export" / "trajectory.csv")
    write_ros2(plan, virt / "export" / "ros2")
    rm = virt / "export" / "realman"
    doc = json.loads((rm / "plan.json").read_text())
    assert doc["inspection_only"] is True and "INSPECTION ONLY" in doc["warning"]
    assert "INSPECTION ONLY" in (rm / "run_on_arm.py").read_text().split("\n\n")[0]
    assert (virt / "export" / "trajectory.csv").read_text().startswith("# INSPECTION ONLY")
    assert (virt / "export" / "ros2" / "goal.yaml").read_text().startswith("# INSPECTION ONLY")
    assert json.loads((virt / "export" / "ros2" / "export.json").read_text())["inspection_only"] is True
    assert "gflab.warning: 'INSPECTION ONLY" in (virt / "export" / "ros2" / "metadata.yaml").read_text()

    env = dict(os.environ, PYTHONPATH=str(fake_sdk_path))
    run = subprocess.run([sys.executable, str(rm / "run_on_arm.py"), "--ip", "127.0.0.1"], capture_output=True,
                         text=True, env=env, timeout=60)
    assert run.returncode == 1 and "refusing to connect" in run.stderr and "SDK was imported" not in run.stderr
    dry = subprocess.run([sys.executable, str(rm / "run_on_arm.py"), "--dry-run"], capture_output=True, text=True,
                         env=env, timeout=60)
    assert dry.returncode == 0 and "WARNING: INSPECTION ONLY" in dry.stdout


def test_plan_over_the_scaled_limits_is_refused(run_dir, tmp_path):
    fast = copy_run(run_dir, tmp_path / "fast")
    z = dict(np.load(fast / "trajectory.npz"))
    i = int(np.argmax(np.abs(z["qd"][:, 0])))
    z["qd"][i, 0] = 1.02 * SPEC.v_max[0] * np.sign(z["qd"][i, 0] or 1.0)  # J1 2 % over 180 deg/s
    with open(fast / "trajectory.npz", "wb") as f:
        np.savez(f, **z)
    for S in ("0.25", "1"):  # over S x the limit at every speed scale
        r = gflab("export", str(fast), "--format", "csv", "--speed-scale", S)
        assert r.returncode == 1, r.stdout
        assert "joint1 velocity" in r.stderr and f"sample {i}" in r.stderr and "refusing" in r.stderr
    assert not (fast / "export").exists()

    z = dict(np.load(run_dir / "trajectory.npz"))
    z["qdd"][5, 3] = 1.01 * SPEC.a_max[3]
    z["q"][7, 4] = SPEC.q_upper[4] + 0.01
    for key, words in (("qdd", "joint4 acceleration"), ("q", "joint5 position")):
        bad = copy_run(run_dir, tmp_path / f"bad_{key}")
        arrays = dict(np.load(bad / "trajectory.npz"))
        arrays[key] = z[key]
        with open(bad / "trajectory.npz", "wb") as f:
            np.savez(f, **arrays)
        with pytest.raises(ExportError, match=words):
            load_export_plan(bad)
    for S in (0.0, -0.5, 1.5, float("nan")):
        with pytest.raises(ExportError, match="speed-scale"):
            load_export_plan(run_dir, speed_scale=S)


def test_existing_output_needs_overwrite(run_dir, tmp_path):
    run = copy_run(run_dir, tmp_path / "run")
    out = tmp_path / "ros2_out"
    assert gflab("export", str(run), "--format", "ros2", "--out", str(out)).returncode == 0
    first = sorted(p.name for p in out.iterdir())
    r = gflab("export", str(run), "--format", "ros2", "--out", str(out))
    assert r.returncode == 1 and "--overwrite" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == first
    from gflab.export.csv import write_csv

    plan = load_export_plan(run)
    write_csv(plan, tmp_path / "t.csv")
    with pytest.raises(Exception, match="--overwrite"):
        write_csv(plan, tmp_path / "t.csv")
    write_csv(plan, tmp_path / "t.csv", overwrite=True)


# ------------------------------------------------------------------------------------------------------------------
# RealMan
# ------------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def realman_dir(run_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("realman") / "realman"
    r = gflab("export", str(run_dir), "--format", "realman", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def test_realman_plan_values(run_dir, realman_dir):
    from gflab.export.realman import PERIOD_S

    S = 0.25  # the default
    doc = json.loads((realman_dir / "plan.json").read_text())
    plan = load_plan(run_dir).trajectory
    assert doc["format"] == "realman" and doc["speed_scale"] == S and doc["inspection_only"] is False
    assert doc["period_s"] == PERIOD_S == 0.02 and "20 ms" in doc["period_source"] and doc["follow"] is False
    assert doc["units"]["joints"] == "deg"
    np.testing.assert_allclose(doc["joint_limits_deg"]["lower"], np.degrees(SPEC.q_lower), atol=1e-4)
    np.testing.assert_allclose(doc["joint_limits_deg"]["upper"], np.degrees(SPEC.q_upper), atol=1e-4)
    np.testing.assert_allclose(doc["velocity_limit_deg_s"], S * np.array([180, 180, 225, 225, 225, 225]), atol=1e-3)
    np.testing.assert_allclose(doc["acceleration_limit_deg_s2"], np.degrees(SPEC.a_max) * S * S, atol=1e-3)
    t = np.array(doc["stream"]["t"])
    q = np.array(doc["stream"]["joints_deg"])
    assert q.shape == (len(t), 6)
    assert t[0] == 0 and abs(t[-1] - plan.t[-1] / S) < 1e-6
    np.testing.assert_allclose(np.diff(t)[:-1], PERIOD_S, atol=1e-6)
    # stream times that are plan samples (every 2nd at S = 0.25: 0.04 s apart) carry the plan's angles in degrees
    k = np.arange(0, len(plan.t) - 1)
    np.testing.assert_allclose(q[2 * k], np.degrees(plan.q[k]), atol=1e-4)
    v = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    assert np.all(v <= np.array(doc["velocity_limit_deg_s"]) * (1 + 1e-3))
    assert doc["first_move"]["joints_deg"] == q[0].tolist() and doc["first_move"]["speed_percent"] == 10
    # gripper: open to the approach width first, the force-controlled close where the plan's close phase starts
    ev = doc["gripper"]
    assert ev[0]["index"] == 0 and ev[0]["when"] == "before" and ev[0]["call"] == "rm_set_gripper_position"
    assert ev[0]["args"]["position"] == round(1000 * plan.gripper[0] / SPEC.gripper.stroke_m)
    close = [e for e in ev if e["action"] == "close"]
    assert len(close) == 1 and close[0]["call"] == "rm_set_gripper_pick_on" and close[0]["when"] == "after"
    # after the first point past the start of the close phase (the arm then holds the grasp pose)
    t_close = plan.phases["close"][0] / S
    assert t_close <= close[0]["t"] <= t_close + 0.01 / S + PERIOD_S
    i = close[0]["index"]
    c0, c1 = plan.phases["close"]
    k = np.flatnonzero((plan.t >= c0) & (plan.t <= c1))
    np.testing.assert_allclose(q[i], np.degrees(plan.q[k[0]]), atol=1e-4)  # the dwell's pose


def test_run_on_arm_dry_run_prints_without_connecting(realman_dir, fake_sdk_path):
    doc = json.loads((realman_dir / "plan.json").read_text())
    env = dict(os.environ, PYTHONPATH=str(fake_sdk_path))
    r = subprocess.run([sys.executable, str(realman_dir / "run_on_arm.py"), "--dry-run"], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert sum(ln.startswith("rm_movej_canfd(") for ln in lines) == len(doc["stream"]["t"])
    assert sum(ln.startswith("rm_movej(") for ln in lines) == 1 and "v=10" in lines[1]
    assert sum(ln.startswith("rm_set_gripper_") for ln in lines) == len(doc["gripper"])
    assert lines[-1] == "dry run: nothing was sent"


def test_realman_sdk_has_the_calls_the_script_makes():
    sdk = pytest.importorskip("Robotic_Arm.rm_robot_interface", reason="RealMan's SDK (robotic-arm) is not installed")
    arm = sdk.RoboticArm
    assert sdk.rm_thread_mode_e.RM_TRIPLE_MODE_E is not None
    for name, params in FakeArm.SIGNATURES.items():
        real = list(inspect.signature(getattr(arm, name)).parameters)[1:]  # without self
        assert real[:len(params)] == params, name


class FakeArm:
    """A stand-in for ``Robotic_Arm``'s RoboticArm that records calls (signatures checked against the real SDK)."""

    SIGNATURES = {"rm_create_robot_arm": ["ip", "port"], "rm_delete_robot_arm": [],
                  "rm_get_joint_min_pos": [], "rm_get_joint_max_pos": [], "rm_get_joint_max_speed": [],
                  "rm_get_joint_degree": [], "rm_movej": ["joint", "v", "r", "connect", "block"],
                  "rm_movej_canfd": ["joint", "follow"], "rm_set_gripper_position": ["position", "block", "timeout"],
                  "rm_set_gripper_pick_on": ["speed", "force", "block", "timeout"], "rm_set_arm_stop": []}

    def __init__(self, clock, limits=(-178.0, 178.0), speed=180.0, readback_offset=0.0, canfd_cost=0.0,
                 interrupt_at=None):
        self.clock, self.calls, self.limits, self.speed = clock, [], limits, speed
        self.offset, self.cost, self.interrupt_at, self.q = readback_offset, canfd_cost, interrupt_at, None

    def rm_create_robot_arm(self, ip, port, level=3):
        self.calls.append(("rm_create_robot_arm", ip, port))
        return SimpleNamespace(id=1)

    def rm_delete_robot_arm(self):
        self.calls.append(("rm_delete_robot_arm",))
        return 0

    def rm_get_joint_min_pos(self):
        return 0, [self.limits[0]] * 6

    def rm_get_joint_max_pos(self):
        return 0, [self.limits[1]] * 6

    def rm_get_joint_max_speed(self):
        return 0, [self.speed] * 6

    def rm_get_joint_degree(self):
        return 0, [v + self.offset for v in self.q] + [0.0]

    def rm_movej(self, joint, v, r, connect, block):
        self.calls.append(("rm_movej", list(joint), v))
        self.q = list(joint)
        return 0

    def rm_movej_canfd(self, joint, follow, expand=0, trajectory_mode=0, radio=0):
        n = sum(c[0] == "rm_movej_canfd" for c in self.calls)
        if n == self.interrupt_at:
            raise KeyboardInterrupt
        self.calls.append(("rm_movej_canfd", list(joint), follow, self.clock.now))
        self.clock.now += self.cost
        return 0

    def rm_set_gripper_position(self, position, block, timeout):
        self.calls.append(("rm_set_gripper_position", position, n_canfd(self.calls)))
        self.clock.now += 0.5
        return 0

    def rm_set_gripper_pick_on(self, speed, force, block, timeout):
        self.calls.append(("rm_set_gripper_pick_on", speed, force, n_canfd(self.calls)))
        self.clock.now += 1.0
        return 0

    def rm_set_arm_stop(self):
        self.calls.append(("rm_set_arm_stop",))
        return 0


def n_canfd(calls) -> int:
    return sum(c[0] == "rm_movej_canfd" for c in calls)


class Clock:
    """Virtual time for the script: ``sleep`` advances it."""

    def __init__(self):
        self.now = 100.0

    def monotonic(self):
        return self.now

    def sleep(self, s):
        self.now += max(0.0, s)


def _load_script(path: Path):
    spec = importlib.util.spec_from_file_location("run_on_arm_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sdk(arm):
    return SimpleNamespace(RoboticArm=lambda mode: arm, rm_thread_mode_e=SimpleNamespace(RM_TRIPLE_MODE_E=2))


def test_run_on_arm_streams_checks_and_stops(realman_dir, capsys):
    script = _load_script(realman_dir / "run_on_arm.py")
    doc = script.load_plan(realman_dir / "plan.json")
    n = len(doc["stream"]["t"])
    i_close = next(e["index"] for e in doc["gripper"] if e["action"] == "close")

    clock = Clock()
    arm = FakeArm(clock)
    script.run(doc, "127.0.0.1", 8080, _sdk(arm), clock=clock, ask=lambda _: "yes", echo=lambda _: None)
    names = [c[0] for c in arm.calls]
    assert names[:2] == ["rm_create_robot_arm", "rm_movej"] and arm.calls[1][2] == 10
    assert names[-1] == "rm_delete_robot_arm" and "rm_set_arm_stop" not in names
    streamed = [c for c in arm.calls if c[0] == "rm_movej_canfd"]
    assert [c[1] for c in streamed] == doc["stream"]["joints_deg"] and all(c[2] is False for c in streamed)
    assert [c for c in arm.calls if c[0] == "rm_set_gripper_position"][0][2] == 0
    assert [c for c in arm.calls if c[0] == "rm_set_gripper_pick_on"][0][3] == i_close + 1  # after point i_close
    sent = np.array([c[3] for c in streamed])  # on schedule: one point per period, plus the gripper's pauses
    gaps = np.diff(sent)
    assert np.allclose(np.delete(gaps, i_close), doc["period_s"], atol=1e-9) and n == len(sent)
    assert gaps[i_close] == pytest.approx(doc["period_s"] + 1.0)  # the fake gripper's close takes 1 s

    cases = [  # (arm, answer, message, arm stopped?)
        (FakeArm(Clock(), limits=(-90.0, 90.0)), "yes", "outside the controller's limits", False),
        (FakeArm(Clock(), speed=1.0), "yes", "over the controller's maximum", False),
        (FakeArm(Clock(), readback_offset=0.5), "yes", "not at the first pose", True),
        (FakeArm(Clock()), "no", "not confirmed", True),
        (FakeArm(Clock(), canfd_cost=0.15), "yes", "fell", True),
    ]
    for fake, answer, words, stopped in cases:
        with pytest.raises(script.Abort, match=words):
            script.run(doc, "127.0.0.1", 8080, _sdk(fake), clock=fake.clock, ask=lambda _, a=answer: a,
                       echo=lambda _: None)
        names = [c[0] for c in fake.calls]
        assert ("rm_set_arm_stop" in names) == stopped and names[-1] == "rm_delete_robot_arm", words
        if words != "fell":
            assert "rm_movej_canfd" not in names
    fake = FakeArm(Clock(), interrupt_at=7)
    with pytest.raises(KeyboardInterrupt):
        script.run(doc, "127.0.0.1", 8080, _sdk(fake), clock=fake.clock, ask=lambda _: "yes", echo=lambda _: None)
    assert n_canfd(fake.calls) == 7 and [c[0] for c in fake.calls][-2:] == ["rm_set_arm_stop", "rm_delete_robot_arm"]


# ------------------------------------------------------------------------------------------------------------------
# CSV
# ------------------------------------------------------------------------------------------------------------------
def test_csv_columns(run_dir):
    r = gflab("export", str(run_dir), "--format", "csv", "--speed-scale", "0.5")
    assert r.returncode == 0, r.stderr
    path = run_dir / "export" / "trajectory.csv"
    lines = path.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    assert comments and "speed scale 0.5" in comments[0] and lines.index(comments[-1]) == len(comments) - 1
    rows = list(csv.reader(lines[len(comments):]))
    assert rows[0] == ["time_s", "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "opening_m"]
    data = np.array(rows[1:], float)
    plan = load_plan(run_dir).trajectory
    assert data.shape == (len(plan.t), 8)
    np.testing.assert_allclose(data[:, 0], plan.t / 0.5, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(data[:, 1:7], plan.q, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(data[:, 7], plan.gripper, rtol=1e-8, atol=1e-12)
