"""Contact sheets: a grid of crops with the projected 3D box drawn on them."""

from __future__ import annotations

import cv2
import numpy as np


def box_edges(box3d: np.ndarray) -> list[tuple[int, int]]:
    """The 12 edges of a box given by its 8 corners in any order.

    The box's axes are the right singular vectors of the centred corners; two corners share an
    edge when their sign patterns along those axes differ in exactly one place.

    Shape:
        box3d (8, 3) -> 12 index pairs.
    """
    v = np.asarray(box3d, dtype=np.float64)
    v = v - v.mean(0)
    _, _, axes = np.linalg.svd(v, full_matrices=False)
    signs = np.sign(v @ axes.T)
    return [(i, j) for i in range(8) for j in range(i + 1, 8) if int((signs[i] != signs[j]).sum()) == 1]


def draw_box(image: np.ndarray, box_uv: np.ndarray, edges: list[tuple[int, int]], color=(0, 255, 0), thickness: int = 1) -> np.ndarray:
    """Draw projected box edges on a copy of an (H, W, 3) uint8 image.

    Args:
        image: (H, W, 3) uint8 RGB.
        box_uv: (8, 2) projected corners (pixel-edge convention).
        edges: corner index pairs, e.g. from :func:`box_edges`.
        color: RGB line colour.
        thickness: line width in pixels.
    """
    out = image.copy()
    shift = 4
    pts = np.round((np.asarray(box_uv) - 0.5) * (1 << shift)).astype(np.int64)
    for i, j in edges:
        cv2.line(out, tuple(int(x) for x in pts[i]), tuple(int(x) for x in pts[j]), color, thickness, cv2.LINE_AA, shift)
    return out


def contact_sheet(rows: list[tuple[str, list[tuple[np.ndarray, np.ndarray]]]], box3d: np.ndarray, tile: int = 192) -> np.ndarray:
    """A grid of crops with their projected boxes, one labelled row per sequence.

    Args:
        rows: ``(label, [(crop (S, S, 3) uint8, box_uv (8, 2)), ...])`` per row.
        box3d: (8, 3) box corners (only used to find the edges).
        tile: side of each tile in pixels.

    Returns:
        (rows * (tile + 18), cols * tile, 3) uint8 RGB image.
    """
    edges = box_edges(box3d)
    cols = max(len(items) for _, items in rows)
    label_h = 18
    sheet = np.full((len(rows) * (tile + label_h), cols * tile, 3), 255, np.uint8)
    for r, (label, items) in enumerate(rows):
        y = r * (tile + label_h)
        cv2.putText(sheet, label, (4, y + 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        for c, (img, uv) in enumerate(items):
            s = tile / img.shape[0]
            small = cv2.resize(img, (tile, tile), interpolation=cv2.INTER_AREA)
            sheet[y + label_h : y + label_h + tile, c * tile : (c + 1) * tile] = draw_box(small, np.asarray(uv) * s, edges)
    return sheet
