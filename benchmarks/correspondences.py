"""Correspondence benchmark: PnP initial poses from classical features vs the learned CorrNet.

For synthetic objects (test sequences lit differently from the reference, photo backgrounds,
occluders) it builds records (``--profile``, ``--store``), then for every test frame solves
PnP-RANSAC + LM from each correspondence source and reports ADD(S)@0.1d (ADD-S for symmetric
objects; ``learned+fit`` is the learned PnP pose with the ``pnp`` initialiser's translation fit
to the dataset mask's silhouette, ``learned+contour`` that pose then fitted to the
correspondences and the mask's outline together, as the initialiser does), median inliers, training and inference time, the learned
mask IoU against the dataset masks, and localisation success (bbox IoU >= 0.5 against the
projected-box bbox) on the full camera frames.

Classical sources: ``pgpose.correspondences.classical`` when it is registered, else reference
frames' SIFT/AKAZE keypoints lifted to 3D through the record's planar depth renders.

Usage::

    python benchmarks/correspondences.py --data DIR --store STORE [--generate box,bottle,mug]
        [--profile quick] [--set corrnet.iterations=600] [--retrain] [--frames 30]
        [--save-weights DIR | --weights DIR]   # keep / re-evaluate trained weights
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import full_record  # noqa: E402


def solve_pnp(pts2d: np.ndarray, pts3d: np.ndarray, K: np.ndarray, thresh: float) -> tuple[np.ndarray | None, int]:
    """PnP-RANSAC + LM on the inliers; ``(T (4, 4) or None, inliers)``.

    Uses the ``pnp`` initialiser's solver (:func:`pgpose.initializers.solve.solve_pnp`) when it
    exists, else OpenCV directly (SQPnP inside RANSAC, then LM).
    """
    if len(pts2d) < 6:
        return None, 0
    try:
        from pgpose.initializers.solve import solve_pnp as shared
    except ImportError:
        shared = None
    if shared is not None:
        sol = shared(pts2d, pts3d, K, threshold_px=thresh)
        return sol.T_cam_obj, int(np.sum(sol.inliers))
    cv2.setRNGSeed(0)
    ok, rvec, tvec, inl = cv2.solvePnPRansac(pts3d.astype(np.float64), pts2d.astype(np.float64), K, None,
                                             reprojectionError=thresh, iterationsCount=1000, confidence=0.999,
                                             flags=cv2.SOLVEPNP_SQPNP)
    if not ok or inl is None or len(inl) < 6:
        return None, 0 if inl is None else len(inl)
    i = inl[:, 0]
    rvec, tvec = cv2.solvePnPRefineLM(pts3d[i].astype(np.float64), pts2d[i].astype(np.float64), K, None, rvec, tvec)
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec[:, 0]
    return T, len(i)


class LiftedFeatures:
    """Reference-frame keypoints lifted to 3D with the record's planar depth (classical baseline)."""

    def __init__(self, name: str, record, obj, n_views: int = 30) -> None:
        from pgpose import registry
        from pgpose.features.matching import match_descriptors
        from pgpose.render import rasterize
        from pgpose.representations.keyframes import fps_views

        self.match = match_descriptors
        self.ext = registry.build("feature", name)
        frames = obj.reference.frames
        idx = fps_views(np.stack([f.T_cam_obj for f in frames]), n_views)
        g = record.gaussians
        xyz, descs = [], []
        for i in idx:
            f = frames[i]
            img, msk = f.image(), f.mask()
            kp = self.ext.extract(img, msk)
            if len(kp) == 0:
                continue
            H, W = img.shape[:2]
            s = 256 / max(H, W)
            Ks = f.K.copy()
            Ks[:2] *= s
            with torch.no_grad():
                out = rasterize(g.means, g.unit_quats, g.scales, g.opacities, g.sh, torch.tensor(Ks, dtype=torch.float32),
                                torch.tensor(f.T_cam_obj, dtype=torch.float32), round(W * s), round(H * s))
            depth = out["plane_depth"].numpy()
            uv = kp.xy * s
            jj = np.clip(uv[:, 0].astype(int), 0, depth.shape[1] - 1)
            ii = np.clip(uv[:, 1].astype(int), 0, depth.shape[0] - 1)
            z = depth[ii, jj]
            ok = z > 0
            rays = np.concatenate([kp.xy[ok], np.ones((ok.sum(), 1))], 1) @ np.linalg.inv(f.K).T
            cam = rays * z[ok, None]
            xyz.append((cam - f.T_cam_obj[:3, 3]) @ f.T_cam_obj[:3, :3])
            descs.append(kp.desc[ok])
        self.xyz = np.concatenate(xyz) if xyz else np.zeros((0, 3))
        self.desc = np.concatenate(descs) if descs else np.zeros((0, 1), np.float32)

    def correspond(self, image, K, mask=None):
        kp = self.ext.extract(image, mask)
        if len(kp) < 2 or len(self.desc) < 2:
            return np.zeros((0, 2)), np.zeros((0, 3))
        pairs, _ = self.match(kp.desc, self.desc, binary=kp.binary)
        return kp.xy[pairs[:, 0]].astype(np.float64), self.xyz[pairs[:, 1]]


def classical_source(name: str, record, obj):
    """The other engineer's registered classical source if present, else :class:`LiftedFeatures`."""
    from pgpose import registry

    for cand in (f"classical-{name}", name):
        if registry.has("correspondence", cand):
            src = registry.build("correspondence", cand)
            src.attach(record)

            def run(image, K, mask=None, src=src):
                c = src.correspond(image, K, mask)
                return c.pts2d, c.pts3d
            return run
    return LiftedFeatures(name, record, obj).correspond


def bbox_iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / max(union, 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="synthetic dataset root (generated when --generate is given)")
    ap.add_argument("--store", required=True, help="record store")
    ap.add_argument("--generate", default="", help="comma-separated families to generate into --data first")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--set", action="append", default=[], help="build overrides, e.g. corrnet.iterations=600")
    ap.add_argument("--retrain", action="store_true", help="train CorrNet here (with --set corrnet.*) on the record's "
                    "Gaussians instead of using the record's corrnet.pt")
    ap.add_argument("--frames", type=int, default=30, help="test frames per object")
    ap.add_argument("--sources", default="sift,akaze,learned")
    ap.add_argument("--thresh", type=float, default=24.0, help="RANSAC reprojection threshold, query-crop pixels "
                    "(24 = 3 CorrNet output pixels on a 512 crop)")
    ap.add_argument("--json", default="", help="write per-object results here")
    ap.add_argument("--weights", default="", help="folder of saved <object>.pt weights to evaluate (no training)")
    ap.add_argument("--save-weights", default="", help="with --retrain: folder to save each object's corrnet.pt in")
    args = ap.parse_args()

    import trimesh

    from pgpose.build import apply_profile, build_object
    from pgpose.correspondences.learned import (
        CorrNetConfig,
        CorrNetModel,
        LearnedCorrespondences,
        LearnedSegmenter,
    )
    from pgpose.correspondences.learned.train import train_corrnet
    from pgpose.data.onepose import find_objects, model_path, read_object
    from pgpose.eval.metrics import pose_errors
    from pgpose.record import RecordStore

    if args.generate:
        from pgpose.data.synth import generate
        generate(args.data, n_objects=len(args.generate.split(",")), seed=args.seed, shapes=args.generate.split(","),
                 progress=False)
    store = RecordStore(args.store)
    corr_over = [o for o in args.set if o.startswith("corrnet.")]
    rows = []
    for path in find_objects(args.data):
        obj = read_object(path)
        existing = store.keys(obj.name) if obj.name in store.objects() else []
        # retraining needs only the Gaussians: the full record built without the corrnet overrides,
        # else any planar one (never a vanilla record of an ablation row)
        base = full_record(store, obj.name, args.profile, [o for o in args.set if not o.startswith("corrnet.")],
                           args.seed)
        usable = [base] if base is not None else [k for k in existing if k.startswith("pgs-")]
        if (args.retrain or args.weights) and usable:
            record = store.load(obj.name, usable[0])
            print(f"[{obj.name}] network trained on the Gaussians of record {usable[0]}", flush=True)
        else:
            t0 = time.perf_counter()
            record = build_object(obj, "full", store=store, seed=args.seed, profile=args.profile, overrides=args.set)
            print(f"[{obj.name}] built in {time.perf_counter() - t0:.0f}s", flush=True)
        if args.weights:
            weights = torch.load(Path(args.weights) / f"{obj.name}.pt", weights_only=True)
            model = CorrNetModel(weights)
            stats = {"iterations": 0, "loop_seconds": 0.0, "iterations_per_second": 0.0, "seconds": 0.0, "val_mask_iou": float("nan")}
        elif args.retrain:
            _, cfgs = apply_profile("full", args.profile, corr_over)
            cfg: CorrNetConfig = cfgs["corrnet"]
            poses = np.stack([f.T_cam_obj for f in obj.reference.frames])
            def show(step: int, total: int, logs: dict, name: str = obj.name) -> None:
                if step % 50 == 0 or step == total:
                    print(f"[{name}] corrnet {step}/{total} {logs}", flush=True)

            refs = None
            if cfg.reference_crops > 0:  # as the build trains it: crops of the real reference frames join the bank
                from pgpose.build import segment_references
                from pgpose.correspondences.learned.stage import reference_inputs
                variant = apply_profile("full", args.profile, args.set)[0]
                refs = reference_inputs(obj, segment_references(obj, variant))
            weights, stats = train_corrnet(record.gaussians, obj.box3d, poses, obj.symmetric, cfg, args.seed, show,
                                           references=refs)
            model = CorrNetModel(weights)
            if args.save_weights:
                Path(args.save_weights).mkdir(parents=True, exist_ok=True)
                torch.save(weights, Path(args.save_weights) / f"{obj.name}.pt")
        else:
            model = CorrNetModel.from_record(record)
            stats = record.extra("corrnet.json")
        print(f"[{obj.name}] corrnet: {stats['iterations']} it in {stats['loop_seconds']:.0f}s "
              f"({stats['iterations_per_second']:.2f} it/s), total {stats['seconds']:.0f}s, val IoU {stats['val_mask_iou']:.3f}",
              flush=True)
        learned = LearnedCorrespondences()
        learned.model = model
        seg = LearnedSegmenter()
        seg.model = model
        sources = {}
        for name in args.sources.split(","):
            if name == "learned":
                def run_learned(im, K, m=None, src=learned):
                    c = src.correspond(im, K, m)
                    return c.pts2d, c.pts3d
                sources[name] = run_learned
            else:
                sources[name] = classical_source(name, record, obj)
        mp = model_path(obj.path)
        pts = np.asarray(trimesh.load(mp, process=False).vertices if mp is not None else record.points.points, np.float64)
        fit = None
        if "learned" in sources:  # the pnp initialiser's translation fit on top of the learned PnP pose
            from pgpose.initializers.contour import fit_contour
            from pgpose.initializers.verify import SilhouetteScorer
            fit = SilhouetteScorer(128)
            fit.attach(record.gaussians)
        res = {n: {"ok": [], "inl": [], "sec": []} for n in [*sources, *(["learned+fit", "learned+contour"] if fit else [])]}
        ious, loc = [], []
        frames = [f for s in obj.tests for f in s.frames]
        frames = [frames[i] for i in np.unique(np.linspace(0, len(frames) - 1, args.frames).round().astype(int))]
        for f in frames:
            img, msk = f.image(), f.mask()
            for n, src in sources.items():
                t0 = time.perf_counter()
                p2, p3 = src(img, f.K, msk if n != "learned" else None)
                T, inl = solve_pnp(p2, p3, f.K, args.thresh)
                res[n]["sec"].append(time.perf_counter() - t0)
                ok = T is not None and bool(pose_errors(T, f.T_cam_obj, pts, f.K, obj.diameter, obj.symmetric)["adds_0.1d"])
                res[n]["ok"].append(ok)
                res[n]["inl"].append(inl)
                if n == "learned" and fit is not None:
                    if T is not None:
                        T = fit.fit_translation(T, f.K, msk, record.center)[0]
                    res["learned+fit"]["sec"].append(time.perf_counter() - t0)
                    res["learned+fit"]["ok"].append(T is not None and bool(
                        pose_errors(T, f.T_cam_obj, pts, f.K, obj.diameter, obj.symmetric)["adds_0.1d"]))
                    res["learned+fit"]["inl"].append(inl)
                    if T is not None:  # then the initialiser's joint fit to the points and the mask's outline
                        T = fit_contour(T, f.K, msk, fit, p2, p3, contour_weight=3.0, rounds=5,
                                        center=record.center, alpha_threshold=0.7)
                    res["learned+contour"]["sec"].append(time.perf_counter() - t0)
                    res["learned+contour"]["ok"].append(T is not None and bool(
                        pose_errors(T, f.T_cam_obj, pts, f.K, obj.diameter, obj.symmetric)["adds_0.1d"]))
                    res["learned+contour"]["inl"].append(inl)
            pm, _ = seg.segment(img)
            ious.append(float((pm & msk).sum() / max((pm | msk).sum(), 1)))
            full = f.full_image()
            seq = next(s for s in obj.tests if f in s.frames)
            if full is not None and seq.full_K is not None:
                uvw = (obj.box3d @ f.T_cam_obj[:3, :3].T + f.T_cam_obj[:3, 3]) @ seq.full_K.T
                uv = uvw[:, :2] / uvw[:, 2:]
                gt = (*uv.min(0), *uv.max(0))
                box, _ = seg.localize(full, seq.full_K)
                loc.append(bbox_iou(box, gt) >= 0.5)
        row = {"object": obj.name, "symmetric": obj.symmetric, "train_s": stats["seconds"], "mask_iou": float(np.mean(ious)),
               "loc": float(np.mean(loc)) if loc else float("nan"), "stats": stats}
        for n, r in res.items():
            row[n] = {"adds": float(np.mean(r["ok"])), "inliers": float(statistics.median(r["inl"])),
                      "sec": float(np.median(r["sec"]))}
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "stats"}), flush=True)

    names = [*sources, *(["learned+fit", "learned+contour"] if "learned" in sources else [])]
    head = f"{'object':10s}" + "".join(f" | {n + ' ADD(S)':>13s} {'inl':>5s} {'s/crop':>6s}" for n in names)
    head += f" | {'train s':>7s} {'mIoU':>5s} {'loc':>5s}"
    print("\n" + head + "\n" + "-" * len(head))
    for r in rows + [{"object": "average", **{n: {k: float(np.mean([x[n][k] for x in rows])) for k in ("adds", "inliers", "sec")}
                                               for n in names},
                      **{k: float(np.mean([x[k] for x in rows])) for k in ("train_s", "mask_iou", "loc")}}]:
        line = f"{r['object'][:10]:10s}" + "".join(f" | {100 * r[n]['adds']:12.1f}% {r[n]['inliers']:5.0f} {r[n]['sec']:6.3f}"
                                                  for n in names)
        print(line + f" | {r['train_s']:7.0f} {r['mask_iou']:5.3f} {100 * r['loc']:4.0f}%")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
