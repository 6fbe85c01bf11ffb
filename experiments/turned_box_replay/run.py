"""Is a grasp turned against the base axes judged fairly in the scene rebuilt from a capture?

One box stands on the table, turned by a yaw about z; a synthetic capture of it (Open3D ray casting, 1 mm depth
noise) is rebuilt exactly as a real capture's replay rebuilds its objects (``objects_for_replay``: height-map columns
on a grid along the base axes), and the same top-down grasp across the box's faces (closing line turned with the
box) is replayed twice: with the box itself and with its reconstruction. Run from the repository root:

    python experiments/turned_box_replay/run.py

It prints one line per case and the counts. The plan is the product's (``gflab.robot.planning.plan_grasp``: Pinocchio
IK, TOPP-RA timing) for a grasp placed by hand at the box's centre, 2 cm below its top, across its x faces, with only
the table as obstacle, so the detector and the refinement play no part.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from gflab.pointcloud import build_scene_cloud  # noqa: E402
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose  # noqa: E402
from gflab.sim import ReplayConfig, SimObject, replay_plan  # noqa: E402
from gflab.sim.objects import objects_for_replay  # noqa: E402
from gflab.types import CameraIntrinsics  # noqa: E402
from tests.pointcloud.test_stacks_bins import geometry_of  # noqa: E402
from gflab.geometry import inv_T, make_T, rot_z  # noqa: E402
from gflab.robot.planning import plan_grasp  # noqa: E402
from gflab.types import Grasp2D, GraspPose  # noqa: E402

SIZES = ((0.05, 0.05, 0.08), (0.04, 0.06, 0.06), (0.03, 0.05, 0.10))
YAWS_DEG = (0, 10, 20, 30, 45)
SEEDS = (1, 2)


def main() -> None:
    K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    eye = camera_pose((0.05, -0.2, 0.6), (0.3, 0.0, 0.0))
    counts = {"true": 0, "rebuilt": 0, "n": 0}
    by_yaw: dict[int, list[int]] = {}
    for size in SIZES:
        for yaw_deg in YAWS_DEG:
            for seed in SEEDS:
                yaw = np.radians(yaw_deg)
                box = BoxSpec(size, (0.3, 0.0), yaw)
                cap = box_table_capture([box], eye, K, depth_noise=0.001, seed=seed)
                rebuilt = objects_for_replay(geometry_of(cap, build_scene_cloud(cap))).objects
                h = np.array(size) / 2
                corners = np.array([[x, y, z] for x in (-h[0], h[0]) for y in (-h[1], h[1]) for z in (0, size[2])])
                T = box.T_world_box.copy()
                T[2, 3] = 0.0
                true = [SimObject(name="box", T_base_object=T, vertices=corners, collision="hull")]
                T_tcp = make_T(rot_z(yaw) @ np.diag([1.0, -1.0, -1.0]), (0.3, 0.0, size[2] - 0.02))
                pose = GraspPose(T_tcp, size[0], 1.0, Grasp2D((0.0, 0.0), 0.0, 0.0, 0.0, 1.0),
                                 inv_T(np.asarray(cap.T_base_camera, float)) @ T_tcp)
                plan = plan_grasp(pose)
                ok = {name: bool(replay_plan(plan, objs, config=ReplayConfig()).success)
                      for name, objs in (("true", true), ("rebuilt", rebuilt))}
                counts["n"] += 1
                counts["true"] += ok["true"]
                counts["rebuilt"] += ok["rebuilt"]
                by_yaw.setdefault(yaw_deg, [0, 0, 0])
                by_yaw[yaw_deg][0] += 1
                by_yaw[yaw_deg][1] += ok["true"]
                by_yaw[yaw_deg][2] += ok["rebuilt"]
                print(f"box {size} yaw {yaw_deg:2d} deg seed {seed}: true {'lifted' if ok['true'] else 'no'}, "
                      f"rebuilt {'lifted' if ok['rebuilt'] else 'no'}", flush=True)
    print(f"lifted: true boxes {counts['true']}/{counts['n']}, their reconstructions {counts['rebuilt']}/{counts['n']}")
    for yaw_deg, (n, t, r) in by_yaw.items():
        print(f"yaw {yaw_deg:2d} deg: true {t}/{n}, rebuilt {r}/{n}")


if __name__ == "__main__":
    main()
