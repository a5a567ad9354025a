"""Core data types: cameras, frames, sequences and objects.

Conventions (DESIGN.md §3): OpenCV pinhole camera (x right, y down, z forward); poses are
``T_cam_obj`` (4x4, object to camera, metres); intrinsics are a full 3x3 ``K`` whose principal
point may lie anywhere. Arrays in this module are NumPy float64; rendering code converts to
float32 tensors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pgpose.errors import DataError, ShapeError


def check_K(K: np.ndarray, where: str = "K") -> np.ndarray:
    """Validate a 3x3 pinhole intrinsic matrix and return it as float64.

    Raises:
        ShapeError: not 3x3, non-finite, non-positive focal lengths or last row not (0, 0, 1).
    """
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ShapeError(f"{where}: expected a 3x3 intrinsic matrix, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ShapeError(f"{where}: intrinsic matrix has non-finite entries")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ShapeError(f"{where}: focal lengths must be positive, got fx={K[0, 0]:g}, fy={K[1, 1]:g}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0], atol=1e-6):
        raise ShapeError(f"{where}: last row of K must be [0 0 1], got {K[2].tolist()}")
    return K


def check_pose(T: np.ndarray, where: str = "pose", atol: float = 1e-3) -> np.ndarray:
    """Validate a 4x4 rigid transform (orthonormal rotation with det +1) and return it as float64.

    Raises:
        ShapeError: wrong shape, non-finite values, last row not (0,0,0,1) or rotation not
            orthonormal with determinant +1 (within ``atol``).
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ShapeError(f"{where}: expected a 4x4 pose matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ShapeError(f"{where}: pose has non-finite entries")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise ShapeError(f"{where}: last row must be [0 0 0 1], got {T[3].tolist()}")
    R = T[:3, :3]
    err = np.abs(R @ R.T - np.eye(3)).max()
    det = float(np.linalg.det(R))
    if err > atol or abs(det - 1.0) > atol:
        raise ShapeError(f"{where}: rotation is not orthonormal with det 1 (|RR^T-I|max={err:.2g}, det={det:.4g})")
    return T


@dataclass
class Camera:
    """A pinhole camera with an image size.

    Attributes:
        K: (3, 3) intrinsics in pixels.
        width: image width in pixels.
        height: image height in pixels.
    """

    K: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        self.K = check_K(self.K, "Camera.K")
        self.width, self.height = int(self.width), int(self.height)
        if self.width <= 0 or self.height <= 0:
            raise ShapeError(f"Camera: image size must be positive, got {self.width}x{self.height}")

    def scaled(self, sx: float, sy: float | None = None) -> Camera:
        """The same camera after resizing the image by ``(sx, sy)`` (pixel-edge convention)."""
        sy = sx if sy is None else sy
        K = self.K.copy()
        K[0] *= sx
        K[1] *= sy
        return Camera(K, round(self.width * sx), round(self.height * sy))

    def cropped(self, x0: float, y0: float, w: int, h: int) -> Camera:
        """The camera of the crop whose top-left pixel corner is ``(x0, y0)`` and size ``w x h``."""
        K = self.K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        return Camera(K, w, h)


def read_image(path: Path) -> np.ndarray:
    """Read an image file as (H, W, 3) uint8 RGB, its pixels as stored (no EXIF rotation).

    Raises:
        DataError: the file is missing or not a readable image.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise DataError(path, "image file not found")
    # The stored pixels, as intrinsics and masks refer to them: a JPEG's EXIF orientation is not applied.
    img = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if img is None:
        raise DataError(path, "not a readable image (expected PNG or JPEG)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_mask(path: Path) -> np.ndarray:
    """Read a mask image as (H, W) bool.

    Foreground is every pixel above half the mask's largest value, so 0/255 and 0/1 label
    masks, 8- and 16-bit, read alike (a soft 0-255 mask is cut at 127.5); a colour mask is read
    by its brightest channel (an alpha channel is ignored).

    Raises:
        DataError: the file is missing or not a readable image.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise DataError(path, "mask file not found")
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None:
        raise DataError(path, "not a readable mask image (expected a PNG)")
    if m.ndim == 3:
        m = m[..., :3].max(axis=2)
    top = float(m.max()) if m.size else 0.0
    return m > (top / 2.0 if top > 1 else 0)


@dataclass
class Frame:
    """One image of a sequence; pixels are loaded lazily.

    Attributes:
        index: the frame index (file stem in the OnePose layout).
        image_path: path of the (crop) colour image.
        K: (3, 3) intrinsics of that image.
        T_cam_obj: (4, 4) object-to-camera pose, or None when unknown.
        mask_path: path of the object mask of the image, or None.
        full_image_path: path of the full camera frame the crop was cut from, or None.
        reproj_box: (8, 2) projected 3D box corners in the crop, or None.
    """

    index: int
    image_path: Path
    K: np.ndarray
    T_cam_obj: np.ndarray | None = None
    mask_path: Path | None = None
    full_image_path: Path | None = None
    reproj_box: np.ndarray | None = None

    def image(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB image."""
        return read_image(self.image_path)

    def mask(self) -> np.ndarray | None:
        """(H, W) bool object mask, or None when the frame has none."""
        return None if self.mask_path is None else read_mask(self.mask_path)

    def full_image(self) -> np.ndarray | None:
        """(H, W, 3) uint8 RGB full camera frame, or None."""
        return None if self.full_image_path is None else read_image(self.full_image_path)


@dataclass
class Sequence:
    """An ordered set of frames of one object.

    Attributes:
        name: folder name, e.g. ``cat-1``.
        path: the sequence folder.
        frames: frames sorted by index.
        full_K: (3, 3) intrinsics of the full camera frames (``intrinsics.txt``), or None.
        full_size: (width, height) of the full frames when known, or None.
    """

    name: str
    path: Path
    frames: list[Frame] = field(default_factory=list)
    full_K: np.ndarray | None = None
    full_size: tuple[int, int] | None = None

    @property
    def number(self) -> int:
        """The sequence number after the last ``-`` (1 is the reference sequence)."""
        return int(self.name.rsplit("-", 1)[1])

    def __len__(self) -> int:
        return len(self.frames)


@dataclass
class ObjectData:
    """One object folder of a OnePose-layout dataset.

    Attributes:
        object_id: the id prefix of the folder name (``0801`` in ``0801-cat-toy``).
        name: the object name (``cat``).
        category: the category (``toy``).
        path: the object folder.
        box3d: (8, 3) corners of the 3D bounding box in the object frame, metres.
        diameter: object diameter in metres.
        symmetric: whether ADD-S applies (rotational symmetry).
        model_path: path of the evaluation mesh/point cloud, or None.
        sequences: sequences sorted by number; the first (``-1``) is the reference.
    """

    object_id: str
    name: str
    category: str
    path: Path
    box3d: np.ndarray
    diameter: float
    symmetric: bool = False
    model_path: Path | None = None
    sequences: list[Sequence] = field(default_factory=list)

    @property
    def reference(self) -> Sequence:
        """The reference sequence (``<name>-1``)."""
        for s in self.sequences:
            if s.number == 1:
                return s
        raise DataError(self.path, f"no reference sequence '{self.name}-1' found")

    @property
    def tests(self) -> list[Sequence]:
        """The test sequences (``<name>-2``, ``<name>-3``, ...)."""
        return [s for s in self.sequences if s.number != 1]
