"""Rerun recordings: write a run with every helper, read the .rrd back and check the entity tree and frames."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from gflab import record  # noqa: E402
from gflab.errors import GflabError  # noqa: E402
from gflab.geometry import look_at, make_T, rot_z  # noqa: E402
from gflab.types import CameraIntrinsics, Capture, Grasp2D, GraspPose, ReplayFrames, ReplayResult  # noqa: E402

N_FRAMES = 37
LINKS = ["base_link", "link1", "link2", "link3", "link4", "link5", "link6", "finger left"]


def _fake_capture(H: int = 48, W: int = 64) -> Capture:
    rng = np.random.default_rng(0)
    color = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.6, np.float32)
    depth[:4] = 0.0
    depth[5, 5] = np.nan
    intr = CameraIntrinsics(W, H, 60.0, 60.0, W / 2, H / 2)
    return Capture(color, depth, intr, T_base_camera=look_at([0.3, 0.0, 0.6], [0.3, 0.0, 0.0]))


def _fake_frames(n: int = N_FRAMES, n_images: int = 0) -> ReplayFrames:
    t = np.arange(n) * 0.01
    link_T = np.stack([[make_T(rot_z(0.1 * i + j), [0.05 * j, 0.0, 0.1 * j]) for j in range(len(LINKS))]
                       for i in range(n)])
    object_T = np.stack([[make_T(p=[0.3, 0.0, 0.02 + 0.001 * i])] for i in range(n)])
    return ReplayFrames(t=t, q=np.stack([np.full(6, 0.01 * i) for i in range(n)]), joint_names=tuple(f"j{k}" for k in range(6)),
                        link_names=tuple(LINKS), link_T=link_T, object_names=("obj 0",), object_T=object_T,
                        tcp_T=link_T[:, -1].copy(), images=tuple(np.zeros((8, 8, 3), np.uint8) for _ in range(n_images)),
                        image_t=np.linspace(0.0, 0.1, n_images))


def _write_run(path: Path) -> record.Recorder:
    rec = record.Recorder(application_id="gflab-test", recording_name="fake scene")
    cap = _fake_capture()
    record.log_stage(rec, "capture")
    record.log_capture(rec, cap)
    record.log_stage(rec, "pointcloud")
    pts = np.random.default_rng(1).normal([0.3, 0, 0.02], 0.02, (200, 3))
    record.log_pointcloud(rec, pts, np.random.default_rng(2).random((200, 3)))
    record.log_table_plane(rec, [0, 0, 1], [0.3, 0, 0], size=0.8)
    record.log_clusters(rec, [pts[:100], pts[100:]])
    record.log_stage(rec, 2, "detect")
    maps = {"quality": np.random.default_rng(3).random((48, 64)), "angle": np.zeros((48, 64)),
            "width": np.full((48, 64), 20.0)}
    record.log_maps(rec, maps)
    grasps = [Grasp2D((32, 24), 0.3, 20, 10, 0.93), Grasp2D((20, 30), -1.0, 15, 8, 0.5)]
    record.log_grasps_2d(rec, grasps)
    record.log_stage(rec, "lift")
    T = make_T(rot_z(0.2), [0.3, 0.0, 0.05])
    record.log_grasp_pose(rec, T, 0.04, quality=0.93)
    record.log_grasp_candidates(rec, [GraspPose(T, 0.04, 0.93, grasps[0], np.eye(4)), T], [0.04, 0.03])
    record.log_stage(rec, "plan")
    t = np.linspace(0, 0.36, 10)
    record.log_trajectory(rec, t, np.zeros((10, 6)), np.linspace([0.3, 0, 0.3], [0.3, 0, 0.05], 10),
                          np.full(10, 0.08))
    record.log_stage(rec, "replay")
    geom = {"link1": [(np.array([0.02, 0.02, 0.1]), make_T(rot_z(0.5), [0, 0, 0.1]))]}
    mesh = {"obj 0": (np.array([[0, 0, 0], [0.02, 0, 0], [0, 0.02, 0], [0, 0, 0.02]], float),
                      np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))}
    assert record.log_replay(rec, _fake_frames(), object_height=0.001 * np.arange(N_FRAMES),
                             finger_gap=np.full(N_FRAMES, 0.05), link_geometry=geom, object_meshes=mesh) == N_FRAMES
    record.log_summary(rec, {"best": {"quality": 0.93, "center": (32, 24)}, "sim": {"success": True}})
    rec.save(path)
    return rec


def _read(path: Path) -> tuple[dict[str, int], dict[str, list]]:
    """entity path -> total rows on the sim_time timeline; entity -> chunks."""
    sim_rows: dict[str, int] = defaultdict(int)
    chunks: dict[str, list] = defaultdict(list)
    for c in RrdReader(path).stream().to_chunks():
        chunks[c.entity_path].append(c)
        if "sim_time" in c.timeline_names:
            sim_rows[c.entity_path] += c.num_rows
    return sim_rows, chunks


@pytest.fixture(scope="module")
def run_rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    assert rr.get_global_data_recording() is None
    _write_run(path)
    return path


def test_entities_and_frames(run_rrd: Path) -> None:
    assert run_rrd.is_file() and run_rrd.stat().st_size > 0
    assert not list(run_rrd.parent.glob("*.tmp-*"))  # temp file renamed away
    reader = RrdReader(run_rrd)
    (store,) = reader.recordings()
    assert store.application_id == "gflab-test"
    assert len(reader.blueprints()) == 1  # the default blueprint travels in the file
    sim_rows, chunks = _read(run_rrd)
    expected = ["/world", "/world/camera", "/world/camera/image", "/world/camera/image/depth",
                "/world/camera/image/grasps", "/world/camera/image/grasps/plates", "/world/points",
                "/world/table", "/world/table/slab", "/world/objects/0", "/world/objects/1/bbox",
                "/maps/quality", "/maps/angle", "/maps/width", "/world/grasp/best", "/world/grasp/best/fingers",
                "/world/grasp/candidates", "/world/plan/tcp_path", "/plots/plan/q0", "/plots/plan/gripper",
                "/world/robot/link1/boxes", "/world/sim_objects/obj_0", "/world/sim_objects/obj_0/mesh",
                "/plots/joints/q5", "/plots/object_height", "/plots/finger_gap", "/summary", "/stages"]
    missing = [e for e in expected if e not in chunks]
    assert not missing, f"missing entities {missing}; have {sorted(chunks)}"
    for name in LINKS:
        ent = f"/world/robot/{record.entity_name(name)}"
        assert sim_rows[ent] == N_FRAMES, (ent, sim_rows[ent])
    assert sim_rows["/world/sim_objects/obj_0"] == N_FRAMES
    assert sim_rows["/plots/joints/q0"] == N_FRAMES
    assert sim_rows["/plots/plan/q0"] == 10
    # no wall-clock timelines: the recording depends only on its inputs
    assert all(tl in ("stage", "sim_time") for cs in chunks.values() for c in cs for tl in c.timeline_names)


def test_transform_round_trip(run_rrd: Path) -> None:
    """The stored Transform3D of a link matches the logged 4x4 (rotation stored column-major by Rerun)."""
    _, chunks = _read(run_rrd)
    (c,) = [c for c in chunks["/world/robot/link2"] if "sim_time" in c.timeline_names]
    rb = c.to_record_batch()
    times = [x.total_seconds() for x in rb.column("sim_time").to_pylist()]
    row = int(np.argmin(np.abs(np.array(times) - 0.05)))
    mat = np.array(rb.column("Transform3D:mat3x3").to_pylist()[row][0]).reshape(3, 3, order="F")
    trans = np.array(rb.column("Transform3D:translation").to_pylist()[row][0])
    T = _fake_frames().link_T[5, LINKS.index("link2")]
    np.testing.assert_allclose(mat, T[:3, :3], atol=1e-6)
    np.testing.assert_allclose(trans, T[:3, 3], atol=1e-6)
    assert set(rb.column("stage").to_pylist()) == {record.STAGES["replay"]}


def test_mat3x3_column_is_reruns_own_conversion() -> None:
    """The replay's rotation column equals what Rerun's converter makes of the same (N, 3, 3) float64 matrices."""
    from scipy.spatial.transform import Rotation

    R = Rotation.random(50, random_state=3).as_matrix() * 1.000001  # not exactly float32: the cast matters
    ours = rr.Transform3D.columns(mat3x3=record.mat3x3_column(R))
    theirs = rr.Transform3D.columns(mat3x3=R)
    assert [c.component_descriptor().component for c in ours] == ["Transform3D:mat3x3"]
    (a,), (b,) = list(ours), list(theirs)
    assert a.as_arrow_array().equals(b.as_arrow_array())
    back = np.array(a.as_arrow_array().to_pylist()[7][0]).reshape(3, 3, order="F")
    np.testing.assert_allclose(back, R[7], atol=1e-6)


def test_rerun_cli_verifies(run_rrd: Path) -> None:
    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if exe is None:
        pytest.skip("rerun CLI not on PATH")
    r = subprocess.run([exe, "rrd", "verify", str(run_rrd)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_global_recording_untouched(tmp_path: Path) -> None:
    """With someone else's global + thread-local recording set, the helpers log only to their own stream."""
    other = rr.RecordingStream("someone-else")
    mem = other.memory_recording()
    prev_g = rr.set_global_data_recording(other)
    prev_t = rr.set_thread_local_data_recording(other)
    try:
        mem.drain_as_bytes()  # the stream's own header/properties
        other.flush()
        idle = len(mem.drain_as_bytes())  # what a flush with nothing logged yields
        _write_run(tmp_path / "a.rrd")
        other.flush()
        after = len(mem.drain_as_bytes())
        assert after <= idle, f"{after - idle} bytes reached the global recording"
        assert rr.get_global_data_recording().get_recording_id() == other.get_recording_id()
        # the probe works: logging through the global API does reach it
        rr.log("probe", rr.Points3D(np.zeros((3, 3))))
        other.flush()
        assert len(mem.drain_as_bytes()) > idle + 100
    finally:
        rr.set_global_data_recording(prev_g)
        rr.set_thread_local_data_recording(prev_t)
    assert (tmp_path / "a.rrd").is_file()


def test_save_twice_and_bad_input(tmp_path: Path) -> None:
    rec = record.Recorder(recording_name="x")
    record.log_pointcloud(rec, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="points must be"):
        record.log_pointcloud(rec, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="4x4"):
        record.log_grasp_pose(rec, np.eye(3), 0.04)
    with pytest.raises(ValueError, match="unknown stage"):
        record.log_stage(rec, "nope")
    rec.save(tmp_path / "x.rrd")
    with pytest.raises(GflabError, match="already saved"):
        rec.save(tmp_path / "y.rrd")


def test_summary_markdown() -> None:
    rec = record.Recorder()
    text = record.log_summary(rec, {"sim": {"success": False, "lift_height_m": 0.0123456}, "grasps": [{"q": 0.9}]})
    assert "- **sim**" in text and "`0.01235`" in text and "#1" in text


def test_replay_result_adapter(tmp_path: Path) -> None:
    """A ReplayResult's frames, object height, finger gap and rendered images all reach the recording."""
    fr = _fake_frames(12, n_images=2)
    res = ReplayResult(True, 0.05, fr.t, np.linspace(0, 0.05, 12), np.full(12, 0.04), frames=fr)
    rec = record.Recorder()
    assert record.log_replay_result(rec, res) == 12
    rec.save(tmp_path / "r.rrd")
    sim_rows, chunks = _read(tmp_path / "r.rrd")
    assert sim_rows["/world/robot/link6"] == 12 and sim_rows["/plots/finger_gap"] == 12
    assert sim_rows["/sim/camera"] == 2


def test_workspace_eye_looks_at_the_grasp_or_the_objects() -> None:
    from types import SimpleNamespace

    from gflab.types import SceneGeometry

    objs = [np.array([[0.30, 0.10, 0.02], [0.34, 0.10, 0.06]]), np.array([[0.40, -0.10, 0.03]])]
    geo = SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3)), np.array([0.0, 0.0, 1.0]), np.zeros(3),
                        object_names=("cluster_0", "cluster_1"), object_points=tuple(objs))
    pos, target = record.workspace_eye(geo)
    np.testing.assert_allclose(target, np.concatenate(objs).mean(axis=0))
    np.testing.assert_allclose(pos - target, record.EYE_OFFSET_M)
    plan = SimpleNamespace(T_base_tcp=make_T(np.eye(3), [0.3, 0.0, 0.12]))
    pos, target = record.workspace_eye(geo, plan)
    np.testing.assert_allclose(target, [0.3, 0.0, 0.12])
    assert pos[2] > target[2]  # from above the table
    assert record.workspace_eye(SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3)), None, None)) is None



def test_the_eye_travels_in_the_saved_blueprint(tmp_path: Path) -> None:
    rec = record.Recorder(recording_name="eye", eye=(np.array([1.0, 2.0, 3.0]), np.array([0.3, 0.0, 0.1])))
    rec.log("world/p", rr.Points3D([[0.0, 0.0, 0.0]]))
    path = rec.save(tmp_path / "eye.rrd")
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    eye = {}
    for c in reader.stream(store=bp).to_chunks():
        if c.entity_path.endswith("/EyeControls3D"):
            batch = c.to_record_batch()
            eye.update({n.split(":")[-1]: batch.column(n).to_pylist()[0][0] for n in batch.schema.names
                        if n.endswith((":position", ":look_target"))})
    np.testing.assert_allclose(eye["position"], [1.0, 2.0, 3.0], atol=1e-6)
    np.testing.assert_allclose(eye["look_target"], [0.3, 0.0, 0.1], atol=1e-6)


def test_sim_object_meshes_are_the_collision_shapes() -> None:
    import trimesh

    from gflab.sim.objects import SimObject
    from gflab.pointcloud.reconstruct import box_vertices

    pieces = (box_vertices(np.array([0.0, 0.0, 0.02]), np.array([0.02, 0.01, 0.02])),
              box_vertices(np.array([0.03, 0.0, 0.01]), np.array([0.01, 0.01, 0.01])))
    obj = SimObject(name="cluster_0", T_base_object=np.eye(4), vertices=np.concatenate(pieces), pieces=pieces)
    (name, (v, f)), = record.sim_object_meshes([obj]).items()
    assert name == "cluster_0" and f.max() < len(v)
    vol = sum(trimesh.Trimesh(*record.sim_object_meshes([SimObject(name="p", T_base_object=np.eye(4), vertices=p, pieces=(p,))])["p"]
                              ).convex_hull.volume for p in pieces)
    assert vol == pytest.approx(0.04 * 0.02 * 0.04 + 0.02 * 0.02 * 0.02, rel=1e-6)
    lo, hi = v.min(axis=0), v.max(axis=0)
    np.testing.assert_allclose(lo, [-0.02, -0.01, 0.0], atol=1e-12)
    np.testing.assert_allclose(hi, [0.04, 0.01, 0.04], atol=1e-12)
