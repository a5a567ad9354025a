"""Numba kernels of the ``cpu`` rasterizer backend: tile binning, forward and backward compositing.

See :mod:`pgpose.render.cpu_backend` for the design. All per-(Gaussian, pixel) arithmetic is done
in float32 exactly like the reference (same operation order, so alpha tests agree); the backward
pass keeps its per-pixel transmittance and running sums in float64.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_MHALF = np.float32(-0.5)
_ONE = np.float32(1.0)
_ALPHA_MAX = np.float32(0.99)
_ALPHA_MIN = np.float32(1.0 / 255.0)
_T_MIN = np.float32(1e-4)


@njit(cache=True, inline="always")
def _row_extent(ca, cb, cc, op):  # pragma: no cover - compiled
    """Half-height (pixels) of the ellipse where ``op * exp(power) >= 1/255``, and its level.

    Returns ``(-1, level)`` when the Gaussian can never reach the threshold. Widened by one pixel:
    loop bounds only skip pixels whose alpha test would fail anyway, so results are unchanged.
    """
    level = -np.log(255.0 * np.float64(op))  # power must be >= level
    det = np.float64(ca) * cc - np.float64(cb) * cb
    if not level < 0.0 or det <= 0.0:
        return -1.0, level
    return np.sqrt(-2.0 * ca * level / det) + 1.0, level


@njit(cache=True, inline="always")
def _col_span(ca, cb, cc, level, dy):  # pragma: no cover - compiled
    """Range ``(lo, hi)`` of ``dx`` on the row at offset ``dy`` where the alpha test can pass.

    Solves ``-0.5 (A dx^2 + 2 B dx dy + C dy^2) >= level``, widened by one pixel; ``lo > hi``
    when the row has no such pixel.
    """
    bdy = np.float64(cb) * dy
    disc = bdy * bdy - ca * (np.float64(cc) * dy * dy + 2.0 * level)
    if disc < 0.0:
        return 1.0, 0.0
    root = np.sqrt(disc)
    return (-bdy - root) / ca - 1.0, (-bdy + root) / ca + 1.0


@njit(cache=True)
def bin_tiles(order, bounds, ntx, nty, tile):  # pragma: no cover - compiled
    """Tile lists from front-to-back ``order`` and inclusive pixel ``bounds``.

    Returns ``(gaussian_ids int32 (P,), offsets int64 (n_tiles + 1,))``; ids of tile ``t`` are
    ``gaussian_ids[offsets[t]:offsets[t + 1]]`` in depth order.
    """
    n_tiles = ntx * nty
    offsets = np.zeros(n_tiles + 1, np.int64)
    for i in range(order.shape[0]):
        g = order[i]
        for ty in range(bounds[g, 2] // tile, bounds[g, 3] // tile + 1):
            for tx in range(bounds[g, 0] // tile, bounds[g, 1] // tile + 1):
                offsets[ty * ntx + tx + 1] += 1
    for t in range(n_tiles):
        offsets[t + 1] += offsets[t]
    cursor = offsets[:-1].copy()
    ids = np.empty(offsets[n_tiles], np.int32)
    for i in range(order.shape[0]):
        g = order[i]
        for ty in range(bounds[g, 2] // tile, bounds[g, 3] // tile + 1):
            for tx in range(bounds[g, 0] // tile, bounds[g, 1] // tile + 1):
                t = ty * ntx + tx
                ids[cursor[t]] = g
                cursor[t] += 1
    return ids, offsets


@njit(parallel=True, cache=True, fastmath=False)
def composite_forward(means2d, conics, opacities, features, bounds, ids, offsets, schedule, n_chunks,
                      width, height, tile, ntx):  # pragma: no cover - compiled
    """Front-to-back compositing; returns ``acc (H, W, C)``, ``T_final (H, W)``, ``last (H, W)``.

    ``last[y, x]`` is one past the tile-list position of the last Gaussian blended into the pixel
    (0 when none), which is all the backward pass needs to re-walk the list.
    """
    n_feat = features.shape[1]
    n_tiles = offsets.shape[0] - 1
    acc_img = np.zeros((height, width, n_feat), np.float32)
    trans_img = np.ones((height, width), np.float32)
    last_img = np.zeros((height, width), np.int32)
    for chunk in prange(n_chunks):
        for s in range(chunk, n_tiles, n_chunks):
            t = schedule[s]
            start, end = offsets[t], offsets[t + 1]
            if start == end:
                continue
            x0 = (t % ntx) * tile
            y0 = (t // ntx) * tile
            x1 = min(x0 + tile, width) - 1
            y1 = min(y0 + tile, height) - 1
            tw = x1 - x0 + 1
            npx = tw * (y1 - y0 + 1)
            trans = np.ones(npx, np.float32)
            acc = np.zeros((npx, n_feat), np.float32)
            last = np.zeros(npx, np.int32)
            done = np.zeros(npx, np.bool_)
            n_done = 0
            for k in range(start, end):
                g = ids[k]
                mx, my = means2d[g, 0], means2d[g, 1]
                ca, cb, cc = conics[g, 0], conics[g, 1], conics[g, 2]
                op = opacities[g]
                half, level = _row_extent(ca, cb, cc, op)
                if half < 0.0:
                    continue
                for py in range(max(bounds[g, 2], y0, int(np.ceil(my - half))),
                                min(bounds[g, 3], y1, int(np.floor(my + half))) + 1):
                    dy = np.float32(py) - my
                    row = (py - y0) * tw - x0
                    lo, hi = _col_span(ca, cb, cc, level, dy)
                    for px in range(max(bounds[g, 0], x0, int(np.ceil(mx + lo))),
                                    min(bounds[g, 1], x1, int(np.floor(mx + hi))) + 1):
                        p = row + px
                        if done[p]:
                            continue
                        dx = np.float32(px) - mx
                        power = _MHALF * (ca * dx * dx + cc * dy * dy) - cb * dx * dy
                        alpha = op * np.exp(power)
                        if alpha > _ALPHA_MAX:
                            alpha = _ALPHA_MAX
                        if alpha < _ALPHA_MIN:
                            continue
                        tp = trans[p]
                        nt = tp * (_ONE - alpha)
                        if nt < _T_MIN:
                            done[p] = True
                            n_done += 1
                            continue
                        w = alpha * tp
                        for c in range(n_feat):
                            acc[p, c] += w * features[g, c]
                        trans[p] = nt
                        last[p] = k + 1
                if n_done == npx:
                    break
            for ly in range(y1 - y0 + 1):
                for lx in range(tw):
                    p = ly * tw + lx
                    trans_img[y0 + ly, x0 + lx] = trans[p]
                    last_img[y0 + ly, x0 + lx] = last[p]
                    for c in range(n_feat):
                        acc_img[y0 + ly, x0 + lx, c] = acc[p, c]
    return acc_img, trans_img, last_img


@njit(parallel=True, cache=True, fastmath=False)
def composite_backward(means2d, conics, opacities, features, bounds, ids, offsets, schedule, n_chunks,
                       width, height, tile, ntx, acc_img, trans_img, last_img, grad_acc,
                       grad_alpha):  # pragma: no cover - compiled
    """Gradients per tile-list entry: ``(P, 6 + C)`` = d(mean2d x, y), d(conic A, B, C), d(opacity), d(features).

    Re-walks each tile front to back. With ``g`` the gradient of the blended features and
    ``G = g . acc + dL/dT_final * T_final`` per pixel, and ``R_i = sum_{j <= i} w_j (g . f_j)``:
    ``dL/dalpha_i = T_i (g . f_i) - (G - R_i) / (1 - alpha_i)``.
    """
    n_feat = features.shape[1]
    n_tiles = offsets.shape[0] - 1
    pair = np.zeros((ids.shape[0], 6 + n_feat), np.float32)
    for chunk in prange(n_chunks):
        for s in range(chunk, n_tiles, n_chunks):
            t = schedule[s]
            start, end = offsets[t], offsets[t + 1]
            if start == end:
                continue
            x0 = (t % ntx) * tile
            y0 = (t // ntx) * tile
            x1 = min(x0 + tile, width) - 1
            y1 = min(y0 + tile, height) - 1
            tw = x1 - x0 + 1
            npx = tw * (y1 - y0 + 1)
            trans = np.ones(npx, np.float64)
            run = np.zeros(npx, np.float64)
            total = np.empty(npx, np.float64)
            gpix = np.empty((npx, n_feat), np.float32)
            last = np.empty(npx, np.int64)
            max_last = start
            for ly in range(y1 - y0 + 1):
                for lx in range(tw):
                    p = ly * tw + lx
                    y, x = y0 + ly, x0 + lx
                    tot = -np.float64(grad_alpha[y, x]) * trans_img[y, x]
                    for c in range(n_feat):
                        gpix[p, c] = grad_acc[y, x, c]
                        tot += np.float64(grad_acc[y, x, c]) * acc_img[y, x, c]
                    total[p] = tot
                    last[p] = last_img[y, x]
                    max_last = max(max_last, last[p])
            gf = np.zeros(n_feat, np.float64)
            for k in range(start, max_last):
                g = ids[k]
                mx, my = means2d[g, 0], means2d[g, 1]
                ca, cb, cc = conics[g, 0], conics[g, 1], conics[g, 2]
                op = opacities[g]
                g_mx = g_my = g_a = g_b = g_c = g_op = 0.0
                gf[:] = 0.0
                half, level = _row_extent(ca, cb, cc, op)
                if half < 0.0:
                    continue
                for py in range(max(bounds[g, 2], y0, int(np.ceil(my - half))),
                                min(bounds[g, 3], y1, int(np.floor(my + half))) + 1):
                    dy = np.float32(py) - my
                    row = (py - y0) * tw - x0
                    lo, hi = _col_span(ca, cb, cc, level, dy)
                    for px in range(max(bounds[g, 0], x0, int(np.ceil(mx + lo))),
                                    min(bounds[g, 1], x1, int(np.floor(mx + hi))) + 1):
                        p = row + px
                        if k >= last[p]:
                            continue
                        dx = np.float32(px) - mx
                        power = _MHALF * (ca * dx * dx + cc * dy * dy) - cb * dx * dy
                        gauss = np.exp(power)
                        alpha = op * gauss
                        clamped = alpha > _ALPHA_MAX
                        if clamped:
                            alpha = _ALPHA_MAX
                        if alpha < _ALPHA_MIN:
                            continue
                        tp = trans[p]
                        w = alpha * tp
                        gdotf = 0.0
                        for c in range(n_feat):
                            gdotf += gpix[p, c] * np.float64(features[g, c])
                            gf[c] += w * gpix[p, c]
                        run[p] += w * gdotf
                        one_minus = 1.0 - np.float64(alpha)
                        d_alpha = tp * gdotf - (total[p] - run[p]) / one_minus
                        trans[p] = tp * one_minus
                        if not clamped:
                            g_op += d_alpha * gauss
                            d_pow = d_alpha * alpha
                            g_a -= 0.5 * d_pow * dx * dx
                            g_c -= 0.5 * d_pow * dy * dy
                            g_b -= d_pow * dx * dy
                            g_mx += d_pow * (ca * dx + cb * dy)
                            g_my += d_pow * (cb * dx + cc * dy)
                pair[k, 0] = g_mx
                pair[k, 1] = g_my
                pair[k, 2] = g_a
                pair[k, 3] = g_b
                pair[k, 4] = g_c
                pair[k, 5] = g_op
                for c in range(n_feat):
                    pair[k, 6 + c] = gf[c]
    return pair
