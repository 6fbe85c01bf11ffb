"""Shared fixtures: paths to ../shared (tests that need it skip when it is absent) and tiny datasets."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"

os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("GFLAB_NO_PROGRESS", "1")


@pytest.fixture(scope="session", autouse=True)
def _isolated_disk_cache(tmp_path_factory):
    """Keep the tests' disk cache (convex decompositions, the detector's ONNX exports) out of the user's ~/.cache:
    one temporary folder per session, which the commands the tests start inherit."""
    from gflab.caching import CACHE_ENV

    old = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("gflab_cache"))
    yield
    if old is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = old


def shared_path(*parts: str) -> Path:
    """A path under ../shared, or skip the test with a reason when it is absent."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} not available (../shared is only present on development machines)")
    return p


def write_tiny_jacquard(root: Path, n_objects: int = 3, n_views: int = 3, size: int = 64, seed: int = 0) -> Path:
    """Write a tiny Jacquard-format dataset of boxes on a plane with known top-down grasps across each box."""
    import cv2
    import tifffile

    from gflab.types import Grasp2D

    rng = np.random.default_rng(seed)
    for o in range(n_objects):
        obj = f"obj{o:02d}"
        d = root / obj
        d.mkdir(parents=True, exist_ok=True)
        for v in range(n_views):
            cx, cy = rng.uniform(size * 0.35, size * 0.65, 2)
            L, Wd = rng.uniform(size * 0.3, size * 0.45), rng.uniform(size * 0.12, size * 0.2)
            ang = rng.uniform(-math.pi / 2, math.pi / 2)
            box = Grasp2D((cx, cy), ang, L, Wd)  # the box's footprint as a rectangle (long axis = ang)
            mask = np.zeros((size, size), np.uint8)
            cv2.fillPoly(mask, [np.round(box.corners()).astype(np.int32).reshape(-1, 1, 2)], 255)
            rgb = np.full((size, size, 3), 200, np.uint8)
            rgb[mask > 0] = (200, 40, 40)
            depth = np.full((size, size), 0.60, np.float32)
            depth[mask > 0] = 0.55
            rows = []
            for t in np.linspace(-0.3, 0.3, 5):  # grasps across the short side, spread along the long axis
                c = (cx + math.cos(ang) * t * L, cy + math.sin(ang) * t * L)
                g = Grasp2D(c, ang + math.pi / 2, Wd * 1.6, Wd * 0.8)
                rows.append(g.to_jacquard_row())
            stem = f"{v}_{obj}"
            cv2.imwrite(str(d / f"{stem}_RGB.png"), rgb[..., ::-1])
            cv2.imwrite(str(d / f"{stem}_mask.png"), mask)
            tifffile.imwrite(d / f"{stem}_perfect_depth.tiff", depth)
            tifffile.imwrite(d / f"{stem}_stereo_depth.tiff", depth)
            (d / f"{stem}_grasps.txt").write_text("\n".join(rows) + "\n")
    return root


@pytest.fixture(scope="session")
def shared():
    """``shared(*parts)``: a path under ../shared; the test is skipped with a reason when it is absent."""
    return shared_path


@pytest.fixture
def tiny_jacquard(tmp_path: Path) -> Path:
    """A tiny Jacquard-format dataset (3 objects × 3 views, 64×64)."""
    return write_tiny_jacquard(tmp_path / "tiny", n_objects=4, n_views=3)


# Test tiers (`make test-fast` runs what is neither slow nor browser; `make test`, as CI, runs everything). Whole files
# whose tests run the chain, train, replay many scenes or start servers, and single long tests elsewhere; measured with
# `pytest --durations` (2026-12-18).
BROWSER_FILES = {"test_notebook_browser.py", "test_view.py"}
SLOW_FILES = {
    "test_safe_outputs.py", "test_shared_captures.py", "test_notebook.py", "test_train.py", "test_export.py",
    "test_pipeline.py", "test_realsense.py", "test_stills.py", "test_scene_pictures.py", "test_calibrate.py",
    "bench/test_captures.py", "bench/test_ablation.py", "bench/test_labels.py", "bench/test_sim.py",
    "bench/test_models.py", "data/test_synth_workspace.py", "data/test_rays.py", "sim/test_sim_determinism.py",
    "sim/test_trials.py", "test_verify.py",
}
SLOW_TESTS = {
    "test_every_catalogue_mesh_loads", "test_parallel_jobs_match_serial",
    "test_catalogue_is_recorded_and_earlier_more_shapes_manifests_resume",
    "test_auto_collision_keeps_convex_parts_and_splits_concave_ones", "test_coacd_decomposition_keeps_the_hole",
    "test_grasp_on_a_4_decimal_calibration_succeeds_and_says_so", "test_bench_compare_command_line",
    "test_dataset_uses_only_its_split", "test_pcd_depth_metres_from_range", "test_dataset_samples", "test_cache_tiffs",
    "test_distortion_in_camera_json_is_undone_at_load", "test_eval_refuses_a_table_depth_reference_checkpoint",
    "test_a_missing_second_root_is_a_clear_error", "test_exit_codes", "test_capture_scene_round_trip",
    "test_same_seed_gives_identical_files", "test_plan_bench_small_grid",
    "test_labels_match_the_rendered_images", "test_help_lists_choices_and_exit_codes",
    "test_resume_skips_finished_scenes", "test_round_trip_same_outputs", "test_object_map_and_object_split",
    "test_seeded_pose_noise_is_reproducible", "test_resting_poses_are_physically_stable",
    "test_sapien_loads_physics_urdf_and_keeps_mimic", "test_planned_grasp_lifts_the_cube",
    "test_no_grasp_on_an_empty_table", "test_grip_force_obeys_coulomb_friction", "test_top_down_plans",
    "test_sample_arrays_and_depth_units", "test_shared_lifted_grasps_have_heights", "test_shared_table_plane",
    "test_render_frames_when_vulkan_exists", "test_sapien_renderer_matches_open3d",
    "test_dense_capture_scene", "test_dense_draws_over_ten_seeds", "test_synth_dense_training_scenes",
    "test_the_rebuilt_stack_stands_still", "test_a_box_on_a_box_is_two_bodies_one_on_the_other", "test_the_planner_sees_the_stack_as_two_boxes", "test_tote_walls_are_obstacles_and_the_objects_inside_stay_objects", "test_boxes_side_by_side_or_behind_stand_on_the_table", "test_shared_totes_keep_their_objects",
}


def pytest_collection_modifyitems(config, items):
    """Mark the tiers (see above)."""
    tests_dir = Path(__file__).resolve().parent
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(tests_dir).as_posix()
        if rel in BROWSER_FILES:
            item.add_marker(pytest.mark.browser)
        if rel in SLOW_FILES or getattr(item, "originalname", item.name) in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def default_ctrl_c():
    """Python's own Ctrl-C handler (KeyboardInterrupt) for the test, whatever an earlier test or library left, and
    the previous handler back afterwards: the state a command starts in."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
