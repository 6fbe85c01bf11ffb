"""The Cornell grasping dataset.

Files per image ``XXXX`` (anywhere under the root; the real dataset spreads them over folders ``01`` .. ``10``)::

    pcdXXXXr.png      8-bit RGB, 640×480
    pcdXXXXcpos.txt   positive rectangles: 4 lines ``x y`` per rectangle (corners in order, p0→p1 = the
                      opening axis as read by Grasp2D.from_cornell_corners); rectangles with NaN are skipped
    pcdXXXXd.tiff     optional float depth image (as written by the field's ``generate_cornell_depth``)
    pcdXXXX.txt       point cloud, PCD v0.7 ASCII, ``FIELDS x y z rgb index`` (used when no ``d.tiff``)

Depth from the point cloud. Cornell's readme: each point line is the 3-D point seen through one pixel, in a
frame attached to the robot ("global space"), and ``index`` is the pixel's linear index
(``row = index // 640``, ``col = index % 640``). Since the points are not in the camera frame, the ``z`` column
is not a camera depth; like the field's code (GG-CNN's ``DepthImage.from_pcd``) gflab uses the Euclidean range
``sqrt(x² + y² + z²)`` of each point (``pcd_depth="z"`` uses ``|z|`` instead). Pixels without a point are holes.

Units, robust rule: Cornell stores millimetres, other exporters metres. A tabletop scene is never more than 20 m
away, so when the median valid depth exceeds 20 the values are millimetres and are divided by 1000 — the same
rule is applied to ``d.tiff`` files. Holes (no point, NaN, ≤ 0) are then inpainted with
:func:`gflab.grasp.preprocess.inpaint_depth` (OpenCV Navier–Stokes inpainting, as in the field's code) unless
``inpaint=False``.

Parsing a 300k-line PCD takes ~0.3 s; :meth:`CornellDataset.write_depth_tiffs` caches ``pcdXXXXd.tiff`` files.

Objects. Object-wise splits need the image → object map: pass ``object_map`` (Cornell's ``z.txt`` format, one line
per image: ``<image_number> <object_id> <description...>``; extra columns are ignored, lines repeated per image
are fine). Without it, the documented fallback groups consecutive image numbers into blocks of
``fallback_block`` (Cornell photographs each object a few times in a row, ~3.6 images per object) and warns:
such "objects" approximate the real ones only.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from gflab.data.common import GraspSample, clean_depth, read_depth_tiff, read_rgb
from gflab.errors import DatasetError
from gflab.fileio import atomic_path
from gflab.types import Grasp2D

_RGB_RE = re.compile(r"^pcd(\d+)r\.png$")
CORNELL_SHAPE = (480, 640)
MM_THRESHOLD = 20.0
"""Median depth above which values are taken as millimetres."""


def read_cornell_rectangles(path: Path) -> list[Grasp2D]:
    """Parse a ``pcdXXXXcpos.txt`` file: groups of 4 ``x y`` lines; rectangles with a NaN corner are skipped."""
    try:
        lines = [ln.strip() for ln in Path(path).read_text().splitlines()]
    except OSError as e:
        raise DatasetError(f"{path}: cannot read rectangle file ({e})") from None
    lines = [ln for ln in lines if ln]
    if len(lines) % 4:
        raise DatasetError(f"{path}: {len(lines)} corner lines is not a multiple of 4 (4 lines per rectangle)")
    pts = []
    for k, ln in enumerate(lines, start=1):
        parts = ln.split()
        if len(parts) != 2:
            raise DatasetError(f"{path}: line {k} {ln!r} is not 'x y'")
        try:
            pts.append((float(parts[0]), float(parts[1])))
        except ValueError:
            raise DatasetError(f"{path}: line {k} {ln!r} holds a non-number") from None
    arr = np.asarray(pts, float).reshape(-1, 4, 2)
    out = []
    for rect in arr:
        if not np.isfinite(rect).all():
            continue
        out.append(Grasp2D.from_cornell_corners(rect))
    return out


def to_metres(depth: np.ndarray, source: Path | str = "") -> np.ndarray:
    """Apply the unit rule: values whose valid median exceeds 20 are millimetres (→ /1000). 0 stays invalid."""
    d = clean_depth(depth)
    valid = d > 0
    if not valid.any():
        raise DatasetError(f"{source}: depth has no valid value")
    if float(np.median(d[valid])) > MM_THRESHOLD:
        d = d / 1000.0
    return d.astype(np.float32)


def read_pcd_depth(path: Path, shape: tuple[int, int] = CORNELL_SHAPE, mode: str = "range") -> np.ndarray:
    """Depth image (H×W float32, metres, 0 = hole) from a Cornell PCD v0.7 ASCII file with an ``index`` column.

    Args:
        path: the ``pcdXXXX.txt`` file.
        shape: (H, W) of the image the indices refer to (Cornell: 480×640).
        mode: "range" (Euclidean norm of x, y, z, the field's choice) or "z" (|z|).
    """
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise DatasetError(f"{path}: cannot read point cloud ({e})") from None
    fields: list[str] | None = None
    data_at = None
    pos = 0
    for line in text.splitlines(keepends=True):
        pos += len(line)
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        key = s.split()[0].upper()
        if key == "FIELDS":
            fields = [f.lower() for f in s.split()[1:]]
        elif key == "DATA":
            if s.split()[1:2] != ["ascii"]:
                raise DatasetError(f"{path}: only 'DATA ascii' PCD files are supported, got {s!r}")
            data_at = pos
            break
    if fields is None or data_at is None:
        raise DatasetError(f"{path}: not a PCD file (no FIELDS/DATA header)")
    for f in ("x", "y", "z", "index"):
        if f not in fields:
            raise DatasetError(f"{path}: PCD FIELDS {fields} lack {f!r}")
    try:
        vals = np.array(text[data_at:].split(), dtype=np.float64)
    except ValueError:
        raise DatasetError(f"{path}: non-numeric value in the PCD data") from None
    nc = len(fields)
    if vals.size % nc:
        raise DatasetError(f"{path}: {vals.size} values do not form rows of {nc} fields")
    pts = vals.reshape(-1, nc)
    x, y, z = pts[:, fields.index("x")], pts[:, fields.index("y")], pts[:, fields.index("z")]
    idx = pts[:, fields.index("index")]
    if mode == "range":
        d = np.sqrt(x * x + y * y + z * z)
    elif mode == "z":
        d = np.abs(z)
    else:
        raise ValueError(f"mode must be 'range' or 'z', got {mode!r}")
    H, W = shape
    ok = np.isfinite(d) & np.isfinite(idx) & (idx >= 0) & (idx < H * W) & (d > 0)
    img = np.zeros(H * W, np.float32)
    img[idx[ok].astype(np.int64)] = d[ok]
    return to_metres(img.reshape(H, W), path)


def read_object_map(path: Path) -> dict[int, str]:
    """Image number → object id from a ``z.txt``-style file (``<image_number> <object_id> <description...>``)."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise DatasetError(f"{path}: cannot read the image→object map ({e})") from None
    out: dict[int, str] = {}
    for k, ln in enumerate(text.splitlines(), start=1):
        parts = ln.split()
        if not parts or parts[0].startswith("#"):
            continue
        if len(parts) < 2:
            raise DatasetError(f"{path}:{k}: expected '<image_number> <object_id> [description]', got {ln!r}")
        try:
            num = int(parts[0])
        except ValueError:
            raise DatasetError(f"{path}:{k}: image number {parts[0]!r} is not an integer") from None
        obj = parts[1]
        if num in out and out[num] != obj:
            raise DatasetError(f"{path}:{k}: image {num} mapped to two objects ({out[num]!r}, {obj!r})")
        out[num] = obj
    if not out:
        raise DatasetError(f"{path}: the image→object map is empty")
    return out


class CornellDataset:
    """Index of a Cornell root; ``ds[i]`` loads one :class:`~gflab.data.common.GraspSample` (mask = None).

    Args:
        root: folder searched recursively for ``pcdXXXXr.png`` with a matching ``pcdXXXXcpos.txt``.
        object_map: image→object map file (``z.txt`` format); None = block fallback with a warning.
        inpaint: fill depth holes (see module docstring).
        pcd_depth: "range" or "z", for depth read from point clouds.
        fallback_block: images per pseudo-object in the fallback.

    Attributes:
        items: list of (object_id, image_id) with image_id = "pcdXXXX", sorted by image number.
        object_ids: per item, its object id.
        numbers: per item, the image number XXXX.
    """

    def __init__(self, root: str | Path, object_map: str | Path | None = None, inpaint: bool = True,
                 pcd_depth: str = "range", fallback_block: int = 5) -> None:
        self.root = Path(root).expanduser()
        if not self.root.exists():
            raise DatasetError(f"{self.root}: Cornell dataset root does not exist")
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: Cornell dataset root is not a folder")
        self.inpaint = inpaint
        self.pcd_depth = pcd_depth
        found: dict[int, Path] = {}
        for p in self.root.rglob("pcd*r.png"):
            m = _RGB_RE.match(p.name)
            if m is None or not (p.parent / f"pcd{m.group(1)}cpos.txt").exists():
                continue
            num = int(m.group(1))
            if num in found:
                raise DatasetError(f"{self.root}: image number {num} appears twice ({found[num]}, {p})")
            found[num] = p
        if not found:
            raise DatasetError(f"{self.root}: no Cornell images found (expected pcdXXXXr.png + pcdXXXXcpos.txt)")
        self.numbers: list[int] = sorted(found)
        self._rgb_files = [found[n] for n in self.numbers]
        if object_map is not None:
            mapping = read_object_map(Path(object_map))
            missing = [n for n in self.numbers if n not in mapping]
            if missing:
                raise DatasetError(f"{object_map}: no object for image number(s) {missing[:10]}"
                                   f"{' ...' if len(missing) > 10 else ''}")
            self.object_ids = [mapping[n] for n in self.numbers]
        else:
            if fallback_block < 1:
                raise ValueError("fallback_block must be >= 1")
            warnings.warn(f"{self.root}: no image→object map given; object-wise splits use blocks of "
                          f"{fallback_block} consecutive image numbers as pseudo-objects (pass object_map=z.txt "
                          "for the real objects)", stacklevel=2)
            self.object_ids = [f"block{n // fallback_block:04d}" for n in self.numbers]
        self.items: list[tuple[str, str]] = [(o, self._stem(i)) for i, o in enumerate(self.object_ids)]

    def _stem(self, i: int) -> str:
        return self._rgb_files[i].name[: -len("r.png")]

    def __len__(self) -> int:
        return len(self.numbers)

    def __repr__(self) -> str:
        return f"CornellDataset({str(self.root)!r}: {len(self)} images, {len(set(self.object_ids))} objects)"

    def files(self, i: int) -> dict[str, Path]:
        """Paths of image ``i``'s files: "rgb", "cpos", "depth_tiff", "pcd" (the last two may not exist)."""
        p = self._rgb_files[i]
        stem = self._stem(i)
        return {"rgb": p, "cpos": p.parent / f"{stem}cpos.txt", "depth_tiff": p.parent / f"{stem}d.tiff",
                "pcd": p.parent / f"{stem}.txt"}

    def grasps(self, i: int) -> list[Grasp2D]:
        """Positive rectangles of image ``i``."""
        return read_cornell_rectangles(self.files(i)["cpos"])

    def raw_depth(self, i: int, shape: tuple[int, int]) -> np.ndarray:
        """Depth of image ``i`` in metres before inpainting (0 = hole)."""
        f = self.files(i)
        if f["depth_tiff"].exists():
            return to_metres(read_depth_tiff(f["depth_tiff"]), f["depth_tiff"])
        if f["pcd"].exists():
            return read_pcd_depth(f["pcd"], shape, self.pcd_depth)
        raise DatasetError(f"{f['rgb']}: no depth for this image (neither {f['depth_tiff'].name} nor {f['pcd'].name})")

    def __getitem__(self, i: int) -> GraspSample:
        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} images")
        i = int(i) % len(self)
        f = self.files(i)
        rgb = read_rgb(f["rgb"])
        depth = self.raw_depth(i, rgb.shape[:2])
        if depth.shape != rgb.shape[:2]:
            raise DatasetError(f"{f['rgb']}: depth shape {depth.shape} differs from RGB shape {rgb.shape[:2]}")
        if self.inpaint:
            from gflab.grasp.preprocess import inpaint_depth

            depth = inpaint_depth(depth)
        return GraspSample(rgb=rgb, depth=depth, mask=None, grasps=self.grasps(i), object_id=self.object_ids[i],
                           image_id=self._stem(i), path=str(f["rgb"]))

    def write_depth_tiffs(self, overwrite: bool = False) -> int:
        """Cache every point-cloud depth as ``pcdXXXXd.tiff`` (float32 metres, before inpainting, written to a
        temporary name then renamed). Returns the number written."""
        import tifffile

        n = 0
        for i in range(len(self)):
            f = self.files(i)
            if f["depth_tiff"].exists() and not overwrite:
                continue
            if not f["pcd"].exists():
                continue
            d = read_pcd_depth(f["pcd"], CORNELL_SHAPE, self.pcd_depth)
            with atomic_path(f["depth_tiff"]) as tmp:
                tifffile.imwrite(tmp, d.astype(np.float32), compression="zlib")
            n += 1
        return n
