"""Reconstruction benchmark: vanilla 3DGS vs planar GS (default, without coplanarity, the paper's local planes).

On synthetic objects whose true mesh is known (``model_eval.ply``), every 8th reference frame is
held out of the build; on those views we measure masked PSNR, the median absolute depth error
(planar depth vs the ray-cast mesh, % of the diameter), the median signed depth error (the bias:
positive where the rendered surface lies behind the true one) and the mean normal angular error, plus
the Chamfer distance of the record's ``points.ply`` to the mesh surface (% of the diameter), the
build time and the peak RSS of the build process (each build runs in its own subprocess).

    .venv/bin/python benchmarks/recon.py --objects 3 --profile default
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import markdown_table, peak_rss_mb, run_json_subprocess, write_results  # noqa: E402

CONFIGS = {"vanilla": "no-planar", "pgs": "full", "pgs-no-coplanarity": "no-coplanarity", "pgs-local-planes": "local-planes"}
#: The online-stage build stages are not measured here: keep them minimal.
SKIP_STAGES = ["templates.count=4", "templates.size=32", "corrnet.size=32", "corrnet.width=4", "corrnet.bank_views=4",
               "corrnet.pool_size=4", "corrnet.iterations=1", "corrnet.batch_size=2", "corrnet.val_views=2"]
HOLDOUT_EVERY = 8


def ground_truth(mesh, K: np.ndarray, T: np.ndarray, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Z-depth (H, W) (0 = miss) and camera-frame normals (H, W, 3) of the mesh by ray casting."""
    v, u = np.mgrid[0:h, 0:w]
    pix = np.stack([u.ravel() + 0.5, v.ravel() + 0.5, np.ones(u.size)], 1)
    dirs_cam = pix @ np.linalg.inv(K).T
    R, t = T[:3, :3], T[:3, 3]
    origin = -R.T @ t
    dirs = dirs_cam @ R  # camera -> object frame
    locs, ray_idx, tri = mesh.ray.intersects_location(np.repeat(origin[None], len(dirs), 0), dirs, multiple_hits=False)
    depth = np.zeros(h * w)
    normal = np.zeros((h * w, 3))
    pc = locs @ R.T + t
    depth[ray_idx] = pc[:, 2]
    n = mesh.face_normals[tri] @ R.T
    n = np.where((n * pc).sum(1, keepdims=True) > 0, -n, n)
    normal[ray_idx] = n
    return depth.reshape(h, w), normal.reshape(h, w, 3)


def evaluate_one(obj_dir: str, variant: str, profile: str, seed: int, eval_size: int, overrides: list[str] = ()) -> dict:
    import torch
    import trimesh

    from pgpose.build import build_object
    from pgpose.data.onepose import read_object
    from pgpose.record import RecordStore
    from pgpose.render import rasterize
    from pgpose.representations.pointcloud import chamfer
    from pgpose.types import Camera

    torch.set_num_threads(2)
    obj = read_object(obj_dir)
    ref = obj.reference
    train = [f for i, f in enumerate(ref.frames) if i % HOLDOUT_EVERY != 0]
    held = [f for i, f in enumerate(ref.frames) if i % HOLDOUT_EVERY == 0]
    sub = dataclasses.replace(obj, sequences=[dataclasses.replace(ref, frames=train), *obj.tests])
    with tempfile.TemporaryDirectory() as store:
        t0 = time.perf_counter()
        rec = build_object(sub, variant, store=RecordStore(store), seed=seed, profile=profile, overrides=[*SKIP_STAGES, *overrides])
        build_s = time.perf_counter() - t0 - sum(rec.meta.timings.get(k, 0.0) for k in ("templates", "corrnet"))
        g = rec.gaussians
        pts = rec.points.points
    mesh = trimesh.load(obj.model_path, force="mesh")
    d = obj.diameter
    psnr, depth_err, normal_err = [], [], []  # depth_err: signed, rendered - true
    for f in held:
        img = f.image()
        h, w = img.shape[:2]
        cam = Camera(f.K, w, h).scaled(eval_size / max(h, w))
        import cv2

        ref_img = cv2.resize(img, (cam.width, cam.height), interpolation=cv2.INTER_AREA).astype(np.float64) / 255
        ref_mask = cv2.resize(f.mask().astype(np.float32), (cam.width, cam.height), interpolation=cv2.INTER_AREA) > 0.5
        with torch.no_grad():
            o = rasterize(g.means, g.quats, g.scales, g.opacities, g.sh, torch.tensor(cam.K, dtype=torch.float32),
                          torch.tensor(f.T_cam_obj, dtype=torch.float32), cam.width, cam.height)
        rgb = o["rgb"].numpy().astype(np.float64)
        mse = ((rgb - ref_img) ** 2)[ref_mask].mean()
        psnr.append(10 * np.log10(1.0 / max(mse, 1e-12)))
        gt_d, gt_n = ground_truth(mesh, cam.K, f.T_cam_obj, cam.width, cam.height)
        valid = (gt_d > 0) & (o["alpha"].numpy() > 0.5) & ref_mask
        pd = o["plane_depth"].numpy().astype(np.float64)
        depth_err.append((pd - gt_d)[valid])
        rn = o["normal"].numpy().astype(np.float64)
        rn /= np.linalg.norm(rn, axis=-1, keepdims=True).clip(1e-12)
        cos = np.clip((rn * gt_n).sum(-1), -1, 1)[valid]
        normal_err.append(np.degrees(np.arccos(cos)))
    samples, _ = trimesh.sample.sample_surface(mesh, 20000, seed=seed)
    return {
        "object": obj.name,
        "psnr_db": float(np.mean(psnr)),
        "depth_err_pct": float(np.median(np.abs(np.concatenate(depth_err))) / d * 100),
        "depth_bias_pct": float(np.median(np.concatenate(depth_err)) / d * 100),
        "normal_err_deg": float(np.mean(np.concatenate(normal_err))),
        "chamfer_pct": float(chamfer(pts, samples) / d * 100),
        "points": int(len(pts)),
        "gaussians": int(g.num),
        "build_s": build_s,
        "peak_rss_mb": peak_rss_mb(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", type=int, default=3, help="number of synthetic objects")
    ap.add_argument("--shapes", default="box,bracket,wedge", help="shape families (planar-dominant by default)")
    ap.add_argument("--frames-ref", type=int, default=60)
    ap.add_argument("--size", type=int, default=256, help="crop size of the synthetic data")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-size", type=int, default=128)
    ap.add_argument("--configs", default=",".join(CONFIGS), help="subset of " + ",".join(CONFIGS))
    ap.add_argument("--data", type=Path, default=None, help="existing synthetic dataset root (else generated)")
    ap.add_argument("--out", type=Path, default=Path("runs/bench-recon"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override applied to every build (repeatable), e.g. representation.normal_weight=0.1")
    ap.add_argument("--one", nargs=2, metavar=("OBJ_DIR", "VARIANT"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        print(json.dumps(evaluate_one(a.one[0], a.one[1], a.profile, a.seed, a.eval_size, a.set)))
        return

    from rich.console import Console
    from rich.table import Table

    from pgpose.data.onepose import find_objects
    from pgpose.data.synth import generate

    data = a.data
    if data is None:
        data = a.out / "data"
        generate(data, a.objects, a.seed, a.frames_ref, 4, a.size, shapes=a.shapes.split(",")[: a.objects], progress=True)
    rows = []
    console = Console()
    for obj_dir in find_objects(data)[: a.objects]:
        for name in a.configs.split(","):
            console.print(f"building {obj_dir.name} with {name} ...")
            r = run_json_subprocess([__file__, "--one", str(obj_dir), CONFIGS[name], "--profile", a.profile,
                                     "--seed", str(a.seed), "--eval-size", str(a.eval_size),
                                     *(f"--set={ov}" for ov in a.set)])
            rows.append({"config": name, **r})
    cols = ["psnr_db", "depth_err_pct", "depth_bias_pct", "normal_err_deg", "chamfer_pct", "build_s", "peak_rss_mb"]
    table = Table(title=f"reconstruction ({a.profile} profile, {a.frames_ref} reference frames, held out every {HOLDOUT_EVERY}th)")
    for c in ["object", "config", *cols, "vs vanilla (depth err)"]:
        table.add_column(c)
    md_rows = []
    objs = list(dict.fromkeys(r["object"] for r in rows))
    for o in [*objs, "mean"]:
        sel = [r for r in rows if r["object"] == o] if o != "mean" else None
        for name in a.configs.split(","):
            rs = [r for r in (sel if sel is not None else rows) if r["config"] == name]
            vals = [float(np.mean([r[c] for r in rs])) for c in cols]
            van = [r for r in (sel if sel is not None else rows) if r["config"] == "vanilla"]
            ratio = vals[1] / np.mean([r["depth_err_pct"] for r in van]) if van else float("nan")
            table.add_row(o, name, *(f"{v:.3g}" for v in vals), f"{ratio:.2f}x")
            md_rows.append([o, name, *vals, ratio])
    console.print(table)
    write_results(a.out, "recon", rows, markdown_table(["object", "config", *cols, "depth err vs vanilla"], md_rows))
    console.print(f"results in {a.out}/recon.{{json,csv,md}}")


if __name__ == "__main__":
    main()
