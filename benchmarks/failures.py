"""Where an evaluation's failed poses stand: each failed frame's estimate against its true pose.

For every test crop whose refined pose fails ADD(S)@0.1d in the ``journal.jsonl`` of a
``pgpose eval`` run (``--initial``: the initial pose instead; ``--all``: every frame), the
record's Gaussians are rendered at the true and at the estimated pose and scored against the
test sequence's own (visible) mask with the pose pipeline's silhouette scorer: silhouette IoU
and the relit score (also against the learned mask) (the share of the crop's appearance the render cannot explain under any
directional light; lower is better). The table also gives the learned query mask's IoU with the
test mask in the pipeline's working crop, how much of the true silhouette an occluder hides,
and the estimate's distance over the true one, so a failure reads as what it is:

* ``occluded``: an occluder hides more than ``--hidden`` of the true silhouette;
* ``mask``: the learned mask's IoU with the test mask is below ``--mask-iou``;
* ``distance``: the estimated distance is off by more than ``--distance`` (a fraction);
* ``flip``: the rotation is more than 150 degrees off;
* ``reachable``: the truth's relit score is lower than the estimate's by ``--relit-gap`` or
  more, both scored against the learned mask the pipeline had (the test mask where there is
  none), so the pipeline's scores would have preferred the truth had its search reached it. A
  learned mask that takes in background raises every pose's score; the test mask's are in the
  ``truth_relit`` and ``estimate_relit`` columns.

A contact sheet (``failures.png``) shows each frame's working crop with the learned mask against
the test mask (red: mask only, blue: test mask only) and the outlines of the true (green) and
estimated (magenta) silhouettes.

Usage::

    python benchmarks/failures.py --data DIR --store STORE --journal EVAL/journal.jsonl
        [--profile default] [--set KEY=VALUE ...] [--initial | --all] [--out OUT]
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

#: Labels a failure can carry (see the module docstring), in the table's order.
LABELS = ("occluded", "mask", "distance", "flip", "reachable")


def pose_scores(scorer: Any, T_cam_obj: np.ndarray | None, K: np.ndarray, image: np.ndarray,
                mask: np.ndarray) -> dict[str, float]:
    """Silhouette IoU with ``mask`` and relit score of the render at a pose (NaN without one).

    Shape:
        T_cam_obj (4, 4) or None, K (3, 3), image (H, W, 3) uint8, mask (H, W) bool
    """
    from pgpose.segmenters.grabcut import mask_iou

    if T_cam_obj is None:
        return {"iou": float("nan"), "relit": float("nan")}
    sil = scorer.silhouette(np.asarray(T_cam_obj, np.float64), K, mask.shape)
    iou = mask_iou(sil, mask) if sil is not None else 0.0
    return {"iou": iou, "relit": float(scorer.relit(np.asarray(T_cam_obj, np.float64), K, image, mask))}


def hidden_fraction(true_silhouette: np.ndarray | None, mask: np.ndarray) -> float:
    """Share of the true silhouette's pixels that the visible ``mask`` lacks (an occluder's)."""
    if true_silhouette is None or not true_silhouette.any():
        return float("nan")
    return float((true_silhouette & ~mask).sum()) / float(true_silhouette.sum())


def distance_ratio(T_est: np.ndarray | None, T_true: np.ndarray) -> float:
    """The estimated pose's distance from the camera over the true one's (NaN without an estimate)."""
    if T_est is None:
        return float("nan")
    return float(np.linalg.norm(np.asarray(T_est)[:3, 3]) / np.linalg.norm(np.asarray(T_true)[:3, 3]))


def labels(row: dict[str, Any], hidden: float, min_mask_iou: float, distance: float, relit_gap: float) -> list[str]:
    """The :data:`LABELS` a frame's measurements (``row``: one of this benchmark's rows) carry."""
    out = []
    if row["hidden"] > hidden:
        out.append("occluded")
    if row["learned_mask_iou"] < min_mask_iou:
        out.append("mask")
    if abs(row["distance_ratio"] - 1.0) > distance:
        out.append("distance")
    if row["rotation_deg"] > 150.0:
        out.append("flip")
    seen = "_learned" if np.isfinite(row.get("truth_relit_learned", float("nan"))) else ""
    if row[f"estimate_relit{seen}"] - row[f"truth_relit{seen}"] >= relit_gap:
        out.append("reachable")
    return out


def frame_tile(crop: np.ndarray, learned: np.ndarray | None, test: np.ndarray, true_sil: np.ndarray | None,
               est_sil: np.ndarray | None, title: str, size: int = 192) -> np.ndarray:
    """The working crop with the learned mask against the test mask and the two silhouettes'
    outlines, ``size`` px square, ``title`` (one line per ``\\n``) written on it.

    Shape:
        crop (h, w, 3) uint8, masks (h, w) bool -> (size, size, 3) uint8
    """
    import cv2

    v = crop.copy()
    if learned is not None:
        v[learned & ~test] = (0.4 * v[learned & ~test] + 0.6 * np.array([255, 40, 40])).astype(np.uint8)
        v[test & ~learned] = (0.4 * v[test & ~learned] + 0.6 * np.array([40, 80, 255])).astype(np.uint8)
    v = cv2.resize(v, (size, size), interpolation=cv2.INTER_NEAREST)
    for sil, colour in ((true_sil, (40, 220, 40)), (est_sil, (230, 40, 230))):
        if sil is None:
            continue
        big = cv2.resize(sil.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST)
        contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(v, contours, -1, colour, 1)
    lines = title.split("\n")
    cv2.rectangle(v, (0, 0), (size - 1, 13 * len(lines) + 2), (0, 0, 0), -1)
    for i, text in enumerate(lines):
        cv2.putText(v, text, (3, 11 + 13 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1, cv2.LINE_AA)
    return v


def contact_sheet(tiles: list[np.ndarray], columns: int = 6) -> np.ndarray:
    """Tiles of one size laid out in rows of ``columns`` (the last row padded black)."""
    h, w = tiles[0].shape[:2]
    rows = -(-len(tiles) // columns)
    sheet = np.zeros((rows * h, min(columns, len(tiles)) * w, 3), np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = t
    return sheet


def read_rows(journal: Path, which: str) -> list[dict[str, Any]]:
    """The journal's rows to look at: ``which`` = ``refined`` (failed refined poses), ``initial``
    (failed initial poses) or ``all``; ``SystemExit`` naming the file for rows of full camera
    frames (the test masks are of the crops) or a file that is not a journal."""
    rows = []
    for n, line in enumerate(journal.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            image, result = Path(r["image"]), r.get("refined" if which != "initial" else "init")
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise SystemExit(f"{journal}:{n}: not a pgpose eval journal row ({e})") from None
        if image.parent.name == "color_full":
            raise SystemExit(f"{journal}:{n}: a full camera frame ({image}); the test masks are of the crops, "
                             "so run this on the journal of an evaluation of the crops (pgpose eval --images crops)")
        if which == "all" or result is None or not result.get("adds_0.1d", False):
            rows.append(r)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, required=True, help="the dataset the journal's evaluation ran on")
    p.add_argument("--store", type=Path, required=True, help="the record store it used")
    p.add_argument("--journal", type=Path, required=True, help="journal.jsonl of a pgpose eval run on the crops")
    p.add_argument("--profile", default="default")
    p.add_argument("--set", dest="overrides", action="append", default=[], help="the run's --set overrides")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--initial", action="store_true", help="the failed initial poses instead of the refined ones")
    which.add_argument("--all", action="store_true", help="every frame, failed or not")
    p.add_argument("--hidden", type=float, default=0.05, help="'occluded' above this hidden share of the silhouette")
    p.add_argument("--mask-iou", type=float, default=0.9, help="'mask' below this learned-mask IoU")
    p.add_argument("--distance", type=float, default=0.05, help="'distance' where the distance ratio is off by more")
    p.add_argument("--relit-gap", type=float, default=0.15, help="'reachable' where the truth's relit score is "
                                                                  "lower than the estimate's by this or more")
    p.add_argument("--out", type=Path, default=Path("runs/failures"))
    args = p.parse_args()
    if not args.journal.is_file():
        raise SystemExit(f"{args.journal}: no such journal (the journal.jsonl in a pgpose eval --out folder)")

    from rich.progress import track

    from pgpose.build import apply_profile
    from pgpose.data.onepose import read_dataset
    from pgpose.pose import PosePipeline
    from pgpose.pose.crop import cut
    from pgpose.record import RecordStore
    from pgpose.segmenters.grabcut import mask_iou

    selected = read_rows(args.journal, "all" if args.all else "initial" if args.initial else "refined")
    store = RecordStore(args.store)
    resolved, _ = apply_profile("full", args.profile, args.overrides)
    objects = {o.name: o for o in read_dataset(args.data)}
    missing = sorted({r["object"] for r in selected} - set(objects))
    if missing:
        raise SystemExit(f"{args.data}: no object(s) {', '.join(missing)} of the journal; known: {', '.join(sorted(objects))}")
    names = sorted({r["object"] for r in selected}, key=list(objects).index)
    keys = full_records(store, [objects[n] for n in names], args.profile, args.overrides)
    rows: list[dict[str, Any]] = []
    tiles: list[np.ndarray] = []
    pose_key = "init" if args.initial else "refined"
    T_key = "T_init" if args.initial else "T_est"
    for name in names:
        obj = objects[name]
        pipe = PosePipeline(store.load(name, keys[name]), resolved, query_segmenter="learned")
        scorer = pipe._silhouette_scorer()
        frames = {(s.name, f.index): f for s in obj.tests for f in s.frames}
        mine = sorted((r for r in selected if r["object"] == name), key=lambda r: (r["sequence"], int(r["frame"])))
        for r in track(mine, description=f"{name}: scoring the truth"):
            fr = frames.get((r["sequence"], int(r["frame"])))
            if fr is None:
                raise SystemExit(f"{args.data}: {name} has no test frame {r['sequence']}/{r['frame']} of the journal")
            image, K = fr.image(), np.asarray(r["K"], np.float64)
            T_true = np.asarray(r["T_gt"], np.float64)
            T_est = np.asarray(r[T_key], np.float64) if r.get(T_key) is not None else None
            loc = pipe.locator.locate(image, K)
            crop = pipe.crop_for(K, loc.bbox if loc.bbox is not None else (0.0, 0.0, *map(float, image.shape[1::-1])))
            crop_img = cut(image, crop)
            test = cut((fr.mask() * 255).astype(np.uint8), crop) > 127
            learned = pipe.segment_working_crop(image, K, loc, crop, crop_img)[0] if pipe.locator.can_segment() else None
            true_sil = scorer.silhouette(T_true, crop.K, test.shape)
            est_sil = scorer.silhouette(T_est, crop.K, test.shape) if T_est is not None else None
            truth, est = (pose_scores(scorer, T, crop.K, crop_img, test) for T in (T_true, T_est))
            nan = {"iou": float("nan"), "relit": float("nan")}
            seen_true, seen_est = ((pose_scores(scorer, T, crop.K, crop_img, learned) if learned is not None and
                                    learned.any() else nan) for T in (T_true, T_est))
            result = r.get(pose_key) or {}
            row = {
                "object": name, "sequence": r["sequence"], "frame": int(r["frame"]),
                "adds_over_d": float(result.get("adds", float("nan"))) / float(r["diameter"]),
                "rotation_deg": float(result.get("re_deg", float("nan"))),  # the evaluation's (symmetry-aware)
                "distance_ratio": distance_ratio(T_est, T_true),
                "hidden": hidden_fraction(true_sil, test),
                "learned_mask_iou": mask_iou(learned, test) if learned is not None else float("nan"),
                "truth_iou": truth["iou"], "truth_relit": truth["relit"],
                "estimate_iou": est["iou"], "estimate_relit": est["relit"],
                "truth_relit_learned": seen_true["relit"], "estimate_relit_learned": seen_est["relit"],
                "from": (r.get("refiner") or {}).get("from") if not args.initial else (r.get("initializer") or {}).get("name"),
                "passed": bool(result.get("adds_0.1d", False)),
            }
            row["labels"] = labels(row, args.hidden, args.mask_iou, args.distance, args.relit_gap)
            rows.append(row)
            tiles.append(frame_tile(crop_img, learned, test, true_sil, est_sil,
                                    f"{name} {r['sequence']}/{r['frame']}  {row['adds_over_d']:.2f} d\n{' '.join(row['labels'])}"))

    fmt = lambda v: "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.2f}"  # noqa: E731
    deg = lambda v: f"{v:.0f}" if np.isfinite(v) else "-"  # noqa: E731
    header = ["object", "frame", "ADD(S)/d", "rot.", "dist.", "hidden", "mask IoU", "relit true/est",
              "learned: relit true/est", "IoU true/est", "from", "labels"]
    table = [[r["object"], r["frame"], fmt(r["adds_over_d"]), deg(r["rotation_deg"]), fmt(r["distance_ratio"]),
              fmt(r["hidden"]), fmt(r["learned_mask_iou"]), f"{fmt(r['truth_relit'])}/{fmt(r['estimate_relit'])}",
              f"{fmt(r['truth_relit_learned'])}/{fmt(r['estimate_relit_learned'])}",
              f"{fmt(r['truth_iou'])}/{fmt(r['estimate_iou'])}", r["from"] or "-", ",".join(r["labels"]) or "-"]
             for r in rows]
    what = "every frame" if args.all else "failed initial poses" if args.initial else "failed refined poses"
    print_table(f"{what} of {args.journal} against the truth ({len(rows)} frames)", header, table)
    summary_header = ["object", "frames", *LABELS]
    summary = [[n, len(sel), *(sum(lab in r["labels"] for r in sel) for lab in LABELS)]
               for n in names for sel in [[r for r in rows if r["object"] == n]]]
    summary.append(["all", len(rows), *(sum(lab in r["labels"] for r in rows) for lab in LABELS)])
    print_table("frames per label (a frame can carry several)", summary_header, summary)
    write_results(args.out, "failures", rows, markdown_table(header, table) + "\n" + markdown_table(summary_header, summary))
    if tiles:
        import cv2

        cv2.imwrite(str(args.out / "failures.png"), cv2.cvtColor(contact_sheet(tiles), cv2.COLOR_RGB2BGR))
    print(f"results in {args.out}/failures.{{json,csv,md}}" + (f", {args.out}/failures.png" if tiles else ""))


if __name__ == "__main__":
    main()
