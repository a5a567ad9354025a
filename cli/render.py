"""``pgpose render``: RGB, depth and normal renders of an object record (the paper's Fig. 3)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import typer
from pgpose.cli._common import err_console, open_store, output_folder

if TYPE_CHECKING:
    from pgpose.record import ObjectRecord


def render(
    object_name: str = typer.Option(..., "--object", "-o", help="Object name in the record store."),
    out: Path = typer.Option(..., "--out", help="Output folder for the PNGs and the contact sheet."),
    store: Path = typer.Option(None, "--store", help="Record store folder (default: $PGPOSE_STORE or the user cache)."),
    key: str = typer.Option(None, "--key", help="Record key (default: the newest record of the object)."),
    views: int = typer.Option(6, "--views", min=1, help="Reference views to render (farthest-point keyframes)."),
    size: int = typer.Option(256, "--size", min=16, help="Longer image side of the renders in pixels."),
    data: Path = typer.Option(None, "--data", help="Object folder the record was built from (default: the folder "
                                                 "the record names; give it where the data has moved)."),
) -> None:
    """Render reference views of a record: RGB, planar depth and normals, plus a contact sheet."""
    rec = open_store(store).load(object_name, key)
    write_renders(rec, output_folder(out), views, size, data)


def write_renders(rec: ObjectRecord, out: Path, views: int = 6, size: int = 256, data: Path | None = None) -> Path:
    """Write RGB, planar-depth and normal renders of ``views`` reference views of record ``rec``
    and their contact sheet under ``out``.

    Args:
        rec: the record.
        out: output folder.
        views: reference views rendered (farthest-point keyframes).
        size: longer image side of the renders in pixels.
        data: the object folder the record was built from; default the folder the record names.

    Returns:
        The contact sheet's path.

    Raises:
        DataError: the object folder is gone.
    """
    import torch

    from pgpose.data.onepose import read_object
    from pgpose.errors import DataError
    from pgpose.render import rasterize
    from pgpose.representations.keyframes import fps_views
    from pgpose.types import Camera
    from pgpose.viz import colorize_depth, image_grid, normals_to_rgb, write_png

    g = rec.gaussians
    src = Path(data) if data is not None else Path(rec.meta.source)
    if not src.is_dir():
        raise DataError(src, f"object folder of record {rec.path} not found (moved, or the record was built "
                             "elsewhere); pass --data OBJ_DIR")
    obj = read_object(src)
    frames = obj.reference.frames
    idx = fps_views(np.stack([f.T_cam_obj for f in frames]), views)
    rows: dict[str, list[np.ndarray]] = {"reference": [], "render": [], "depth": [], "normal": []}
    for i in idx:
        f = frames[int(i)]
        ref = f.image()
        h, w = ref.shape[:2]
        cam = Camera(f.K, w, h).scaled(size / max(h, w))
        with torch.no_grad():
            o = rasterize(g.means, g.quats, g.scales, g.opacities, g.sh, torch.tensor(cam.K, dtype=torch.float32),
                          torch.tensor(f.T_cam_obj, dtype=torch.float32), cam.width, cam.height,
                          background=torch.ones(3))
        alpha = o["alpha"].numpy() > 0.5
        rgb = (o["rgb"].numpy().clip(0, 1) * 255).astype(np.uint8)
        depth = colorize_depth(o["plane_depth"].numpy(), alpha)
        normal = normals_to_rgb(o["normal"].numpy(), alpha)
        for name, im in (("render", rgb), ("depth", depth), ("normal", normal)):
            write_png(out / f"{f.index:04d}_{name}.png", im)
            rows[name].append(im)
        rows["reference"].append(ref)
    sheet = image_grid([(k, v) for k, v in rows.items()])
    write_png(out / "contact_sheet.png", sheet)
    err_console.print(f"wrote {3 * len(idx)} renders and {out / 'contact_sheet.png'} from record {rec.path}", soft_wrap=True)
    return out / "contact_sheet.png"


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("render")(render)
