"""Pictures for people: depth and normal maps as colour images, labelled image grids."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np


def colorize_depth(depth: np.ndarray, mask: np.ndarray | None = None, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """A depth map as a colour image (near = warm), black outside ``mask``.

    Args:
        depth: (H, W) depth in metres.
        mask: (H, W) bool valid pixels; ``depth > 0`` when None.
        lo, hi: depth range mapped to the colour map (robust percentiles when None).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    d = np.asarray(depth, dtype=np.float64)
    m = (d > 0) if mask is None else np.asarray(mask, bool) & np.isfinite(d)
    out = np.zeros((*d.shape, 3), np.uint8)
    if not m.any():
        return out
    lo = float(np.percentile(d[m], 1)) if lo is None else lo
    hi = float(np.percentile(d[m], 99)) if hi is None else hi
    t = np.clip((d - lo) / max(hi - lo, 1e-9), 0, 1)
    col = cv2.applyColorMap(((1 - t) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    out[m] = cv2.cvtColor(col, cv2.COLOR_BGR2RGB)[m]
    return out


def colorize_signed(values: np.ndarray, mask: np.ndarray | None = None, limit: float = 1.0) -> np.ndarray:
    """A signed map (e.g. depth error) in a diverging colour map: blue below 0, white at 0, red above.

    Args:
        values: (H, W) signed values.
        mask: (H, W) bool valid pixels (finite values when None); black elsewhere.
        limit: magnitude shown at full colour (larger values saturate).

    Returns:
        (H, W, 3) uint8 RGB.

    Raises:
        ValueError: ``limit`` is not positive.
    """
    if not limit > 0:
        raise ValueError(f"colorize_signed: limit must be > 0, got {limit}")
    v = np.asarray(values, dtype=np.float64)
    m = np.isfinite(v) if mask is None else np.asarray(mask, bool) & np.isfinite(v)
    t = np.clip(np.where(m, v, 0.0) / limit, -1.0, 1.0)[..., None]
    white, red, blue = np.array([255.0, 255.0, 255.0]), np.array([200.0, 30.0, 30.0]), np.array([30.0, 60.0, 200.0])
    rgb = np.where(t >= 0, white + t * (red - white), white - t * (blue - white))
    out = np.zeros((*v.shape, 3), np.uint8)
    out[m] = rgb[m].round().astype(np.uint8)
    return out


def normals_to_rgb(normal: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Camera-frame unit normals as RGB (``(n + 1) / 2``, the usual convention), black outside ``mask``.

    Shape:
        - normal: (H, W, 3)
        - output: (H, W, 3) uint8
    """
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True).clip(1e-12)
    rgb = ((n * np.array([1, -1, -1]) + 1) * 127.5).clip(0, 255).astype(np.uint8)  # x right, y up, z to viewer
    if mask is not None:
        rgb[~np.asarray(mask, bool)] = 0
    return rgb


def image_grid(rows: Sequence[tuple[str, Sequence[np.ndarray]]], tile: int = 160, label_h: int = 22) -> np.ndarray:
    """A labelled grid: one row per ``(label, images)``, every image fitted into a ``tile`` x ``tile``
    cell with its aspect ratio kept (a wide image is centred with white above and below).

    A row without images is its label alone (a caption or legend line).

    Returns:
        (H, W, 3) uint8 RGB on a white background.
    """
    if not rows:
        raise ValueError("image_grid: no rows")
    ncol = max(1, max(len(imgs) for _, imgs in rows))
    heights = [label_h + (tile if len(imgs) else 0) for _, imgs in rows]
    tops = np.concatenate([[0], np.cumsum(heights)[:-1]]).astype(int)
    canvas = np.full((sum(heights), ncol * tile, 3), 255, np.uint8)
    for (label, imgs), y in zip(rows, tops):
        cv2.putText(canvas, label, (4, y + label_h - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        for c, img in enumerate(imgs):
            im = np.asarray(img)
            if im.ndim == 2:
                im = np.repeat(im[..., None], 3, -1)
            if im.dtype != np.uint8:
                im = (np.clip(im, 0, 1) * 255).astype(np.uint8)
            h, w = im.shape[:2]
            f = tile / max(h, w)  # fit the tile, keeping the aspect ratio (centred on white)
            th, tw = max(1, round(h * f)), max(1, round(w * f))
            oy, ox = y + label_h + (tile - th) // 2, c * tile + (tile - tw) // 2
            interp = cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR
            canvas[oy : oy + th, ox : ox + tw] = cv2.resize(np.ascontiguousarray(im), (tw, th), interpolation=interp)
    return canvas


def write_png(path, image: np.ndarray):
    """Write an (H, W, 3) uint8 RGB image (or (H, W) grey) as PNG atomically, creating the folder.

    Returns:
        The path written.

    Raises:
        OSError: the image cannot be encoded or the file cannot be written.
    """
    from pathlib import Path

    from pgpose.record.atomic import atomic_write_bytes

    p = Path(path)
    im = np.asarray(image)
    if im.ndim == 3:
        im = cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", im)
    if not ok:
        raise OSError(0, "could not encode the image as PNG", str(p))
    p.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_bytes(p, buf.tobytes())
