"""Online-stage benchmark: per-stage time and ADD(S)@0.1d of the initialisers and the refiner.

Synthetic low-texture objects are generated (:func:`pgpose.data.synth.generate`) and built with
a build profile into a store (temporary unless ``--store``); then, on the frames of each test
sequence (other lighting, photo backgrounds, some occluders), with the dataset masks:

* ``pnp`` (classical ``--features``, falls back to retrieval below ``min_inliers``) and
  ``retrieval`` initial poses, each unrefined and refined by ``gs``;
* ``gs`` from the ground truth perturbed by ``--perturb-deg`` about the object centre and
  ``--perturb-cm`` (refiner convergence on its own).

Usage::

    python benchmarks/pose.py --objects 2 --frames 10 --profile quick
    python benchmarks/pose.py --data /tmp/synth --store /tmp/store   # reuse data and records
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def model_points(obj, record) -> np.ndarray:
    """Evaluation points: the object's model when there is one, else the record's point cloud."""
    if obj.model_path is not None:
        import trimesh

        return np.asarray(trimesh.load(obj.model_path, process=False).vertices, dtype=np.float64)
    return np.asarray(record.points.points, dtype=np.float64)


def perturb(T: np.ndarray, center: np.ndarray, deg: float, cm: float, rng: np.random.Generator) -> np.ndarray:
    """Rotate by ``deg`` about a random axis through the object centre and shift by ``cm``."""
    import cv2

    axis = rng.normal(size=3)
    R, _ = cv2.Rodrigues(axis / np.linalg.norm(axis) * np.radians(deg))
    d = rng.normal(size=3)
    c = T[:3, :3] @ center + T[:3, 3]
    out = T.copy()
    out[:3, :3] = R @ T[:3, :3]
    out[:3, 3] = R @ (T[:3, 3] - c) + c + d / np.linalg.norm(d) * cm / 100.0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", type=int, default=2, help="synthetic objects")
    ap.add_argument("--frames", type=int, default=10, help="test frames per object")
    ap.add_argument("--ref-frames", type=int, default=40, help="reference frames per object")
    ap.add_argument("--size", type=int, default=256, help="side of the synthetic crops")
    ap.add_argument("--profile", default="quick", help="build profile: quick or default")
    ap.add_argument("--data", type=Path, default=None, help="existing synthetic dataset root (skips generation)")
    ap.add_argument("--store", type=Path, default=None,
                    help="record store (default: a temporary folder); the full variant's record of --profile and --seed "
                         "is reused where it is there, else built into it")
    ap.add_argument("--features", default="sift", help="classical correspondence source of pnp")
    ap.add_argument("--perturb-deg", type=float, default=15.0, help="rotation of the perturbed-GT refiner test")
    ap.add_argument("--perturb-cm", type=float, default=1.5, help="translation of the perturbed-GT refiner test")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import torch
    from rich.console import Console
    from rich.table import Table

    from pgpose import registry
    from pgpose.build import build_object
    from pgpose.data.onepose import find_objects, read_object
    from pgpose.data.synth import generate
    from pgpose.eval.metrics import pose_errors
    from pgpose.pose import cut, make_crop, mask_bbox, square_window
    from pgpose.record import RecordStore

    torch.set_num_threads(2)
    console = Console(stderr=True)
    tmp = tempfile.TemporaryDirectory(prefix="pgpose-bench-")
    data = args.data
    if data is None:
        data = Path(tmp.name) / "data"
        generate(data, n_objects=args.objects, seed=args.seed, frames_ref=args.ref_frames, frames_test=args.frames,
                 size=args.size, progress=False)
    store = RecordStore(args.store or Path(tmp.name) / "store")
    rng = np.random.default_rng(args.seed)
    rows: dict[str, list[tuple[float, bool]]] = {}
    fallbacks = 0
    n_frames = 0

    def add(name: str, seconds: float, ok: bool) -> None:
        rows.setdefault(name, []).append((seconds, ok))

    for folder in find_objects(data)[: args.objects]:
        obj = read_object(folder)
        t0 = time.perf_counter()
        # the full variant's record for this profile and seed: reused where the store has it, else built
        rec = build_object(obj, "full", store=store, seed=args.seed, profile=args.profile)
        console.print(f"{obj.name}: record {rec.path} ({time.perf_counter() - t0:.0f} s)")
        pts = model_points(obj, rec)
        center = np.asarray(rec.meta.box3d).mean(0)
        pnp = registry.build("initializer", "pnp", {"features": args.features})
        ret = registry.build("initializer", "retrieval")
        gs = registry.build("refiner", "gs")
        for c in (pnp, ret, gs):
            c.attach(rec)
        for seq in obj.tests:
            for f in seq.frames[: args.frames]:
                img, mask = f.image(), f.mask()
                bb = mask_bbox(mask)
                if bb is None:
                    continue
                n_frames += 1
                crop = make_crop(f.K, *square_window(bb, 0.15), 128)
                ci, cm = cut(img, crop), cut(mask, crop)

                def ok(T: np.ndarray | None, f=f, pts=pts, obj=obj) -> bool:
                    if T is None:
                        return False
                    return bool(pose_errors(T, f.T_cam_obj, pts, f.K, obj.diameter, obj.symmetric)["adds_0.1d"])

                for name, init in (("pnp", pnp), ("retrieval", ret)):
                    r = init.initialize(ci, crop.K, cm)
                    if name == "pnp" and r.fallback:
                        fallbacks += 1
                    add(f"{name}", r.seconds, ok(r.T_cam_obj))
                    if r.T_cam_obj is not None:
                        rr = gs.refine(ci, crop.K, cm, r.T_cam_obj)
                        add(f"{name} + gs", r.seconds + rr.seconds, ok(rr.T_cam_obj))
                Tp = perturb(f.T_cam_obj, center, args.perturb_deg, args.perturb_cm, rng)
                add(f"perturbed GT ({args.perturb_deg:g} deg, {args.perturb_cm:g} cm)", 0.0, ok(Tp))
                rr = gs.refine(ci, crop.K, cm, Tp)
                add("perturbed GT + gs", rr.seconds, ok(rr.T_cam_obj))

    table = Table(title=f"online stage: {n_frames} test frames, dataset masks, 128 px crops, profile {args.profile}")
    table.add_column("method")
    table.add_column("ADD(S)@0.1d %", justify="right")
    table.add_column("median s/frame", justify="right")
    table.add_column("frames", justify="right")
    for name, vals in rows.items():
        secs = [s for s, _ in vals]
        acc = 100.0 * sum(o for _, o in vals) / max(len(vals), 1)
        table.add_row(name, f"{acc:.1f}", f"{statistics.median(secs):.3f}", str(len(vals)))
    Console().print(table)
    console.print(f"pnp ({args.features}) fell back to retrieval on {fallbacks}/{n_frames} frames; "
                  "timings are wall-clock on this machine (noisy when it is shared)")
    tmp.cleanup()


if __name__ == "__main__":
    main()
