"""``pgpose pose``: the online stage, images -> 6D poses of a built object."""

from __future__ import annotations

import glob
import json
from pathlib import Path
from typing import Any

import numpy as np
import typer
from pgpose.cli._common import err_console, open_store, output_folder
from rich.markup import escape

from pgpose.data.layout import IMAGE_SUFFIXES as _SUFFIXES
from pgpose.errors import DataError, PgposeError, RecordError


def expand_images(items: list[str]) -> list[Path]:
    """Files, folders (their images, sorted) and glob patterns, in the order given.

    Raises:
        DataError: a path that is neither a file, a folder nor a matching pattern.
    """
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted((f for f in p.iterdir() if f.suffix.lower() in _SUFFIXES), key=_natural)
            if not found:
                hint = [d for d in ("color", "color_full") if (p / d).is_dir()]
                raise DataError(p, "no .png / .jpg images in this folder" + (
                    f"; it looks like a OnePose sequence, whose images are in {' and '.join(d + '/' for d in hint)}: "
                    f"pass {p / hint[0]}" if hint else ""))
            out += found
        elif p.exists():
            out.append(p)
        elif any(ch in item for ch in "*?["):
            hits = sorted((Path(h) for h in glob.glob(item)), key=_natural)
            if not hits:
                raise DataError(p, "the pattern matches no image")
            out += hits
        else:
            out.append(p)  # reported per image as unreadable
    return out


def _natural(p: Path) -> tuple:
    return (str(p.parent), int(p.stem) if p.stem.isdigit() else float("inf"), p.name)


def read_K(path: Path) -> np.ndarray:
    """A 3x3 intrinsics text file, or OnePose ``intrinsics.txt`` (``fx: v`` lines).

    Raises:
        DataError: missing, unreadable or not a 3x3 matrix (or invalid K).
    """
    from pgpose.data.layout import load_matrix, parse_intrinsics
    from pgpose.errors import ShapeError
    from pgpose.types import check_K

    if not path.is_file():
        raise DataError(path, "intrinsics file not found")
    text = path.read_text(errors="replace")
    K = parse_intrinsics(path) if ":" in text else load_matrix(path, (3, 3))
    try:
        return check_K(K, "K")
    except ShapeError as e:
        raise DataError(path, f"not a valid intrinsic matrix ({e})") from None


def onepose_K_file(image: Path) -> Path | None:
    """The intrinsics a OnePose sequence keeps for ``image``, when it is one of its frames:
    ``intrin_ba/{stem}.txt`` for a crop in ``color/`` (each crop has its own K), the sequence's
    ``intrinsics.txt`` for a full frame in ``color_full/``; None otherwise."""
    from pgpose.data import layout

    seq = image.parent.parent
    if image.parent.name == layout.COLOR_DIR:
        f = seq / layout.INTRIN_DIR / f"{image.stem}.txt"
    elif image.parent.name == layout.FULL_DIR:
        f = seq / layout.INTRINSICS_FILE
    else:
        return None
    return f if f.is_file() else None


def principal_point_note(K: np.ndarray, width: int, height: int) -> str | None:
    """A warning when ``K``'s principal point lies outside the image (None when inside).

    A crop near the edge of its frame can have its principal point outside it, so this is a
    warning, not an error; more often it is the K of another image size (a full frame's K
    given for a crop), and then the pose's translation is wrong while its fit looks good.
    """
    cx, cy = float(K[0, 2]), float(K[1, 2])
    if 0.0 <= cx <= width and 0.0 <= cy <= height:
        return None
    return (f"K's principal point ({cx:.1f}, {cy:.1f}) lies outside the {width}x{height} image: is it the K of "
            "another image size (a full frame's K for a crop)? The translation is only as right as K")


def select_record(store: Any, name: str, variant: str | None) -> tuple[Any, str]:
    """The record of ``name`` for ``variant`` and a sentence saying which one was used.

    The record built for the variant (``full`` when None) with the ``default`` or ``quick``
    profile; else, for a named variant, the newest with the same representation (its other
    components are the variant's; a record holds the representation and what the build trained
    for it), and without one the newest record (another variant's, or one built with ``--set``).

    Raises:
        RecordError: the object has no record (the known objects are listed), or none with the
            variant's representation (a ``no-planar`` pose needs vanilla Gaussians).
    """
    from pgpose.build import apply_profile, matching_record
    from pgpose.record.record import read_meta
    from pgpose.variants import resolve

    keys = store.keys(name)
    if not keys:
        return store.load(name), ""  # raises with the list of known objects
    for profile in ("default", "quick"):
        try:
            key = matching_record(store, name, *apply_profile(variant or "full", profile))
        except PgposeError:
            continue
        if key is not None:
            rec = store.load(name, key)
            return rec, f"using the {profile}-profile record of variant {variant or 'full'!r}: {rec.path}"
    if variant is None:
        rec = store.load(name)
        return rec, f"no record built for variant 'full'; using the newest record of {name!r}: {rec.path}"
    rep = resolve(variant).components["representation"]
    metas = {}
    for k in keys:
        try:
            metas[k] = read_meta(store.path_for(name, k))
        except RecordError:
            continue
    same = [k for k, m in metas.items() if m.variant.get("components", {}).get("representation") == rep]
    if not same:
        built = ", ".join(sorted({repr(m.variant.get("components", {}).get("representation")) for m in metas.values()}))
        raise RecordError(store.root / name, f"variant {variant!r} needs a record with representation {rep!r}, and "
                                             f"{name!r} has records of {built or 'none readable'} only; build one "
                                             f"with: pgpose build --data OBJ_DIR --object {name} --variant {variant}")
    key = max(same, key=lambda k: (metas[k].created, k))
    rec = store.load(name, key)
    return rec, f"no record built for variant {variant!r}; using the newest {rep!r} record: {rec.path}"


def pose(
    images: list[str] = typer.Argument(..., help="Images, folders of images or glob patterns."),
    object_name: str = typer.Option(..., "--object", "-o", help="Name of the built object (see the record store)."),
    intrinsics: Path = typer.Option(None, "--intrinsics", "-K", help="3x3 K file (or OnePose intrinsics.txt) for all images, or a folder of {image stem}.txt."),
    variant: str = typer.Option(None, "--variant", "-V", help="Variant (default: full); also picks the record built for it."),
    store: Path = typer.Option(None, "--store", help="Record store folder (default: $PGPOSE_STORE or the user cache)."),
    out: Path = typer.Option(None, "--out", help="Write an overlay PNG (box + axes) per image here."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object per image on stdout."),
    mask_dir: Path = typer.Option(None, "--mask-dir", help="Folder of object masks {image stem}.png (skips segmentation)."),
    query_segmenter: str = typer.Option(None, "--segmenter", help="Query segmenter: learned, dataset or none (default: dataset with --mask-dir, else learned)."),
    set_: list[str] = typer.Option([], "--set", help="Override KEY=VALUE of the variant, e.g. initializer.features=sift."),
) -> int:
    """Estimate the 6D pose of a built object in images.

    Exit code 0 when at least one pose was estimated, 1 when none was, 2 for bad arguments
    (also when no pose was estimated because every image was unreadable or lacked its K).
    Without --json, failures are reported on stderr.
    """
    from pgpose.pose import PosePipeline, write_overlay
    from pgpose.types import read_image, read_mask

    paths = expand_images(images)
    if not paths:
        raise DataError(Path(images[0]), "no images found")
    st = open_store(store)
    record, how = select_record(st, object_name, variant)
    err_console.print(how)
    K_all = None
    ref_size = None
    beside_K: dict[Path, Path | None] = {}
    if intrinsics is None:
        beside_K = {p: onepose_K_file(p) for p in paths}
        beside = sum(f is not None for f in beside_K.values())
        if record.meta.intrinsics is None and beside < len(paths):
            raise RecordError(record.path, "the record has no reference intrinsics; pass --intrinsics")
        K_all = None if record.meta.intrinsics is None else np.asarray(record.meta.intrinsics)
        ref_size = record.meta.info.get("image_size")
        if beside == len(paths):
            err_console.print("no --intrinsics: using the OnePose intrinsics beside each image "
                              "(intrin_ba/{stem}.txt for color/, intrinsics.txt for color_full/)")
        elif beside:
            err_console.print(f"[yellow]no --intrinsics: {beside} of {len(paths)} images have OnePose intrinsics beside "
                              "them (intrin_ba/, intrinsics.txt) and use them; the others use the record's reference "
                              "intrinsics[/]")
        else:
            err_console.print("[yellow]no --intrinsics: using the record's reference intrinsics for every image[/]")
    elif intrinsics.is_file():
        K_all = read_K(intrinsics)
    elif not intrinsics.is_dir():
        raise DataError(intrinsics, "intrinsics file or folder not found")
    seg = query_segmenter or ("dataset" if mask_dir is not None else "learned")
    if seg == "dataset" and mask_dir is None:
        raise typer.BadParameter("--segmenter dataset reads the masks of --mask-dir; give it", param_hint="--segmenter")
    if seg != "dataset":
        mask_dir = None  # the chosen segmenter segments; masks in --mask-dir are not used
    pipe = PosePipeline(record, variant or "full", query_segmenter=seg, overrides=set_)
    if pipe.locator.unavailable and mask_dir is None:
        err_console.print(f"[yellow]{pipe.locator.unavailable}[/]")
    if out is not None:
        output_folder(out)
    names = overlay_names(paths)
    n_ok = n_input_errors = 0
    with _progress(len(paths)) as advance:
        for p, name in zip(paths, names):
            row = _estimate_one(pipe, p, K_all, ref_size, intrinsics, beside_K.get(p), mask_dir, read_image, read_mask)
            if row["T_cam_obj"] is not None:
                n_ok += 1
            n_input_errors += bool(row.pop("_input_error", False))
            if out is not None and "_image" in row:
                label = row["status"] if row["T_cam_obj"] is None else ""
                T = None if row["T_cam_obj"] is None else np.asarray(row["T_cam_obj"])
                write_overlay(out / f"{name}.png", row["_image"], row["_K"], T, record.meta.box3d, label)
            row.pop("_image", None)
            row.pop("_K", None)
            if as_json:
                typer.echo(json.dumps(row))
            else:
                _print_row(row)
            advance()
    if n_ok == 0:
        err_console.print(f"[red]no pose could be estimated for any of {len(paths)} image(s)[/]")
        return 2 if n_input_errors == len(paths) else 1
    err_console.print(f"estimated {n_ok}/{len(paths)} pose(s)")
    return 0


def overlay_names(paths: list[Path]) -> list[str]:
    """File stems for the overlays of ``paths``, unique: the image's stem; where several images
    share it, prefixed by as many of their parent folders as tell them apart (``box-2_0``,
    ``box-3_0``), else with their suffix (``0_png``, ``0_jpg``), else numbered."""
    out = [p.stem for p in paths]
    groups: dict[str, list[int]] = {}
    for i, stem in enumerate(out):
        groups.setdefault(stem, []).append(i)
    for idx in groups.values():
        if len(idx) == 1:
            continue
        tries = [[_with_parents(paths[i], depth) for i in idx] for depth in (1, 2, 3)]
        tries.append([f"{paths[i].stem}_{paths[i].suffix.lstrip('.').lower()}" for i in idx])
        names = next((t for t in tries if len(set(t)) == len(t)), [f"{paths[i].stem}_{k + 1}" for k, i in enumerate(idx)])
        for i, n in zip(idx, names):
            out[i] = n
    seen: set[str] = set()
    for i, n in enumerate(out):  # a prefixed name that is another image's stem: number the later one
        k = 1
        while out[i] in seen:
            k += 1
            out[i] = f"{n}_{k}"
        seen.add(out[i])
    return out


def _with_parents(path: Path, depth: int) -> str:
    parents = path.resolve().parent.parts[1:][-depth:]
    return "_".join([*parents, path.stem])


def _estimate_one(pipe: Any, path: Path, K_all: np.ndarray | None, ref_size: list[int] | None,
                  intrinsics: Path | None, beside_K: Path | None, mask_dir: Path | None, read_image: Any,
                  read_mask: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"image": str(path), "T_cam_obj": None, "status": ""}
    try:
        image = read_image(path)
        if intrinsics is not None:
            k_file = intrinsics if intrinsics.is_file() else intrinsics / f"{path.stem}.txt"
            K = K_all if K_all is not None else read_K(k_file)
            row["intrinsics"] = str(k_file)
        elif beside_K is not None:  # onepose_K_file(path), looked up once in pose()
            K = read_K(beside_K)
            row["intrinsics"] = str(beside_K)
        else:
            if ref_size is not None and list(image.shape[1::-1]) != list(ref_size):
                raise DataError(path, f"the image is {image.shape[1]}x{image.shape[0]} px, the record's reference "
                                      f"frames {ref_size[0]}x{ref_size[1]}, so their intrinsics do not fit it; "
                                      "pass --intrinsics")
            K = K_all
            row["intrinsics"] = "record"
        mask = read_mask(mask_dir / f"{path.stem}.png") if mask_dir is not None else None
    except DataError as e:
        row["status"] = f"error: {e}"
        row["_input_error"] = True
        return row
    try:
        res = pipe.estimate(image, K, mask)
    except PgposeError as e:
        row["status"] = f"error: {e}"
        return row
    row.update(res.to_dict())
    note = principal_point_note(K, image.shape[1], image.shape[0])
    if note is not None:
        row["notes"].append(note)
        err_console.print(f"[yellow]{escape(str(path))}: {escape(note)}[/]", highlight=False)
    row["_image"], row["_K"] = image, K
    return row


def _print_row(row: dict[str, Any]) -> None:
    if row["T_cam_obj"] is None:
        msg = row["status"] if row["image"] in row["status"] else f"{row['image']}: {row['status']}"
        err_console.print(msg, markup=False, highlight=False, soft_wrap=True)
        return
    init, ref = row.get("initializer", {}), row.get("refiner", {})
    t = np.asarray(row["T_cam_obj"])[:3, 3]
    fb = f" (fallback: {init['fallback']})" if init.get("fallback") else ""
    won = f" from={ref['from']}" if ref.get("from") and len(ref.get("hypotheses") or ()) > 1 else ""
    typer.echo(f"{row['image']}: {row['status']} t=[{t[0]:.3f} {t[1]:.3f} {t[2]:.3f}] m  init={init.get('name')} "
               f"inliers={init.get('inliers')}{fb}  refine={ref.get('name')}{won} loss={ref.get('final_loss')} "
               f"iters={ref.get('iterations')}{_quality_text(row.get('quality') or {})}  "
               f"{row['timings'].get('total', 0):.2f}s")


def _quality_text(quality: dict[str, float]) -> str:
    """`` relit=0.21 iou=0.96`` for a row's quality (empty without one)."""
    parts = [f"relit={quality['relit']:.2f}"] if "relit" in quality else []
    if "silhouette_iou" in quality:
        parts.append(f"iou={quality['silhouette_iou']:.2f}")
    if quality.get("spin_spread_deg"):
        parts.append(f"spin-spread={quality['spin_spread_deg']:.0f}deg")
    return (" " + " ".join(parts)) if parts else ""


class _progress:
    """A rich progress bar on stderr for more than one image (a no-op otherwise)."""

    def __init__(self, total: int) -> None:
        self.total = total
        self._bar: Any = None

    def __enter__(self) -> Any:
        if self.total <= 1 or not err_console.is_terminal:  # in a log, each image's own line is the progress
            return lambda: None
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        self._bar = Progress("pose", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=err_console, transient=True)
        self._bar.__enter__()
        task = self._bar.add_task("pose", total=self.total)
        return lambda: self._bar.advance(task)

    def __exit__(self, *exc: Any) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("pose")(pose)
