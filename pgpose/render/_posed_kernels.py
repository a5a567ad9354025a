"""Numba kernels of the posed projection: fixed Gaussians, the camera pose as the only variable.

See :mod:`pgpose.render.posed`. One loop over the Gaussians; everything per Gaussian stays in
registers. The maths is that of :mod:`pgpose.render.projection` (same culling, clamping,
low-pass, radius and bounds rules) with the Gaussian-side factors precomputed in the object
frame: ``M = Rq diag(s)`` (scaled local axes as columns) and ``n_obj`` (the shortest axis).
Arithmetic is float64; outputs are cast to float32 by the caller's dtype.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: Must equal :data:`pgpose.render.projection.EPS_2D` (checked by the tests).
EPS_2D = 0.3
#: Must equal :data:`pgpose.render.projection.MAX_RADIUS`.
MAX_RADIUS = float(1 << 20)


@njit(cache=True, inline="always")
def _clampf(x, lo, hi):  # pragma: no cover - compiled
    return min(max(x, lo), hi)


@njit(cache=True, inline="always")
def _bound(x, size, lo, hi, if_nan):  # pragma: no cover - compiled
    """A pixel bound as the reference computes it: clamp to [-1, size], NaN -> ``if_nan``, then to [lo, hi]."""
    if math.isnan(x):
        x = if_nan
    else:
        x = _clampf(x, -1.0, size)
    return _clampf(x, lo, hi)


@njit(cache=True, parallel=True)
def project_forward(R, t, means, mobj, nobj, cam, lims, width, height, near, pixel_center):  # pragma: no cover
    """Screen-space quantities of every Gaussian at pose ``(R, t)``.

    Args:
        R: (3, 3) float64 rotation object -> camera.
        t: (3,) float64 translation.
        means: (N, 3) object-frame centres.
        mobj: (N, 3, 3) scaled local axes in the object frame (columns).
        nobj: (N, 3) unit shortest axis in the object frame.
        cam: (5,) float64 ``fx, fy, skew, cx, cy``.
        lims: (4,) float64 clamp range of the normalised coordinates ``x0, x1, y0, y1``.
        width, height: image size.
        near: near plane.
        pixel_center: offset of pixel centres (0.5).

    Returns:
        ``means2d (N, 2), conics (N, 3), z (N,), normal (N, 3), distance (N,), radii (N,) int32,
        bounds (N, 4) int32`` (inclusive ``col0, col1, row0, row1``; ``1, 0, 1, 0`` when culled).
    """
    n = means.shape[0]
    means2d = np.empty((n, 2), np.float64)
    conics = np.empty((n, 3), np.float64)
    zs = np.empty(n, np.float64)
    normal = np.empty((n, 3), np.float64)
    distance = np.empty(n, np.float64)
    radii = np.zeros(n, np.int32)
    bounds = np.empty((n, 4), np.int32)
    fx, fy, sk, cx, cy = cam[0], cam[1], cam[2], cam[3], cam[4]
    for i in prange(n):
        p0 = R[0, 0] * means[i, 0] + R[0, 1] * means[i, 1] + R[0, 2] * means[i, 2] + t[0]
        p1 = R[1, 0] * means[i, 0] + R[1, 1] * means[i, 1] + R[1, 2] * means[i, 2] + t[1]
        p2 = R[2, 0] * means[i, 0] + R[2, 1] * means[i, 1] + R[2, 2] * means[i, 2] + t[2]
        front = p2 > near
        zsafe = p2 if front else 1.0
        iz = 1.0 / zsafe
        xn, yn = p0 * iz, p1 * iz
        means2d[i, 0] = fx * xn + sk * yn + cx
        means2d[i, 1] = fy * yn + cy
        xc, yc = _clampf(xn, lims[0], lims[1]), _clampf(yn, lims[2], lims[3])
        ca, cb, cc = EPS_2D, 0.0, EPS_2D
        for c in range(3):
            m0 = R[0, 0] * mobj[i, 0, c] + R[0, 1] * mobj[i, 1, c] + R[0, 2] * mobj[i, 2, c]
            m1 = R[1, 0] * mobj[i, 0, c] + R[1, 1] * mobj[i, 1, c] + R[1, 2] * mobj[i, 2, c]
            m2 = R[2, 0] * mobj[i, 0, c] + R[2, 1] * mobj[i, 1, c] + R[2, 2] * mobj[i, 2, c]
            a0 = (fx * m0 + sk * m1 - (fx * xc + sk * yc) * m2) * iz
            a1 = (fy * m1 - fy * yc * m2) * iz
            ca += a0 * a0
            cb += a0 * a1
            cc += a1 * a1
        det = ca * cc - cb * cb
        conics[i, 0], conics[i, 1], conics[i, 2] = cc / det, -cb / det, ca / det
        zs[i] = p2
        q0 = R[0, 0] * nobj[i, 0] + R[0, 1] * nobj[i, 1] + R[0, 2] * nobj[i, 2]
        q1 = R[1, 0] * nobj[i, 0] + R[1, 1] * nobj[i, 1] + R[1, 2] * nobj[i, 2]
        q2 = R[2, 0] * nobj[i, 0] + R[2, 1] * nobj[i, 1] + R[2, 2] * nobj[i, 2]
        if q0 * p0 + q1 * p1 + q2 * p2 > 0.0:
            q0, q1, q2 = -q0, -q1, -q2
        normal[i, 0], normal[i, 1], normal[i, 2] = q0, q1, q2
        distance[i] = q0 * p0 + q1 * p1 + q2 * p2

        mid = 0.5 * (ca + cc)
        lam = mid + math.sqrt(max(mid * mid - det, 0.0))
        r = min(np.ceil(3.0 * math.sqrt(lam)), MAX_RADIUS) if lam >= 0.0 else math.nan
        mx, my = means2d[i, 0] - pixel_center, means2d[i, 1] - pixel_center
        col0 = _bound(np.ceil(mx - r), width, 0.0, width, width)
        col1 = _bound(np.floor(mx + r), width, -1.0, width - 1.0, -1.0)
        row0 = _bound(np.ceil(my - r), height, 0.0, height, height)
        row1 = _bound(np.floor(my + r), height, -1.0, height - 1.0, -1.0)
        if front and col0 <= col1 and row0 <= row1 and r > 0:
            radii[i] = np.int32(r)
            bounds[i, 0], bounds[i, 1], bounds[i, 2], bounds[i, 3] = col0, col1, row0, row1
        else:
            bounds[i, 0], bounds[i, 1], bounds[i, 2], bounds[i, 3] = 1, 0, 1, 0
    return means2d, conics, zs, normal, distance, radii, bounds


@njit(cache=True, parallel=True)
def project_backward(R, t, means, mobj, nobj, cam, lims, near, g_means2d, g_conics, g_z, g_normal, g_distance):  # pragma: no cover
    """Gradient of a loss w.r.t. ``(R, t)`` from its gradients w.r.t. the forward's outputs.

    Args:
        R, t, means, mobj, nobj, cam, lims, near: as in :func:`project_forward`.
        g_means2d: (N, 2); g_conics: (N, 3); g_z: (N,); g_normal: (N, 3); g_distance: (N,).

    Returns:
        (N, 12) float64 per-Gaussian contributions: ``dR`` row-major in columns 0..8, ``dt`` in
        9..11; their column sums are the gradient (summed by the caller, deterministically).
    """
    n = means.shape[0]
    out = np.zeros((n, 12), np.float64)
    fx, fy, sk = cam[0], cam[1], cam[2]
    for i in prange(n):
        mu0, mu1, mu2 = means[i, 0], means[i, 1], means[i, 2]
        p0 = R[0, 0] * mu0 + R[0, 1] * mu1 + R[0, 2] * mu2 + t[0]
        p1 = R[1, 0] * mu0 + R[1, 1] * mu1 + R[1, 2] * mu2 + t[1]
        p2 = R[2, 0] * mu0 + R[2, 1] * mu1 + R[2, 2] * mu2 + t[2]
        front = p2 > near
        zsafe = p2 if front else 1.0
        iz = 1.0 / zsafe
        xn, yn = p0 * iz, p1 * iz
        xc, yc = _clampf(xn, lims[0], lims[1]), _clampf(yn, lims[2], lims[3])
        dxc = 1.0 if lims[0] < xn < lims[1] else 0.0
        dyc = 1.0 if lims[2] < yn < lims[3] else 0.0
        m = np.empty((3, 3))
        pre0 = np.empty(3)
        pre1 = np.empty(3)
        ca, cb, cc = EPS_2D, 0.0, EPS_2D
        for c in range(3):
            for r in range(3):
                m[r, c] = R[r, 0] * mobj[i, 0, c] + R[r, 1] * mobj[i, 1, c] + R[r, 2] * mobj[i, 2, c]
            pre0[c] = fx * m[0, c] + sk * m[1, c] - (fx * xc + sk * yc) * m[2, c]
            pre1[c] = fy * m[1, c] - fy * yc * m[2, c]
            a0, a1 = pre0[c] * iz, pre1[c] * iz
            ca += a0 * a0
            cb += a0 * a1
            cc += a1 * a1
        det = ca * cc - cb * cb
        id2 = 1.0 / (det * det)
        gA, gB, gC = g_conics[i, 0], g_conics[i, 1], g_conics[i, 2]
        g_ca = (-gA * cc * cc + gB * cb * cc - gC * cb * cb) * id2
        g_cb = (2.0 * gA * cb * cc + 2.0 * gC * ca * cb - 2.0 * gB * cb * cb) * id2 - gB / det
        g_cc = (-gA * cb * cb + gB * cb * ca - gC * ca * ca) * id2
        g_iz = 0.0
        g_xc = 0.0
        g_yc = 0.0
        gm = np.empty((3, 3))
        for c in range(3):
            a0, a1 = pre0[c] * iz, pre1[c] * iz
            g_a0 = 2.0 * g_ca * a0 + g_cb * a1
            g_a1 = 2.0 * g_cc * a1 + g_cb * a0
            g_iz += g_a0 * pre0[c] + g_a1 * pre1[c]
            gp0, gp1 = g_a0 * iz, g_a1 * iz
            gm[0, c] = fx * gp0
            gm[1, c] = sk * gp0 + fy * gp1
            gm[2, c] = -(fx * xc + sk * yc) * gp0 - fy * yc * gp1
            g_xc -= fx * gp0 * m[2, c]
            g_yc -= (sk * gp0 + fy * gp1) * m[2, c]
        g_xn = g_means2d[i, 0] * fx + g_xc * dxc
        g_yn = g_means2d[i, 0] * sk + g_means2d[i, 1] * fy + g_yc * dyc
        gq0 = g_xn * iz
        gq1 = g_yn * iz
        g_iz += g_xn * p0 + g_yn * p1
        gq2 = g_z[i] - g_iz * iz * iz if front else g_z[i]
        # plane normal (flipped to face the camera) and distance n . p
        q0 = R[0, 0] * nobj[i, 0] + R[0, 1] * nobj[i, 1] + R[0, 2] * nobj[i, 2]
        q1 = R[1, 0] * nobj[i, 0] + R[1, 1] * nobj[i, 1] + R[1, 2] * nobj[i, 2]
        q2 = R[2, 0] * nobj[i, 0] + R[2, 1] * nobj[i, 1] + R[2, 2] * nobj[i, 2]
        sgn = -1.0 if q0 * p0 + q1 * p1 + q2 * p2 > 0.0 else 1.0
        gd = g_distance[i]
        gq0 += gd * sgn * q0
        gq1 += gd * sgn * q1
        gq2 += gd * sgn * q2
        gn0 = sgn * (g_normal[i, 0] + gd * p0)
        gn1 = sgn * (g_normal[i, 1] + gd * p1)
        gn2 = sgn * (g_normal[i, 2] + gd * p2)
        gp = (gq0, gq1, gq2)
        gn = (gn0, gn1, gn2)
        for r in range(3):
            for j in range(3):
                out[i, 3 * r + j] = (gm[r, 0] * mobj[i, j, 0] + gm[r, 1] * mobj[i, j, 1] + gm[r, 2] * mobj[i, j, 2]
                                     + gn[r] * nobj[i, j] + gp[r] * means[i, j])
            out[i, 9 + r] = gp[r]
    return out
