"""What the query masks cost the poses: each test frame posed with three masks, side by side.

For every object of a dataset whose test frames have poses, a model mesh and masks, each frame
is posed by the ``full`` pipeline three ways:

* ``learned``: the record's learned segmenter, as ``pgpose pose`` runs it (localisation, crop
  mask, the initial-pose mask and the mask rounds);
* ``visible``: the dataset's own mask of the frame (what the object shows past its occluders);
* ``whole``: the object's whole silhouette at the true pose (its mesh filled, occluded parts
  included): an *amodal* oracle, what no segmenter of the visible image can know for sure.

The gap between ``learned`` and ``visible`` is what segmentation loses; between ``visible`` and
``whole``, what occlusion costs the outline fit and the refiner. Each row gives the refined and
initial ADD(S)@0.1d, and the frames are split by how much of the whole silhouette the visible
mask lacks (``--occluded``).

Usage::

    python benchmarks/mask_oracle.py --data DIR --store STORE [--masks learned,visible,whole]
        [--frames 0] [--occluded 0.05] [--profile default] [--set KEY=VAL ...] [--out OUT]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import full_records, markdown_table, print_table, write_results  # noqa: E402

#: Mask sources the benchmark compares.
MASKS = ("learned", "visible", "whole")


def whole_silhouette(vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, T: np.ndarray,
                     shape: tuple[int, int], supersample: int = 4) -> np.ndarray:
    """The silhouette of a mesh at a pose, every triangle filled (nothing occludes it).

    Args:
        vertices: (V, 3) object-frame vertices.
        faces: (F, 3) vertex indices of the triangles.
        K: (3, 3) intrinsics of the image.
        T: (4, 4) object-to-camera pose.
        shape: ``(H, W)`` of the image.
        supersample: triangles are filled at this many times the resolution and averaged down
            (a pixel is object where more than half of it is covered).

    Returns:
        (H, W) bool mask.
    """
    H, W = shape
    s = int(supersample)
    pc = np.asarray(vertices, np.float64) @ np.asarray(T, np.float64)[:3, :3].T + np.asarray(T, np.float64)[:3, 3]
    if (pc[:, 2] <= 0).any():
        raise ValueError("whole_silhouette: the mesh reaches behind the camera")
    uv = pc @ np.asarray(K, np.float64).T
    uv = uv[:, :2] / uv[:, 2:]
    big = np.zeros((H * s, W * s), np.uint8)
    # pixel centres at (i + 0.5) / s of the supersampled grid's pixel i, continuous convention
    tris = np.round(uv[np.asarray(faces)] * s - 0.5).astype(np.int32)
    for tri in tris:
        cv2.fillConvexPoly(big, tri, 1)
    small = cv2.resize(big.astype(np.float32), (W, H), interpolation=cv2.INTER_AREA)
    return small > 0.5


def hidden_share(visible: np.ndarray, whole: np.ndarray) -> float:
    """Share of the whole silhouette the visible mask lacks (0: unoccluded)."""
    n = int(whole.sum())
    return float((whole & ~visible).sum()) / n if n else 0.0


def summarise(rows: list[dict[str, Any]], masks: list[str], occluded: float) -> tuple[list[str], list[list[Any]]]:
    """Table of refined / initial ADD(S)@0.1d (%) per object and mask, all frames and split by
    occlusion (``hidden`` above ``occluded``)."""
    header = ["object", "frames (occluded)"] + [f"{m}: refined / initial" for m in masks] + \
        [f"{m}, occluded frames: refined" for m in masks]
    objects = list(dict.fromkeys(r["object"] for r in rows))

    def rate(sel: list[dict[str, Any]], key: str) -> float:
        return 100.0 * sum(bool(r[key]) for r in sel) / len(sel) if sel else float("nan")

    table = []
    for name in [*objects, "all"]:
        sel = [r for r in rows if name in ("all", r["object"])]
        cells: list[Any] = [name]
        frames = sorted({(r["object"], r["sequence"], r["frame"]) for r in sel})
        occ = sorted({(r["object"], r["sequence"], r["frame"]) for r in sel if r["hidden"] > occluded})
        cells.append(f"{len(frames)} ({len(occ)})")
        for m in masks:
            s = [r for r in sel if r["mask"] == m]
            cells.append(f"{rate(s, 'refined_right'):.1f} / {rate(s, 'init_right'):.1f}")
        for m in masks:
            s = [r for r in sel if r["mask"] == m and r["hidden"] > occluded]
            cells.append(f"{rate(s, 'refined_right'):.1f}" if s else "-")
        table.append(cells)
    return header, table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="dataset root (OnePose layout) with model meshes and masks")
    ap.add_argument("--store", type=Path, required=True, help="record store holding the objects' records")
    ap.add_argument("--masks", default=",".join(MASKS), help=f"mask sources to compare (of {', '.join(MASKS)})")
    ap.add_argument("--frames", type=int, default=0, help="at most this many frames per test sequence (0: all)")
    ap.add_argument("--occluded", type=float, default=0.05,
                    help="a frame counts as occluded where its visible mask lacks more than this share of the whole")
    ap.add_argument("--profile", default="default", help="pose settings profile (quick or default)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="KEY=VAL override (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("bench-out/mask_oracle"))
    args = ap.parse_args()
    masks = [m.strip() for m in args.masks.split(",") if m.strip()]
    if not masks or any(m not in MASKS for m in masks):
        ap.error(f"--masks: expected a comma-separated subset of {', '.join(MASKS)}, got {args.masks!r}")

    import trimesh
    from rich.console import Console
    from rich.progress import track

    from pgpose.build import apply_profile
    from pgpose.data.onepose import read_dataset
    from pgpose.eval.metrics import pose_errors
    from pgpose.eval.runner import frame_subset, model_points
    from pgpose.pose import PosePipeline
    from pgpose.record import RecordStore

    console = Console(stderr=True)
    store = RecordStore(args.store)
    resolved, _ = apply_profile("full", args.profile, args.overrides)
    objects = []
    for obj in read_dataset(args.data):
        if obj.model_path is None or not obj.model_path.is_file():
            console.print(f"{obj.name}: no model mesh, skipped (the whole silhouette needs it)")
            continue
        objects.append(obj)
    keys = full_records(store, objects, args.profile, args.overrides)
    rows: list[dict[str, Any]] = []
    for obj in objects:
        mesh = trimesh.load(obj.model_path, force="mesh")
        V, F = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
        pts = model_points(obj)
        frames = [(s, s.frames[i]) for s in obj.tests for i in frame_subset(len(s.frames), args.frames)
                  if s.frames[i].T_cam_obj is not None and s.frames[i].mask_path is not None]
        given = []  # each frame's masks, made once for all sources
        for _, fr in frames:
            visible = fr.mask()
            given.append({"learned": None, "visible": visible,
                          "whole": whole_silhouette(V, F, fr.K, fr.T_cam_obj, visible.shape)})
        for m in masks:  # one source at a time, on its own copy of the record, in frame order as pgpose eval
            rec = store.load(obj.name, keys[obj.name])
            pipe = PosePipeline(rec, resolved, query_segmenter="learned" if m == "learned" else "dataset")
            for (seq, fr), g in track(list(zip(frames, given, strict=True)),
                                      description=f"{obj.name}: posing with the {m} masks", console=console):
                res = pipe.estimate(fr.image(), fr.K, mask=g[m])
                ok = {}
                for name, T in (("refined_right", res.T_cam_obj), ("init_right", res.T_init)):
                    e = None if T is None else pose_errors(np.asarray(T), fr.T_cam_obj, pts, fr.K, obj.diameter,
                                                           obj.symmetric)
                    ok[name] = bool(e is not None and e["adds_0.1d"])
                rows.append({"object": obj.name, "sequence": seq.name, "frame": fr.index, "mask": m,
                             "hidden": round(hidden_share(g["visible"], g["whole"]), 4), "status": res.status, **ok})
            del pipe, rec
    header, table_rows = summarise(rows, masks, args.occluded)
    print_table(f"ADD(S)@0.1d (%) by query mask (occluded: more than {args.occluded:.0%} of the whole hidden)", header, table_rows)
    write_results(args.out, "mask_oracle", rows, markdown_table(header, table_rows))
    print(f"results in {args.out}/mask_oracle.{{json,csv,md}}")


if __name__ == "__main__":
    main()
