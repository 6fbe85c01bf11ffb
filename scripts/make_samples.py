"""Make gflab's sample capture folders samples/scene01..scene03 (synthetic, unseen test objects).

    .venv/bin/python scripts/make_samples.py            # all three
    .venv/bin/python scripts/make_samples.py --only scene02

Each folder is a capture (color.png, depth.png, camera.json) plus ground truth (scene.json, mask.png,
meshes/) made by gflab.data.synth.captures.make_capture_scene with a fixed seed, and a README.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SAMPLES = {  # name: (seed, what it shows)
    "scene01": (101, "three unseen test objects on a table, oblique D435i-like view with realistic depth holes"),
    "scene02": (202, "three unseen test objects, another table texture, light and viewpoint"),
    "scene03": (303, "three unseen test objects, a third layout and viewpoint"),
}

README = """# {name}: synthetic tabletop capture

{what}.

- Capture format (see docs/DESIGN.md): `color.png` (8-bit RGB 640×480), `depth.png` (uint16, depth_scale 1000,
  0 = invalid), `camera.json` (intrinsics, `T_base_camera`, device).
- Ground truth: `scene.json` (objects with their mesh `meshes/<id>.obj` in metres, `T_base_object`, mass,
  reference antipodal top-down grasps in the base frame; the table top is z = 0 of the robot base frame),
  `mask.png` (0 = table, k = object k-1 of scene.json).
- Objects: {objects} — all from the **test** object split (ids ending in 0), never seen in training.
- Robot: RM65-B base at the origin of the base frame; objects {dist} m from the base axis.
- Camera: {cam}.

Made by:

```
.venv/bin/python scripts/make_samples.py --only {name}
```

which calls `gflab.data.synth.captures.make_capture_scene(Path("samples/{name}"), seed={seed}, split="test",
n_objects=3, noise=True)` (Open3D ray casting, D435i-like stereo noise).
"""


def main() -> None:
    ap = argparse.ArgumentParser(description="make samples/scene01..03")
    ap.add_argument("--only", choices=sorted(SAMPLES), default=None)
    ap.add_argument("--out", type=Path, default=ROOT / "samples")
    args = ap.parse_args()

    import numpy as np

    from gflab.data.synth.captures import make_capture_scene

    for name, (seed, what) in SAMPLES.items():
        if args.only and name != args.only:
            continue
        path = make_capture_scene(args.out / name, seed=seed, split="test", n_objects=3, noise=True)
        scene = json.loads((path / "scene.json").read_text())
        cam = json.loads((path / "camera.json").read_text())
        T = np.array(cam["T_base_camera"])
        objs = [o for o in scene["objects"]]
        dist = ", ".join(f"{np.hypot(*np.array(o['T_base_object'])[:2, 3]):.2f}" for o in objs)
        target = np.mean([np.array(o["T_base_object"])[:3, 3] for o in objs], axis=0)
        rng_m = float(np.linalg.norm(T[:3, 3] - target))
        elev = float(np.degrees(np.arcsin((T[2, 3] - target[2]) / rng_m)))
        camdesc = (f"{cam['width']}×{cam['height']}, fx {cam['fx']:.0f}, {rng_m:.2f} m from the objects, "
                   f"{elev:.0f}° elevation, at base (x, y) = ({T[0, 3]:.2f}, {T[1, 3]:.2f}) m")
        text = README.format(name=name, what=what[0].upper() + what[1:], seed=seed, dist=dist, cam=camdesc,
                             objects=", ".join(f"`{o['id']}` ({o['source']}, {max(o['extents_m']) * 100:.0f} cm)"
                                               for o in objs))
        (path / "README.md").write_text(text)
        size = sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
        print(f"{path}: {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
