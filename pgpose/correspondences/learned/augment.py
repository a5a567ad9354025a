"""Training crops from the render bank: backgrounds, occluders, relighting, photometric noise.

Everything here is vectorised over a batch (NumPy/PyTorch on the CPU) and driven by one
``numpy.random.Generator``, so the same seed gives the same batches.

* **Backgrounds**: a pool of tiles cut from the photographs bundled with scikit-image (random
  crop, scale, flip; grey photos colourised with random palettes) and procedural textures
  (smooth noise, stripes, gradients, checkerboards, flat colours) and *dead-leaves clutter*
  (:func:`dead_leaves`: stacked discs and polygons of power-law sizes with flat or shaded fills,
  a share of them in the object's own colours, so that object-coloured things beside the object
  are in the training distribution as background). The photos behind the
  synthetic *test* frames (:data:`pgpose.data.synth.backgrounds.TEST_PHOTOS`) are left out so a
  benchmark on synthetic data does not see its own backgrounds in training.
* **Relighting**: the record colour (which has the reference lighting baked in) is linearised and
  shaded again with the rendered camera-frame normals: ambient + Lambert from 1-2 random
  directional lights + a Blinn-Phong lobe, with random light colours.
* **Occluders**: random polygons and ellipses filled with another tile or a flat colour; where
  they cover the object the mask and coordinate targets are removed.
* **Photometric**: brightness, contrast, gamma, per-channel gain, blur and sensor noise.
"""

from __future__ import annotations

import math
from functools import cache

import cv2
import numpy as np
import torch

from pgpose.correspondences.learned.bank import RenderBank

#: scikit-image photos used for training backgrounds (none of the synthetic test photos).
TRAIN_PHOTOS = ("grass", "retina", "colorwheel", "logo", "page", "text", "clock", "cell",
                "shepp_logan_phantom", "microaneurysms", "checkerboard", "binary_blobs")


@cache
def _photo(name: str) -> np.ndarray:
    """A bundled photo as (H, W, 3) float32 in [0, 1] (or (H, W) for grey photos)."""
    import skimage.data

    fn = getattr(skimage.data, name)
    # binary_blobs is generated at random unless seeded: unseeded, every process trained on other tiles
    img = np.asarray(fn(rng=0) if name == "binary_blobs" else fn())
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if img.ndim == 3:
        img = img[..., :3]
    return img.astype(np.float32) / 255.0


def _palette(gray: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Colourise a grey image with a random 3-stop colour ramp. Shape: (H, W) -> (H, W, 3)."""
    stops = rng.random((3, 3)).astype(np.float32)
    t = np.clip(gray, 0, 1)[..., None] * 2
    return np.where(t < 1, stops[0] + (stops[1] - stops[0]) * t, stops[1] + (stops[2] - stops[1]) * (t - 1))


def _procedural(size: int, rng: np.random.Generator) -> np.ndarray:
    """One procedural texture tile, (size, size, 3) float32 in [0, 1]."""
    kind = rng.integers(5)
    c0, c1 = rng.random(3).astype(np.float32), rng.random(3).astype(np.float32)
    v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size
    ang = rng.uniform(0, math.pi)
    w = u * math.cos(ang) + v * math.sin(ang)
    if kind == 0:  # smooth multi-octave noise
        acc = np.zeros((size, size), np.float32)
        for octave in range(int(rng.integers(1, 4))):
            n = int(rng.integers(2, 6)) * 2**octave
            acc += cv2.resize(rng.random((n, n)).astype(np.float32), (size, size), interpolation=cv2.INTER_CUBIC) / 2**octave
        t = (acc - acc.min()) / max(float(np.ptp(acc)), 1e-6)
    elif kind == 1:  # stripes
        t = 0.5 + 0.5 * np.sin(2 * math.pi * rng.uniform(2, 14) * w)
        if rng.random() < 0.5:
            t = (t > 0.5).astype(np.float32)
    elif kind == 2:  # gradient
        t = (w - w.min()) / max(float(np.ptp(w)), 1e-6)
    elif kind == 3:  # checkerboard
        f = rng.uniform(3, 12)
        w2 = -u * math.sin(ang) + v * math.cos(ang)
        t = ((np.floor(w * f) + np.floor(w2 * f)) % 2).astype(np.float32)
    else:  # flat colour with a faint noise
        t = rng.random((size, size)).astype(np.float32) * 0.1
    return np.clip(c0 + (c1 - c0) * t[..., None], 0, 1).astype(np.float32)


def _photo_tile(size: int, rng: np.random.Generator) -> np.ndarray:
    """A random crop of a training photo, resized to (size, size, 3) float32."""
    img = _photo(TRAIN_PHOTOS[int(rng.integers(len(TRAIN_PHOTOS)))])
    h, w = img.shape[:2]
    side = int(rng.uniform(0.25, 1.0) * min(h, w))
    y, x = int(rng.integers(h - side + 1)), int(rng.integers(w - side + 1))
    tile = cv2.resize(np.ascontiguousarray(img[y:y + side, x:x + side]), (size, size), interpolation=cv2.INTER_AREA)
    if tile.ndim == 2 or rng.random() < 0.3:
        tile = _palette(tile if tile.ndim == 2 else tile.mean(-1), rng)
    if rng.random() < 0.5:
        tile = tile[:, ::-1]
    return np.ascontiguousarray(tile, dtype=np.float32)


def dead_leaves(size: int, rng: np.random.Generator, palette: np.ndarray | None = None, palette_p: float = 0.3,
                shapes: int = 80) -> np.ndarray:
    """A dead-leaves clutter tile: discs and polygons stacked back to front.

    Radii follow a power law (density ~ r^-2 between 3 % and 50 % of the tile), which gives the
    occlusion edges and the spread of scales of cluttered scenes; each shape is a flat colour
    or a linear shading ramp between two colours.

    Args:
        size: tile side in pixels.
        rng: random generator.
        palette: (P, 3) float colours in [0, 1] (e.g. the object's own); each shape takes one,
            jittered, with probability ``palette_p`` (others are uniform random colours).
        palette_p: probability of a palette colour.
        shapes: number of shapes.

    Returns:
        (size, size, 3) float32 in [0, 1].
    """
    def colour() -> np.ndarray:
        if palette is not None and len(palette) and rng.random() < palette_p:
            c = palette[int(rng.integers(len(palette)))] + rng.normal(0.0, 0.04, 3)
        else:
            c = rng.random(3)
        return np.clip(c, 0, 1).astype(np.float32)

    img = np.empty((size, size, 3), np.float32)
    img[:] = colour()
    v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size
    r_lo, r_hi = 0.03 * size, 0.5 * size
    # inverse CDF of p(r) ~ r^-2 on [r_lo, r_hi]
    q = rng.random(shapes)
    radii = 1.0 / (1.0 / r_lo - q * (1.0 / r_lo - 1.0 / r_hi))
    canvas = np.zeros((size, size), np.uint8)
    for r in np.sort(radii)[::-1]:  # large shapes behind small ones
        canvas[:] = 0
        cx, cy = rng.uniform(-0.1, 1.1, 2) * size
        if rng.random() < 0.5:
            cv2.circle(canvas, (int(cx), int(cy)), max(1, int(r)), 1, -1)
        else:
            n = int(rng.integers(3, 8))
            ang = np.sort(rng.uniform(0, 2 * math.pi, n))
            rad = r * rng.uniform(0.5, 1.3, n)
            pts = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], 1).round().astype(np.int32)
            cv2.fillPoly(canvas, [pts], 1)
        inside = canvas.astype(bool)
        if not inside.any():
            continue
        c0 = colour()
        if rng.random() < 0.5:  # shaded: a ramp towards a darker / lighter version
            ang = rng.uniform(0, 2 * math.pi)
            t = (u[inside] * math.cos(ang) + v[inside] * math.sin(ang)) * size / (2 * max(r, 1.0))
            t = (t - t.min())[:, None]
            c1 = np.clip(c0 * rng.uniform(0.4, 1.4), 0, 1)
            img[inside] = np.clip(c0 + (c1 - c0) * np.minimum(t, 1.0), 0, 1)
        else:
            img[inside] = c0
    return img


def background_pool(size: int, n: int, rng: np.random.Generator, photo_fraction: float = 0.6,
                    clutter_fraction: float = 0.0, palette: np.ndarray | None = None) -> torch.Tensor:
    """``n`` background tiles: photos, dead-leaves clutter and procedural textures mixed.

    Args:
        size: tile side in pixels.
        n: number of tiles.
        rng: random generator.
        photo_fraction: share of photo tiles.
        clutter_fraction: share of :func:`dead_leaves` tiles (the rest are procedural textures;
            with 0 the pool is drawn exactly as before the clutter existed).
        palette: (P, 3) colours in [0, 1] the clutter partly takes (the object's own).

    Returns:
        (n, 3, size, size) float32 in [0, 1].
    """
    tiles = []
    for _ in range(n):
        x = rng.random()
        if x < photo_fraction:
            tiles.append(_photo_tile(size, rng))
        elif x < photo_fraction + clutter_fraction:
            tiles.append(dead_leaves(size, rng, palette))
        else:
            tiles.append(_procedural(size, rng))
    return torch.from_numpy(np.stack(tiles)).permute(0, 3, 1, 2).contiguous()


def object_palette(bank: RenderBank, rng: np.random.Generator, n: int = 64) -> np.ndarray:
    """``n`` colours of the object, sampled from the bank's opaque pixels. Shape: (n, 3) in [0, 1].

    An object with no opaque pixel in the bank gives an empty (0, 3) palette.
    """
    opaque = bank.alpha > 200
    if not opaque.any():
        return np.zeros((0, 3), np.float32)
    cols = bank.rgb[opaque]
    return cols[rng.integers(len(cols), size=n)].astype(np.float32) / 255.0


def relight(rgb: torch.Tensor, normals: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """Shade the record colour again under random directional lights.

    The record colour (reference shading baked in) is linearised (gamma 2, cheap and close
    enough for augmentation) and multiplied by a new
    shading: ambient + Lambert from two directional lights (mostly from the camera's side) with
    random colours and intensities, plus a Blinn-Phong lobe of random strength and sharpness.

    Args:
        rgb: sRGB colour in [0, 1].
        normals: unit camera-frame normals facing the camera (z < 0); 0 off the object.
        rng: random generator.

    Returns:
        Relit sRGB colour in [0, 1] (pixels without a normal keep their colour).

    Shape:
        rgb (B, 3, H, W), normals (B, 3, H, W) -> (B, 3, H, W)
    """
    B, _, H, W = rgb.shape
    nflat = normals.permute(0, 2, 3, 1).reshape(B, H * W, 3)

    def arr(x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))

    lin = rgb * rgb
    total = arr(rng.uniform(0.1, 0.45, (B, 1, 1, 1)) * rng.uniform(0.85, 1.15, (B, 3, 1, 1))).expand_as(lin).clone()
    ks = arr(rng.uniform(0.0, 0.5, (B, 1, 1, 1)))
    shin = arr(rng.uniform(8, 80, (B, 1, 1, 1)))
    spec_rgb = torch.zeros_like(lin)
    for k in range(2):
        d = rng.normal(size=(B, 3))
        d[:, 2] = -np.abs(d[:, 2]) - 0.3  # mostly from the camera's side of the object
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        inten = rng.uniform(0.5, 1.2, B) if k == 0 else rng.uniform(0.0, 0.5, B)
        col = arr((inten[:, None] * rng.uniform(0.8, 1.2, (B, 3))).reshape(B, 3, 1, 1))
        ndl = (nflat @ arr(d)[:, :, None]).view(B, 1, H, W)
        total.addcmul_(ndl.clamp_min(0), col)
        h = d + [0.0, 0.0, -1.0]
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        ndh = (nflat @ arr(h)[:, :, None]).view(B, 1, H, W).clamp_(1e-4, 1)
        spec = torch.exp(shin * torch.log(ndh)) * ks * (ndl > 0)
        spec_rgb.addcmul_(spec, col)
    out = lin.mul_(total).mul_(1.4).add_(spec_rgb).clamp_(0, 1).sqrt_()
    has_n = normals.abs().sum(1, keepdim=True) > 0
    return torch.where(has_n, out, rgb)


def occluder_masks(obj_masks: np.ndarray, rng: np.random.Generator, p: float) -> np.ndarray:
    """Random polygon/ellipse occluders overlapping the objects.

    Args:
        obj_masks: (B, H, W) bool object masks (where occluders are placed).
        rng: random generator.
        p: probability that a sample gets an occluder.

    Returns:
        (B, H, W) bool occluder masks (all False for samples without one).
    """
    B, H, W = obj_masks.shape
    out = np.zeros((B, H, W), np.uint8)
    for b in range(B):
        if rng.random() >= p:
            continue
        ys, xs = np.nonzero(obj_masks[b])
        if len(xs) == 0:
            continue
        k = int(rng.integers(len(xs)))
        cx, cy = xs[k], ys[k]
        ext = max(np.ptp(xs), np.ptp(ys), 4)
        r = rng.uniform(0.15, 0.5) * ext
        if rng.random() < 0.5:
            n = int(rng.integers(3, 8))
            ang = np.sort(rng.uniform(0, 2 * math.pi, n))
            rad = r * rng.uniform(0.5, 1.5, n)
            pts = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], 1).round().astype(np.int32)
            cv2.fillPoly(out[b], [pts], 1)
        else:
            axes = (max(1, int(r * rng.uniform(0.5, 1.5))), max(1, int(r * rng.uniform(0.3, 1.0))))
            cv2.ellipse(out[b], (int(cx), int(cy)), axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return out.astype(bool)


def _blur(img: torch.Tensor, sigma: np.ndarray) -> torch.Tensor:
    """Per-sample Gaussian blur with OpenCV. Shape: (B, 3, H, W) -> (B, 3, H, W)."""
    x = img.permute(0, 2, 3, 1).contiguous().numpy()
    out = np.stack([cv2.GaussianBlur(x[b], (0, 0), float(sigma[b])) for b in range(len(x))])
    return torch.from_numpy(out).permute(0, 3, 1, 2)


def photometric(img: torch.Tensor, rng: np.random.Generator, strength: float = 1.0) -> torch.Tensor:
    """Brightness, contrast, gamma, per-channel gain, blur and noise.

    Args:
        img: images in [0, 1].
        rng: random generator.
        strength: scales every augmentation range (0 = none).

    Returns:
        Augmented images in [0, 1].

    Shape:
        img (B, 3, H, W) -> (B, 3, H, W)
    """
    B = img.shape[0]

    def u(lo: float, hi: float, shape: tuple[int, ...] = (B, 1, 1, 1)) -> torch.Tensor:
        mid = (lo + hi) / 2
        return torch.from_numpy(rng.uniform(mid - (mid - lo) * strength, mid + (hi - mid) * strength, shape).astype(np.float32))

    mean = img.mean(dim=(1, 2, 3), keepdim=True)
    contrast = u(0.6, 1.4)
    gain = u(0.6, 1.4) * u(0.75, 1.25, (B, 3, 1, 1))
    img = ((img - mean) * contrast + mean).mul_(gain).clamp_(1e-4, 1).pow_(u(0.7, 1.4))
    sigma = rng.uniform(0.4, 1.3, B)
    blur = np.nonzero(rng.random(B) < 0.35 * strength)[0]
    if len(blur):
        img[blur] = _blur(img[blur], sigma[blur])
    gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
    noise = torch.randn(img.shape, generator=gen)
    return img.add_(noise.mul_(u(0.0, 0.05))).clamp_(0, 1)


def make_batch(bank: RenderBank, idx: np.ndarray, pool: torch.Tensor, rng: np.random.Generator, *,
               relight_p: float = 0.8, occlude_p: float = 0.35, strength: float = 1.0) -> dict[str, torch.Tensor]:
    """Compose one training batch from bank entries.

    Args:
        bank: the render bank.
        idx: (B,) bank indices.
        pool: (P, 3, H, W) background tiles (:func:`background_pool`).
        rng: random generator.
        relight_p: probability of relighting a sample.
        occlude_p: probability of an occluder.
        strength: photometric augmentation strength.

    Returns:
        ``image`` (B, 3, H, W) float32 in [0, 1]; ``mask`` (B, H, W) float32 visible-object
        target; ``coords`` (B, 3, H, W) float32 normalised object coordinates (0 off the object);
        ``occluder`` (B, H, W) bool.
    """
    B = len(idx)
    rgb = torch.from_numpy(bank.rgb[idx]).permute(0, 3, 1, 2).float().div_(255.0).contiguous()
    alpha = torch.from_numpy(bank.alpha[idx]).float()[:, None].div_(255.0)
    # float16 -> float32 in torch (fast), channels first
    coords = torch.from_numpy(bank.coords[idx]).permute(0, 3, 1, 2).float().contiguous()
    lit = np.nonzero(rng.random(B) < relight_p)[0]
    if len(lit):
        normals = torch.from_numpy(bank.normals[idx[lit]]).permute(0, 3, 1, 2).float().contiguous()
        rgb[lit] = relight(rgb[lit], normals, rng)
    bg = pool[rng.integers(len(pool), size=B)]
    flip = torch.from_numpy(rng.random(B) < 0.5).view(B, 1, 1, 1)
    bg = torch.where(flip, bg.flip(2), bg)
    bg = (bg * torch.from_numpy(rng.uniform(0.6, 1.3, (B, 3, 1, 1)).astype(np.float32))).clamp(0, 1)
    img = rgb * alpha + bg * (1 - alpha)
    obj = alpha[:, 0] > 0.5
    occ = torch.from_numpy(occluder_masks(obj.numpy(), rng, occlude_p))
    if occ.any():
        fill = pool[rng.integers(len(pool), size=B)]
        flat = torch.from_numpy(rng.random((B, 3, 1, 1)).astype(np.float32)).expand_as(fill)
        fill = torch.where(torch.from_numpy(rng.random(B) < 0.4).view(B, 1, 1, 1), flat, fill)
        img = torch.where(occ[:, None], fill, img)
    img = photometric(img, rng, strength)
    mask = (obj & ~occ).float()
    return {"image": img, "mask": mask, "coords": coords * mask[:, None], "occluder": occ}
