"""Small file helpers of the dataset writer and checker: atomic writes, PNG/JPEG probing.

Writes go to a temporary file in the target folder followed by :func:`os.replace`, so an
interrupted run never leaves a half-written image or matrix behind. PNGs are encoded with fixed
settings so that the same pixels always give the same bytes.
"""

from __future__ import annotations

import os
import struct
import tempfile
from pathlib import Path

import numpy as np

from pgpose.errors import DataError, ShapeError

#: zlib level of every PNG pgpose writes (fixed so that files are byte-identical across runs).
PNG_COMPRESSION = 1

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"IEND\xaeB`\x82"


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename (parents are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` atomically (see :func:`write_bytes_atomic`)."""
    write_bytes_atomic(path, text.encode("utf-8"))


def format_matrix(M: np.ndarray) -> str:
    """A matrix as whitespace-separated text rows (``np.loadtxt`` reads it back exactly enough)."""
    M = np.atleast_2d(np.asarray(M, dtype=np.float64))
    return "".join(" ".join(f"{v:.10g}" for v in row) + "\n" for row in M)


def encode_png(image: np.ndarray) -> bytes:
    """Encode an image as PNG bytes with fixed settings.

    Args:
        image: (H, W, 3) uint8 RGB or (H, W) uint8 grey.

    Returns:
        The PNG file content.

    Raises:
        ShapeError: the array is not uint8 (H, W) or (H, W, 3).
    """
    import cv2

    image = np.asarray(image)
    if image.dtype != np.uint8 or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise ShapeError(f"encode_png: expected uint8 (H, W) or (H, W, 3), got {image.dtype} {image.shape}")
    bgr = image if image.ndim == 2 else np.ascontiguousarray(image[..., ::-1])
    ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:  # pragma: no cover - OpenCV only fails on invalid arrays, excluded above
        raise ShapeError(f"encode_png: OpenCV could not encode an array of shape {image.shape}")
    return buf.tobytes()


def write_png(path: Path, image: np.ndarray) -> None:
    """Write an (H, W, 3) RGB or (H, W) grey uint8 image as PNG, atomically."""
    write_bytes_atomic(path, encode_png(image))


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) of a PNG or JPEG read from its header, with a cheap completeness check.

    PNGs must start with the PNG signature and an IHDR chunk and end with the IEND chunk (a
    truncated file fails); JPEGs must start with SOI and end with EOI.

    Raises:
        DataError: the file is missing, truncated or not a PNG/JPEG.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(24)
            f.seek(max(0, size - 12))
            tail = f.read()
    except FileNotFoundError:
        raise DataError(path, "image file not found") from None
    if head.startswith(_PNG_SIGNATURE):
        if head[12:16] != b"IHDR" or len(head) < 24:
            raise DataError(path, "not a readable PNG (no IHDR header chunk)")
        if not tail.endswith(_PNG_IEND):
            raise DataError(path, "not a readable PNG (truncated: no IEND chunk at the end)")
        w, h = struct.unpack(">II", head[16:24])
        return int(w), int(h)
    if head.startswith(b"\xff\xd8"):
        if not tail.rstrip(b"\x00").endswith(b"\xff\xd9"):
            raise DataError(path, "not a readable JPEG (truncated: no end-of-image marker)")
        return _jpeg_size(path)
    raise DataError(path, "not a readable image (expected a PNG or JPEG file)")


def _jpeg_size(path: Path) -> tuple[int, int]:
    """Walk the JPEG's marker segments from the start of the file to its first start-of-frame
    and read the size there (segments are skipped by seeking, so large EXIF or XMP blocks before
    it cost nothing). The size is that of the stored pixels, before any EXIF orientation, as
    :func:`pgpose.types.read_image` reads them."""
    with open(path, "rb") as f:
        f.seek(2)
        while f.read(1) == b"\xff":
            m = f.read(1)
            while m == b"\xff":  # fill bytes before a marker
                m = f.read(1)
            if not m:
                break
            marker = m[0]
            if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # markers without a length
                continue
            if marker in (0xD9, 0xDA):  # end of image, or scan data before any frame header
                break
            raw = f.read(2)
            if len(raw) < 2 or (seg_len := struct.unpack(">H", raw)[0]) < 2:
                break
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                sof = f.read(5)
                if len(sof) < 5:
                    break
                h, w = struct.unpack(">HH", sof[1:5])
                return int(w), int(h)
            f.seek(seg_len - 2, 1)
    raise DataError(path, "not a readable JPEG (no frame header before the image data)")


def decode_ok(path: Path) -> bool:
    """Whether OpenCV can fully decode the image at ``path``."""
    import cv2

    data = np.fromfile(str(path), dtype=np.uint8)
    return data.size > 0 and cv2.imdecode(data, cv2.IMREAD_UNCHANGED) is not None
