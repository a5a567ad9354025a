"""The synthetic generator, checked with an independent minimal reader (np.loadtxt + cv2 only)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from pgpose.data.synth import FAMILIES, choose_families, generate, make_shape
from pgpose.data.synth.cameras import Crop, look_at
from pgpose.data.synth.contact_sheet import box_edges
from pgpose.data.synth.materials import random_lighting
from pgpose.data.synth.renderer import RayCaster
from pgpose.errors import ConfigError
from pgpose.types import Camera

SMALL = dict(frames_ref=3, frames_test=3, size=80, progress=False, workers=1, full_size=(320, 240))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("synth")
    generate(root, 2, seed=3, shapes=["mug", "hammer"], **SMALL)
    return root


# --- an independent reader: nothing from pgpose ---------------------------------------------------
def _K_from_intrinsics(path: Path) -> np.ndarray:
    vals = dict(line.split(":") for line in path.read_text().splitlines() if line.strip())
    f = {k.strip(): float(v) for k, v in vals.items()}
    return np.array([[f["fx"], 0, f["cx"]], [0, f["fy"], f["cy"]], [0, 0, 1]])


def _project(K: np.ndarray, T: np.ndarray, X: np.ndarray) -> np.ndarray:
    p = (X @ T[:3, :3].T + T[:3, 3]) @ K.T
    return p[:, :2] / p[:, 2:]


def _frames(root: Path):
    for obj in sorted(p for p in root.iterdir() if p.is_dir()):
        box = np.loadtxt(obj / "box3d_corners.txt")
        for seq in sorted(p for p in obj.iterdir() if (p / "color").is_dir()):
            K_full = _K_from_intrinsics(seq / "intrinsics.txt")
            for img_path in sorted((seq / "color").glob("*.png")):
                i = img_path.stem
                yield dict(
                    box=box, K_full=K_full,
                    K=np.loadtxt(seq / "intrin_ba" / f"{i}.txt"), T=np.loadtxt(seq / "poses_ba" / f"{i}.txt"),
                    reproj=np.loadtxt(seq / "reproj_box" / f"{i}.txt"),
                    img=cv2.imread(str(img_path)), full=cv2.imread(str(seq / "color_full" / f"{i}.png")),
                    mask=cv2.imread(str(seq / "mask" / f"{i}.png"), cv2.IMREAD_GRAYSCALE),
                )


def test_layout_and_names(dataset: Path) -> None:
    objs = sorted(p.name for p in dataset.iterdir())
    assert objs == ["0001-mug-mug", "0002-hammer-tool"]
    mug = dataset / "0001-mug-mug"
    for rel in ("box3d_corners.txt", "model_eval.ply", "diameter.txt", "meta.json", "contact_sheet.png", "mug-1", "mug-2"):
        assert (mug / rel).exists(), rel
    assert '"symmetric": false' in (mug / "meta.json").read_text()
    assert not list(dataset.glob(".*tmp"))


def test_box_projection_lands_on_mask(dataset: Path) -> None:
    n = 0
    for f in _frames(dataset):
        uv = _project(f["K"], f["T"], f["box"])
        np.testing.assert_allclose(uv, f["reproj"], atol=1e-4)
        mask = f["mask"] > 127
        assert f["img"].shape == (80, 80, 3) and mask.shape == (80, 80) and set(np.unique(f["mask"])) <= {0, 255}
        assert mask.sum() > 30
        hull = np.zeros_like(f["mask"])
        cv2.fillConvexPoly(hull, cv2.convexHull(np.round(uv - 0.5).astype(np.int32)), 255)
        hull = cv2.dilate(hull, np.ones((3, 3), np.uint8)) > 0
        assert (mask & ~hull).sum() <= 2, "mask pixels outside the projected box"
        ys, xs = np.nonzero(mask)
        c = (float(xs.mean() + 0.5), float(ys.mean() + 0.5))
        assert cv2.pointPolygonTest(cv2.convexHull(uv.astype(np.float32)), c, False) > 0
        n += 1
    assert n == 12


def test_full_frame_consistent_with_crop(dataset: Path) -> None:
    for f in _frames(dataset):
        K, Kf = f["K"], f["K_full"]
        s = K[0, 0] / Kf[0, 0]
        assert K[1, 1] / Kf[1, 1] == pytest.approx(s)
        offset = Kf[:2, 2] - K[:2, 2] / s  # crop corner in full-frame pixels
        uv_full = _project(Kf, f["T"], f["box"])
        np.testing.assert_allclose((uv_full - offset) * s, f["reproj"], atol=1e-4)
        assert uv_full.min() >= 0 and uv_full[:, 0].max() <= 320 and uv_full[:, 1].max() <= 240
        # the full frame resampled into the crop shows the same object pixels
        M = np.array([[1 / s, 0, offset[0] + 0.5 / s - 0.5], [0, 1 / s, offset[1] + 0.5 / s - 0.5]])
        warped = cv2.warpAffine(f["full"], M, (80, 80), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        inner = cv2.erode((f["mask"] > 127).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        if inner.sum() > 20:
            diff = np.abs(warped.astype(float) - f["img"].astype(float))[inner].mean()
            assert diff < 20, diff


def _hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_identical_different_seed_differs(tmp_path: Path) -> None:
    opts = dict(SMALL, frames_ref=2, frames_test=2, size=48, shapes=["box"])
    generate(tmp_path / "a", 1, seed=11, **opts)
    generate(tmp_path / "b", 1, seed=11, **dict(opts, workers=2))
    generate(tmp_path / "c", 1, seed=12, **opts)
    a, b, c = (_hashes(tmp_path / x) for x in "abc")
    assert a == b and len(a) > 20
    assert a.keys() == c.keys()
    changed = [k for k in a if a[k] != c[k]]
    assert "0001-box-carton/box-1/color/0.png" in changed and "0001-box-carton/box3d_corners.txt" in changed


def test_family_choice() -> None:
    fams = choose_families(10, seed=0)
    assert len(set(fams[: len(FAMILIES)])) == len(FAMILIES) and fams[len(FAMILIES)] == fams[0]
    assert choose_families(3, seed=0) != choose_families(3, seed=1)
    with pytest.raises(ConfigError, match="known"):
        choose_families(1, 0, ["sphere"])


@pytest.mark.parametrize("family", list(FAMILIES))
def test_shapes(family: str) -> None:
    s = make_shape(family, np.random.default_rng(0))
    ext = s.vertices.max(0) - s.vertices.min(0)
    assert 0.07 < ext.max() < 0.26
    np.testing.assert_allclose(s.vertices.min(0) + s.vertices.max(0), 0, atol=1e-9)
    assert s.symmetric == (family in ("cylinder", "bottle", "tube"))
    assert len(box_edges(s.box3d())) == 12


def test_render_pixel_convention_matches_camera_scaled() -> None:
    """Rendering at 2x with Camera.scaled(2) and downsampling gives the 1x silhouette."""
    caster = RayCaster(make_shape("box", np.random.default_rng(1)))
    light = random_lighting(np.random.default_rng(0))
    cam = Camera(np.array([[150.0, 0, 37.3], [0, 150.0, 29.1], [0, 0, 1]]), 64, 64)
    T = look_at(np.array([0.3, -0.2, 0.25]), np.zeros(3))
    lo = caster.render(cam.K, T, 64, 64, light, antialias=False).coverage
    cam2 = cam.scaled(2)
    hi = caster.render(cam2.K, T, cam2.width, cam2.height, light, antialias=False).coverage
    down = cv2.resize(hi, (64, 64), interpolation=cv2.INTER_AREA)
    assert np.abs(down - lo).mean() < 0.02
    # a pure crop shifts the image by whole pixels
    crop = Crop(10.0, 6.0, 40.0, 40)
    shifted = caster.render(crop.camera(cam).K, T, 40, 40, light, antialias=False).coverage
    np.testing.assert_array_equal(shifted, lo[6:46, 10:50])


def test_occluder_removed_from_mask(tmp_path: Path) -> None:
    from pgpose.data.synth.backgrounds import test_background
    from pgpose.data.synth.frames import FrameSpec, render_frame
    from pgpose.data.synth.occluders import Occluder

    shape = make_shape("wedge", np.random.default_rng(2))
    cam = Camera(np.array([[300.0, 0, 80], [0, 300.0, 60], [0, 0, 1]]), 160, 120)
    T = look_at(np.array([0.25, -0.3, 0.3]), np.zeros(3))
    bg = test_background(np.random.default_rng(0), (160, 120))
    crop = Crop(30.0, 10.0, 100.0, 50)
    args = (RayCaster(shape), cam, random_lighting(np.random.default_rng(0)), shape.box3d())
    free = render_frame(args[0], FrameSpec(T, crop, bg, None, 0, 0.0), *args[1:])
    occ = Occluder(((70.0, 0.0), (200.0, 0.0), (200.0, 200.0), (70.0, 200.0)), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    hidden = render_frame(args[0], FrameSpec(T, crop, bg, occ, 0, 0.0), *args[1:])
    # the occluder covers full-frame x >= 70, i.e. crop x >= (70 - 30) / 2 = 20
    assert free.mask[:, 21:].any() and not hidden.mask[:, 21:].any()
    np.testing.assert_array_equal(hidden.mask[:, :19], free.mask[:, :19])
    assert (hidden.crop[:, 21:, 0] == 255).all() and (hidden.full[:, 71:, 0] == 255).all()
