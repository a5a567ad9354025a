"""Materials, lights and Blinn-Phong shading of the synthetic objects.

Objects are low-texture: each part has one albedo. Shading is Lambertian plus a Blinn-Phong
specular lobe under a few directional lights and an ambient term, computed in linear RGB and
converted to sRGB for the images.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    """A uniform surface material.

    Attributes:
        albedo: (3,) linear RGB diffuse reflectance in [0, 1].
        specular: specular reflectance (0 = matte).
        shininess: Blinn-Phong exponent (larger = sharper highlights).
    """

    albedo: tuple[float, float, float]
    specular: float
    shininess: float


@dataclass(frozen=True)
class Light:
    """A directional light.

    Attributes:
        direction: (3,) unit vector from the surface towards the light, object frame.
        color: (3,) linear RGB radiance (colour times intensity).
    """

    direction: tuple[float, float, float]
    color: tuple[float, float, float]


@dataclass(frozen=True)
class Lighting:
    """The lights of one sequence.

    Attributes:
        lights: directional lights.
        ambient: (3,) linear RGB ambient radiance.
    """

    lights: tuple[Light, ...]
    ambient: tuple[float, float, float]


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] to linear RGB (any shape)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear RGB to sRGB in [0, 1], clipped (any shape)."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def random_material(rng: np.random.Generator, kind: str = "plastic") -> Material:
    """A plausible everyday material.

    Args:
        rng: random generator.
        kind: ``plastic`` (any hue, mid saturation), ``paper`` (matte, light), ``metal`` (grey,
            shiny), ``wood`` (brown, matte) or ``ceramic`` (light, glossy).
    """
    if kind == "metal":
        v = rng.uniform(0.45, 0.7)
        rgb, ks, shin = colorsys.hsv_to_rgb(rng.uniform(0.5, 0.65), rng.uniform(0.0, 0.08), v), rng.uniform(0.35, 0.6), rng.uniform(30, 80)
    elif kind == "wood":
        rgb, ks, shin = colorsys.hsv_to_rgb(rng.uniform(0.06, 0.1), rng.uniform(0.45, 0.7), rng.uniform(0.45, 0.7)), 0.08, 12.0
    elif kind == "paper":
        rgb, ks, shin = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0.05, 0.35), rng.uniform(0.7, 0.95)), 0.05, 8.0
    elif kind == "ceramic":
        rgb, ks, shin = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0.0, 0.5), rng.uniform(0.6, 0.95)), rng.uniform(0.3, 0.5), rng.uniform(40, 120)
    else:
        rgb, ks, shin = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0.35, 0.8), rng.uniform(0.4, 0.9)), rng.uniform(0.15, 0.4), rng.uniform(15, 60)
    return Material(tuple(float(x) for x in srgb_to_linear(np.array(rgb))), float(ks), float(shin))


def tinted(m: Material, rng: np.random.Generator, amount: float = 0.15) -> Material:
    """A subtly different colour of the same material (a cap, a lid)."""
    albedo = np.clip(np.array(m.albedo) * rng.uniform(1 - amount, 1 + amount, 3), 0.0, 1.0)
    return Material(tuple(float(x) for x in albedo), m.specular, m.shininess)


def random_lighting(rng: np.random.Generator, n_lights: int = 2, warmth: float = 0.0) -> Lighting:
    """Directional lights from the upper hemisphere with random colours and intensities.

    Args:
        rng: random generator.
        n_lights: number of directional lights.
        warmth: colour temperature shift in [-1, 1] (positive = warmer/yellower).
    """
    lights = []
    for k in range(n_lights):
        az = rng.uniform(0, 2 * np.pi)
        el = rng.uniform(np.radians(25), np.radians(80))
        d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        tint = np.array([1 + 0.25 * warmth, 1.0, 1 - 0.25 * warmth]) * rng.uniform(0.9, 1.1, 3)
        intensity = rng.uniform(0.6, 1.0) if k == 0 else rng.uniform(0.2, 0.45)
        lights.append(Light(tuple(float(x) for x in d), tuple(float(x) for x in tint * intensity)))
    ambient = rng.uniform(0.12, 0.28) * np.array([1 - 0.1 * warmth, 1.0, 1 + 0.1 * warmth])
    return Lighting(tuple(lights), tuple(float(x) for x in ambient))


def shade(
    normals: np.ndarray,
    view_dirs: np.ndarray,
    albedo: np.ndarray,
    specular: np.ndarray,
    shininess: np.ndarray,
    lighting: Lighting,
) -> np.ndarray:
    """Blinn-Phong shading of surface points.

    Args:
        normals: (N, 3) unit normals facing the viewer.
        view_dirs: (N, 3) unit vectors from the surface towards the camera.
        albedo: (N, 3) linear diffuse reflectance.
        specular: (N,) specular reflectance.
        shininess: (N,) Blinn-Phong exponents.
        lighting: the lights.

    Returns:
        (N, 3) linear RGB radiance.
    """
    out = albedo * np.asarray(lighting.ambient)
    for light in lighting.lights:
        ldir = np.asarray(light.direction)
        col = np.asarray(light.color)
        ndl = normals @ ldir
        lit = ndl > 0
        half = view_dirs + ldir
        half /= np.linalg.norm(half, axis=1, keepdims=True) + 1e-12
        ndh = np.clip(np.einsum("ij,ij->i", normals, half), 0.0, 1.0)
        spec = np.where(lit, specular * ndh**shininess, 0.0)
        out = out + albedo * (np.clip(ndl, 0.0, None)[:, None] * col) + spec[:, None] * col
    return out
