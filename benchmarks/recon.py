"""Reconstruction benchmark: vanilla 3DGS vs planar GS (default, without coplanarity, the paper's local planes).

On synthetic objects whose true mesh is known (``model_eval.ply``), every 8th reference frame is
held out of the build; on those views we measure masked PSNR, the median absolute depth error
(planar depth vs the ray-cast mesh, % of the diameter), the median signed depth error (the bias:
positive where the rendered surface lies behind the true one) and the mean normal angular error, plus
the Chamfer distance of the record's ``points.ply`` to the mesh surface (% of the diameter) with its
two halves (accuracy: the points' mean distance to the mesh; completeness: the mesh samples' mean
distance to the points, which counts faces no reference view saw, such as an object's underside), the
build time and the peak RSS of the build process (each build runs in its own subprocess).

    .venv/bin/python benchmarks/recon.py --objects 3 --profile default
    .venv/bin/python benchmarks/recon.py --objects 2 --shapes box,wedge --frames-ref 48 --seeds 3 --configs vanilla,pgs
    .venv/bin/python benchmarks/recon.py --objects 2 --shapes box,wedge --configs vanilla,pgs \
        --set pgs:representation.coplanarity_weight=10

``--set KEY=VALUE`` overrides a field in every build, ``--set CONFIG:KEY=VALUE`` in that config's
builds only (planar GS's fields, which vanilla lacks), so a changed planar GS is measured against
vanilla in one run.

With ``--seeds N`` every seed gets its own synthetic objects and builds; the table then gives each
object over the seeds, each seed's mean and the mean ± std over the seeds (the ratio to vanilla
taken per seed). Every (seed, object, config) result is kept in ``OUT/runs/``, so an interrupted
run started again continues where it stopped (a result is reused only for the same data, variant,
profile, seed, evaluation size, overrides and source code: any change to ``pgpose/`` or this script
builds again; builds with overrides are kept under their own names, beside those without).
With ``--data`` the seeds vary the builds only. ``OUT/figures/`` holds one picture per (seed,
object, config): held-out views beside their renders and the signed planar-depth error, to see
where on the object the error lies.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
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


#: Signed depth error (% of the diameter) at full colour in the figures.
FIGURE_LIMIT_PCT = 3.0
#: Held-out views shown per figure.
FIGURE_VIEWS = 6


def depth_figure(rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], title: str) -> np.ndarray:
    """One row per held-out view: reference image, render, signed planar-depth error (% of the diameter).

    Args:
        rows: ``(reference RGB, rendered RGB, signed error, valid mask)`` per view, (H, W[, 3]).
        title: the first row's label (object and config).
    """
    from pgpose.viz import colorize_signed, image_grid

    grid = []
    for i, (ref, rgb, err, valid) in enumerate(rows):
        e = err[valid]
        stats = f"median |e| {np.median(np.abs(e)):.2f} %, bias {np.median(e):+.2f} %" if e.size else "no valid pixel"
        label = f"{title}: " if i == 0 else ""
        grid.append((f"{label}view {i}: {stats}", [ref, rgb, colorize_signed(err, valid, FIGURE_LIMIT_PCT)]))
    grid.append((f"red: behind the true surface, blue: in front, full at {FIGURE_LIMIT_PCT:g} % of diameter", []))
    return image_grid(grid, tile=192)


def evaluate_one(obj_dir: str, variant: str, profile: str, seed: int, eval_size: int, overrides: list[str] = (),
                 figure: str | None = None) -> dict:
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
    fig_rows = []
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
        err = o["plane_depth"].numpy().astype(np.float64) - gt_d
        depth_err.append(err[valid])
        if figure and len(fig_rows) < FIGURE_VIEWS:
            fig_rows.append((ref_img, rgb.clip(0, 1), err / d * 100, valid))
        rn = o["normal"].numpy().astype(np.float64)
        rn /= np.linalg.norm(rn, axis=-1, keepdims=True).clip(1e-12)
        cos = np.clip((rn * gt_n).sum(-1), -1, 1)[valid]
        normal_err.append(np.degrees(np.arccos(cos)))
    if figure:
        from pgpose.viz import write_png

        write_png(figure, depth_figure(fig_rows, f"{obj.name}, {variant}"))
    samples, _ = trimesh.sample.sample_surface(mesh, 20000, seed=seed)
    return {
        "object": obj.name,
        "psnr_db": float(np.mean(psnr)),
        "depth_err_pct": float(np.median(np.abs(np.concatenate(depth_err))) / d * 100),
        "depth_bias_pct": float(np.median(np.concatenate(depth_err)) / d * 100),
        "normal_err_deg": float(np.mean(np.concatenate(normal_err))),
        "chamfer_pct": float(chamfer(pts, samples) / d * 100),
        "accuracy_pct": float(chamfer(pts, samples, symmetric=False) / d * 100),
        "completeness_pct": float(chamfer(samples, pts, symmetric=False) / d * 100),
        "points": int(len(pts)),
        "gaussians": int(g.num),
        "build_s": build_s,
        "peak_rss_mb": peak_rss_mb(),
    }


COLUMNS = ["psnr_db", "depth_err_pct", "depth_bias_pct", "normal_err_deg", "chamfer_pct", "accuracy_pct",
           "completeness_pct", "build_s", "peak_rss_mb"]


def _mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and (population) standard deviation; std 0 for a single value."""
    v = np.asarray(values, np.float64)
    return float(v.mean()), float(v.std()) if len(v) > 1 else 0.0


def summarise(rows: list[dict], configs: list[str]) -> list[dict]:
    """Table rows of the benchmark: each object and config over the seeds, then per-seed means and their mean.

    Args:
        rows: one dict per (seed, object, config) with ``seed``, ``object``, ``config`` and the
            :data:`COLUMNS`.
        configs: the configs in table order (``vanilla`` among them for the ratio column).

    Returns:
        Dicts with ``object`` (an object name, ``mean seed S`` or ``mean``), ``config``, ``n`` (the
        number of seeds the row is over) and for each column ``(mean, std)`` over the seeds (std 0
        with one seed), plus ``vs_vanilla``:
        ``(mean, std)`` of the config's median depth error over vanilla's, the ratio taken per
        seed on the objects' means (NaN without vanilla rows).
    """
    seeds = sorted({r["seed"] for r in rows})
    objects = list(dict.fromkeys(r["object"] for r in rows))

    def per_seed_mean(seed: int, config: str, col: str) -> float | None:
        vals = [r[col] for r in rows if r["seed"] == seed and r["config"] == config]
        return float(np.mean(vals)) if vals else None

    out = []
    for o in objects:
        for name in configs:
            rs = [r for r in rows if r["object"] == o and r["config"] == name]
            if not rs:
                continue
            van = {r["seed"]: r["depth_err_pct"] for r in rows if r["object"] == o and r["config"] == "vanilla"}
            ratios = [r["depth_err_pct"] / van[r["seed"]] for r in rs if r["seed"] in van]
            out.append({"object": o, "config": name, "n": len(rs), **{c: _mean_std([r[c] for r in rs]) for c in COLUMNS},
                        "vs_vanilla": _mean_std(ratios) if ratios else (float("nan"), 0.0)})
    groups = [(f"mean seed {s}", [s]) for s in seeds] if len(seeds) > 1 else []
    means = {(s, name, c): per_seed_mean(s, name, c) for s in seeds for name in {*configs, "vanilla"} for c in COLUMNS}
    for label, sel in [*groups, ("mean", seeds)]:
        for name in configs:
            run = [s for s in sel if means[s, name, "depth_err_pct"] is not None]
            if not run:
                continue
            ratios = [means[s, name, "depth_err_pct"] / means[s, "vanilla", "depth_err_pct"] for s in run
                      if means[s, "vanilla", "depth_err_pct"]]
            out.append({"object": label, "config": name, "n": len(run),
                        **{c: _mean_std([means[s, name, c] for s in run]) for c in COLUMNS},
                        "vs_vanilla": _mean_std(ratios) if ratios else (float("nan"), 0.0)})
    return out


def _fmt(ms: tuple[float, float], spread: bool, suffix: str = "") -> str:
    m, s = ms
    if math.isnan(m):
        return "–"
    return f"{m:.3g}{suffix} ± {s:.2g}{suffix}" if spread else f"{m:.3g}{suffix}"


def config_overrides(sets: list[str], configs: list[str]) -> dict[str, list[str]]:
    """The ``--set`` overrides of each config: ``KEY=VALUE`` applies to every config, ``CONFIG:KEY=VALUE``
    to that config only (a planar-GS field, say, which vanilla does not have).

    Raises:
        ValueError: an override without ``=``, or one for a config that is not run.
    """
    out: dict[str, list[str]] = {name: [] for name in configs}
    for ov in sets:
        key, eq, value = ov.partition("=")
        if not eq:
            raise ValueError(f"--set {ov!r}: expected [CONFIG:]KEY=VALUE")
        target, colon, key = key.rpartition(":")
        if not colon:
            for name in configs:
                out[name].append(ov)
        elif target in out:
            out[target].append(f"{key}={value}")
        else:
            raise ValueError(f"--set {ov!r}: config {target!r} is not among the configs run ({', '.join(configs)})")
    return out


def run_stem(seed: int, obj: str, config: str, overrides: list[str]) -> str:
    """File stem of one (seed, object, config) result and figure; builds with overrides get a digest of
    them, so that runs with and without overrides keep their results side by side in one ``OUT``."""
    import hashlib

    stem = f"seed{seed}-{obj}-{config}"
    if overrides:
        stem += "-" + hashlib.sha256(json.dumps(overrides).encode()).hexdigest()[:8]
    return stem


def source_fingerprint() -> str:
    """A hash of the package's Python sources and this script: a saved result or dataset is reused
    only by the code that made it."""
    import hashlib

    import pgpose

    h = hashlib.sha256()
    root = Path(pgpose.__file__).resolve().parent
    for f in [*sorted(root.rglob("*.py")), Path(__file__).resolve()]:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _generated(data: Path, objects: int, seed: int, frames_ref: int, size: int, shapes: str, code: str) -> Path:
    """The synthetic dataset of one seed under ``data``, generated unless a complete one is there."""
    from pgpose.data.synth import generate
    from pgpose.record.atomic import atomic_write_text

    stamp = json.dumps({"objects": objects, "seed": seed, "frames_ref": frames_ref, "size": size, "shapes": shapes,
                        "code": code})
    done = data / ".complete"
    if not (done.exists() and done.read_text() == stamp):
        generate(data, objects, seed, frames_ref, 4, size, shapes=shapes.split(",")[:objects], progress=True)
        atomic_write_text(done, stamp)
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", type=int, default=3, help="number of synthetic objects")
    ap.add_argument("--shapes", default="box,bracket,wedge", help="shape families (planar-dominant by default)")
    ap.add_argument("--frames-ref", type=int, default=60)
    ap.add_argument("--size", type=int, default=256, help="crop size of the synthetic data")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--seed", type=int, default=0, help="seed of the synthetic data and the builds (the first of --seeds)")
    ap.add_argument("--seeds", type=int, default=1,
                    help="repeat with seeds SEED..SEED+N-1, each on its own synthetic data; the table gives mean ± std "
                         "over the seeds and each seed's mean")
    ap.add_argument("--eval-size", type=int, default=128)
    ap.add_argument("--configs", default=",".join(CONFIGS), help="subset of " + ",".join(CONFIGS))
    ap.add_argument("--data", type=Path, default=None, help="existing synthetic dataset root (else generated per seed)")
    ap.add_argument("--out", type=Path, default=Path("runs/bench-recon"))
    ap.add_argument("--set", action="append", default=[], metavar="[CONFIG:]KEY=VALUE",
                    help="config override (repeatable) applied to every build, or with CONFIG: to that config's only, "
                         "e.g. pgs:representation.coplanarity_weight=10 (vanilla has no such field)")
    ap.add_argument("--one", nargs=2, metavar=("OBJ_DIR", "VARIANT"), help=argparse.SUPPRESS)
    ap.add_argument("--figure", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        print(json.dumps(evaluate_one(a.one[0], a.one[1], a.profile, a.seed, a.eval_size, a.set, a.figure)))
        return

    from rich.console import Console
    from rich.table import Table

    from pgpose.data.onepose import find_objects
    from pgpose.record.atomic import atomic_write_text

    configs = a.configs.split(",")
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        ap.error(f"unknown config(s) {', '.join(unknown)}; known: {', '.join(CONFIGS)}")
    if a.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {a.seeds}")
    try:
        overrides = config_overrides(a.set, configs)
    except ValueError as e:
        ap.error(str(e))
    seeds = list(range(a.seed, a.seed + a.seeds))
    done_dir = a.out / "runs"  # one JSON per (seed, object, config): an interrupted run resumes from them
    done_dir.mkdir(parents=True, exist_ok=True)
    code = source_fingerprint()
    rows = []
    console = Console()
    if not console.is_terminal:  # a log file: the whole table rather than 80 squeezed columns
        console.width = 220
    for seed in seeds:
        data = a.data or _generated(a.out / f"data-seed{seed}", a.objects, seed, a.frames_ref, a.size, a.shapes, code)
        for obj_dir in find_objects(data)[: a.objects]:
            for name in configs:
                key = {"data": str(Path(data).resolve()), "object": obj_dir.name, "variant": CONFIGS[name],
                       "profile": a.profile, "seed": seed, "eval_size": a.eval_size, "set": overrides[name], "code": code}
                stem = run_stem(seed, obj_dir.name, name, overrides[name])
                path = done_dir / f"{stem}.json"
                saved = json.loads(path.read_text()) if path.exists() else None
                if saved is not None and saved.get("key") == key:
                    console.print(f"seed {seed}: {obj_dir.name} with {name}: done before ({path})")
                    r = saved["result"]
                else:
                    console.print(f"seed {seed}: building {obj_dir.name} with {name} ...")
                    r = run_json_subprocess([__file__, "--one", str(obj_dir), CONFIGS[name], "--profile", a.profile,
                                             "--seed", str(seed), "--eval-size", str(a.eval_size),
                                             "--figure", str(a.out / "figures" / f"{stem}.png"),
                                             *(f"--set={ov}" for ov in overrides[name])])
                    atomic_write_text(path, json.dumps({"key": key, "result": r}, indent=2))
                rows.append({"seed": seed, "config": name, **r})
    spread = len(seeds) > 1
    title = (f"reconstruction ({a.profile} profile, {a.frames_ref} reference frames, held out every {HOLDOUT_EVERY}th, "
             f"seed{'s' if spread else ''} {', '.join(map(str, seeds))}{'; mean ± std over the seeds' if spread else ''}"
             f"{'; --set ' + ' '.join(a.set) if a.set else ''})")
    table = Table(title=title)
    header = ["object", "config", *COLUMNS, "vs vanilla (depth err)"]
    for c in header:
        table.add_column(c)
    md_rows = []
    for s in summarise(rows, configs):
        cells = [_fmt(s[c], s["n"] > 1) for c in COLUMNS] + [_fmt(s["vs_vanilla"], s["n"] > 1, "x")]
        table.add_row(s["object"], s["config"], *cells)
        md_rows.append([s["object"], s["config"], *cells])
    console.print(table)
    write_results(a.out, "recon", rows, markdown_table(header, md_rows))
    console.print(f"results in {a.out}/recon.{{json,csv,md}}")


if __name__ == "__main__":
    main()
