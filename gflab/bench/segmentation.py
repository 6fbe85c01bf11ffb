"""How well the point-cloud segmentation separates objects: ``gflab bench segmentation``.

Fresh synthetic tabletop captures (:func:`gflab.data.synth.captures.make_capture_scene`: unseen test objects, an
oblique D435i-like view, ``mask.png`` = the true instance of every pixel) go through
:func:`gflab.pointcloud.build_scene_cloud`; each cluster's pixels (the label image) are matched to the true objects.
A cluster is **correct** when one true object holds more than half of its pixels and the cluster covers more than half
of that object's visible pixels (IoU-like one-to-one match); **precision** = correct clusters / clusters, **recall** =
matched objects / visible objects (objects with at least ``min_pixels`` pixels). Both are reported with and without the
touching-object split (:func:`gflab.pointcloud.clusters.split_concave`).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from gflab.report import machine_info, report_console, utc_now, write_report


def match_clusters(labels: np.ndarray, mask: np.ndarray, min_pixels: int = 200) -> dict[str, int]:
    """Counts of a label image (H×W cluster ids, -1 none) against an instance mask (H×W, 0 = table, k = object k):
    ``clusters``, ``correct``, ``objects`` (visible), ``matched``, ``merged`` (clusters holding two or more objects'
    majorities) and ``split`` (objects matched by no cluster but covered by several)."""
    objs = [k for k in np.unique(mask) if k > 0 and np.count_nonzero(mask == k) >= min_pixels]
    ids = [c for c in np.unique(labels) if c >= 0]
    correct, matched, merged = 0, set(), 0
    for c in ids:
        m = labels == c
        vals, counts = np.unique(mask[m], return_counts=True)
        big = [(v, n) for v, n in zip(vals, counts) if v > 0 and v in objs]
        if not big:
            continue
        v, n = max(big, key=lambda vn: vn[1])
        if n > 0.5 * m.sum() and n > 0.5 * np.count_nonzero(mask == v):
            correct += 1
            matched.add(int(v))
        if sum(1 for w, k in big if k > 0.5 * np.count_nonzero(mask == w)) >= 2:
            merged += 1
    split = 0
    for v in objs:
        if v in matched:
            continue
        cover = [c for c in ids if np.count_nonzero((labels == c) & (mask == v)) > 0.2 * np.count_nonzero(mask == v)]
        split += int(len(cover) >= 2)
    return {"clusters": len(ids), "correct": correct, "objects": len(objs), "matched": len(matched),
            "merged": merged, "split": split}


def run_segmentation_bench(n: int = 30, n_objects: int = 5, seed: int = 0) -> dict[str, Any]:
    """Segment ``n`` fresh synthetic captures with and without the touching-object split; returns the document
    ``{"with_split"|"dbscan_only": {"precision", "recall", <summed counts>}, "n", "n_objects", ...}``."""
    import cv2

    from gflab.bench.sim import scene_seeds
    from gflab.capture import load_capture
    from gflab.data.synth.captures import make_capture_scene
    from gflab.errors import DatasetError, GflabError
    from gflab.pointcloud import build_scene_cloud

    if n < 1:
        raise GflabError(f"--n {n}: need at least one scene")
    root = Path(tempfile.mkdtemp(prefix="gflab-bench-seg-"))
    totals = {k: {"clusters": 0, "correct": 0, "objects": 0, "matched": 0, "merged": 0, "split": 0}
              for k in ("with_split", "dbscan_only")}
    done = 0
    try:
        for s in scene_seeds(seed + 7919, n * 2):
            if done >= n:
                break
            try:
                d = make_capture_scene(root / f"s{s}", s, split="test", n_objects=n_objects, noise=True)
            except DatasetError:
                continue
            cap = load_capture(d)
            mask = cv2.imread(str(d / "mask.png"), cv2.IMREAD_UNCHANGED)
            for key, split in (("with_split", True), ("dbscan_only", False)):
                counts = match_clusters(build_scene_cloud(cap, split_touching=split).labels, mask)
                for k, v in counts.items():
                    totals[key][k] += v
            done += 1
            shutil.rmtree(d, ignore_errors=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if done == 0:
        raise GflabError(f"bench segmentation: the generator found no layout for {n_objects} objects in "
                         f"{2 * n} seeds; use fewer --n-objects")
    doc: dict[str, Any] = {}
    for key, t in totals.items():
        doc[key] = dict(t, precision=round(t["correct"] / max(t["clusters"], 1), 4),
                        recall=round(t["matched"] / max(t["objects"], 1), 4))
    doc.update(n=done, n_objects=n_objects, seed=seed, machine=machine_info(), date=utc_now(),
               command=f"gflab bench segmentation --n {n} --n-objects {n_objects} --seed {seed}")
    return doc


def run_segmentation_cli(n: int, n_objects: int, seed: int, json_out: Path | None) -> dict[str, Any]:
    """`gflab bench segmentation`: run, print, optionally write the JSON."""
    from rich.table import Table

    doc = run_segmentation_bench(n, n_objects, seed)
    con = report_console()
    tab = Table(title=f"gflab bench segmentation — {doc['n']} synthetic captures, {n_objects} objects each")
    for c in ("segmentation", "precision", "recall", "clusters", "objects", "merged", "split"):
        tab.add_column(c, justify="left" if c == "segmentation" else "right")
    for key, name in (("with_split", "DBSCAN + concave split"), ("dbscan_only", "DBSCAN only")):
        r = doc[key]
        tab.add_row(name, f"{100 * r['precision']:.1f} %", f"{100 * r['recall']:.1f} %", str(r["clusters"]),
                    str(r["objects"]), str(r["merged"]), str(r["split"]))
    con.print(tab)
    if json_out is not None:
        con.print(f"wrote {write_report(doc, json_out)}")
    return doc
