"""Outline ambiguity of objects with a spin axis: the test frames no silhouette can settle.

For every object whose record has a spin axis (a mug: a surface of revolution but for its
handle; see :mod:`pgpose.initializers.spin`) and every test frame, the true pose is turned about
the axis in ``--step`` degree steps. Each turn is scored as the pose pipeline's spin search
scores it (silhouette IoU with the frame's own mask in the working crop, at the best image shift
up to ``pipeline.spin_shift_px``) and by ADD against the truth. A frame is *ambiguous* where a
turn that fails ADD(S)@0.1d fits the mask within ``--tolerance`` IoU of the best right turn: the
outline alone cannot tell them apart (typically the handle hidden behind the body). With
``--journal`` (the ``journal.jsonl`` of a ``pgpose eval`` run on the same data) the table also
says how many wrong and right refined poses lie on ambiguous frames.

Usage::

    python benchmarks/spin_ambiguity.py --data DIR --store STORE [--journal J] [--step 5]
        [--tolerance 0.005] [--frames 0] [--out OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import full_records, markdown_table, print_table, write_results  # noqa: E402


def frame_turns(pipe: Any, scorer: Any, frame: Any, pts: np.ndarray, diameter: float, step: float,
                symmetric: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(angles, ious, errors)`` of the true pose turned about the spin axis by every multiple
    of ``step`` degrees (errors: ADD, or ADD-S for a symmetric object, over the diameter)."""
    from pgpose.eval.metrics import add, adi
    from pgpose.initializers.spin import aligned_iou, score_turns
    from pgpose.pose.crop import cut, mask_bbox

    mask = frame.mask().astype(bool)
    crop = pipe.crop_for(frame.K, mask_bbox(mask))
    cm = cut(mask, crop)
    Tg = np.asarray(frame.T_cam_obj, np.float64)
    reach = int(pipe.settings.spin_shift_px)
    base, angles, ious, poses = score_turns(scorer, pipe.spin, Tg, crop.K, cm, step, reach)
    poses = [aligned_iou(scorer, Tg, crop.K, cm, reach)[1], *poses]
    metric = adi if symmetric else add
    errs = [metric(T[:3, :3], T[:3, 3], Tg[:3, :3], Tg[:3, 3], pts) / diameter for T in poses]
    return np.append(0.0, angles), np.append(base, ious), np.asarray(errs)


def ambiguity(angles: np.ndarray, ious: np.ndarray, errs: np.ndarray, tolerance: float) -> tuple[bool, float]:
    """Whether a failing turn fits within ``tolerance`` of the best right one, and the largest such
    turn (degrees from the truth, 0-180; 0 when none)."""
    from pgpose.initializers.spin import turn_spread

    right = errs < 0.1
    if not right.any():
        return False, 0.0
    best_right = float(ious[right].max())
    if not (ious[~right] >= best_right - tolerance).any():
        return False, 0.0
    return True, turn_spread(angles[~right], ious[~right], best_right, 0.0, tolerance)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="dataset root (OnePose layout) with the test sequences")
    ap.add_argument("--store", type=Path, required=True, help="record store holding the objects' records")
    ap.add_argument("--journal", type=Path, help="journal.jsonl of a pgpose eval run on the same data")
    ap.add_argument("--step", type=float, default=5.0, help="turn step in degrees")
    ap.add_argument("--tolerance", type=float, default=0.005, help="IoU within which two turns fit alike")
    ap.add_argument("--frames", type=int, default=0, help="at most this many frames per test sequence (0: all)")
    ap.add_argument("--profile", default="default", help="profile the records were built with (quick or default)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="KEY=VAL override the records were "
                                                                                 "built with (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("bench-out/spin_ambiguity"))
    args = ap.parse_args()

    from rich.console import Console
    from rich.progress import track

    from pgpose.data.onepose import read_dataset
    from pgpose.eval.runner import frame_subset, model_points
    from pgpose.initializers.verify import SilhouetteScorer
    from pgpose.pose import PosePipeline
    from pgpose.record import RecordStore

    store = RecordStore(args.store)
    refined: dict[tuple[str, str, int], bool] = {}
    if args.journal is not None:
        for line in args.journal.read_text().splitlines():
            r = json.loads(line)
            if r.get("refined") is not None:
                refined[(r["object"], r["sequence"], int(r["frame"]))] = bool(r["refined"]["adds_0.1d"])
    from pgpose.build import apply_profile

    resolved, _ = apply_profile("full", args.profile, args.overrides)
    objects = list(read_dataset(args.data))
    keys = full_records(store, objects, args.profile, args.overrides)
    rows: list[dict[str, Any]] = []
    table_rows = []
    for obj in objects:
        rec = store.load(obj.name, keys[obj.name])
        pipe = PosePipeline(rec, resolved, query_segmenter="dataset")
        if pipe.spin is None:
            Console(stderr=True).print(f"{obj.name}: no spin axis, skipped")
            continue
        scorer = SilhouetteScorer(size=pipe.working_size)
        scorer.attach(rec.gaussians)
        pts = model_points(obj)
        frames = [(s, s.frames[i]) for s in obj.tests for i in frame_subset(len(s.frames), args.frames)]
        obj_rows = []
        for seq, fr in track(frames, description=f"{obj.name}: turning the true poses"):
            angles, ious, errs = frame_turns(pipe, scorer, fr, pts, obj.diameter, args.step, obj.symmetric)
            amb, widest = ambiguity(angles, ious, errs, args.tolerance)
            row = {"object": obj.name, "sequence": seq.name, "frame": fr.index, "ambiguous": amb,
                   "widest_wrong_turn_deg": widest, "right_turns_deg": float(args.step * (errs < 0.1).sum()),
                   "refined_right": refined.get((obj.name, seq.name, fr.index))}
            obj_rows.append(row)
        rows += obj_rows
        amb_rows = [r for r in obj_rows if r["ambiguous"]]
        judged = [r for r in obj_rows if r["refined_right"] is not None]
        wrong = [r for r in judged if not r["refined_right"]]
        table_rows.append([obj.name, len(obj_rows), len(amb_rows),
                           f"{len([r for r in wrong if r['ambiguous']])} / {len(wrong)}" if judged else "-",
                           f"{len([r for r in judged if r['refined_right'] and r['ambiguous']])}" if judged else "-"])
    header = ["object", "frames", "ambiguous frames", "wrong refined poses on ambiguous frames / all wrong",
              "right refined poses on ambiguous frames"]
    print_table(f"outline ambiguity about the spin axis (step {args.step:g} deg, IoU tolerance {args.tolerance:g})", header, table_rows)
    write_results(args.out, "spin_ambiguity", rows, markdown_table(header, table_rows))
    print(f"results in {args.out}/spin_ambiguity.{{json,csv,md}}")


if __name__ == "__main__":
    main()
