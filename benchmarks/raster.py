"""Rasterizer benchmark: forward / forward+backward time and peak memory of every backend.

Each (backend, scene) pair runs in a fresh subprocess so its peak RSS is its own. The scene is
object-like: flat Gaussians tiling the faces of a rotated box (a low-texture object) that fills
most of the image, each splat covering a few to tens of pixels, SH degree 3 colours. Threads:
``torch.set_num_threads(2)`` and ``numba.set_num_threads(2)``.

Usage::

    python benchmarks/raster.py                 # all sizes, all CPU backends
    python benchmarks/raster.py --quick         # the two smallest sizes
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import time

SIZES = [(5_000, 128), (20_000, 128), (20_000, 256), (50_000, 256)]


def object_scene(n: int, size: int, seed: int = 0):
    """Gaussians on the surface of a box seen from 0.5 m; returns rasterize() keyword args."""
    import torch

    from pgpose.geometry import rotmat_to_quat, so3_exp

    g = torch.Generator().manual_seed(seed)
    dims = torch.tensor([0.16, 0.12, 0.09])
    areas = torch.tensor([dims[1] * dims[2], dims[0] * dims[2], dims[0] * dims[1]]).repeat_interleave(2)
    face = torch.multinomial(areas, n, replacement=True, generator=g)
    axis, sign = face // 2, (face % 2) * 2 - 1.0
    pts = (torch.rand(n, 3, generator=g) - 0.5) * dims
    pts[torch.arange(n), axis] = sign * dims[axis] / 2
    normal = torch.zeros(n, 3)
    normal[torch.arange(n), axis] = sign
    # Local frame (t1, t2, n) with a random in-plane angle; the local z axis is the face normal.
    helper = torch.eye(3)[(axis + 1) % 3]
    t1 = torch.linalg.cross(normal, helper)
    t2 = torch.linalg.cross(normal, t1)
    phi = torch.rand(n, 1, generator=g) * 2 * math.pi
    t1, t2 = torch.cos(phi) * t1 + torch.sin(phi) * t2, -torch.sin(phi) * t1 + torch.cos(phi) * t2
    quats = rotmat_to_quat(torch.stack((t1, t2, normal), dim=-1))
    spacing = math.sqrt(float(2 * areas.sum() / 2) / n)
    tangent = spacing * torch.exp(0.3 * torch.randn(n, 2, generator=g))
    scales = torch.cat((tangent, 0.05 * spacing * torch.ones(n, 1)), dim=1)
    opacities = 0.25 + 0.75 * torch.rand(n, generator=g)
    colors = torch.cat((torch.rand(n, 1, 3, generator=g) - 0.5, 0.05 * torch.randn(n, 15, 3, generator=g)), dim=1)
    T = torch.eye(4)
    T[:3, :3] = so3_exp(torch.tensor([0.6, 0.7, 0.2]))
    T[2, 3] = 0.5
    f = 2.2 * size
    K = torch.tensor([[f, 0.0, size / 2 - 3.0], [0.0, f * 1.02, size / 2 + 2.0], [0.0, 0.0, 1.0]])
    return dict(means=pts, quats=quats, scales=scales, opacities=opacities, colors=colors, K=K,
                T_cam_world=T, width=size, height=size)


def _rss_mb(field: str) -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def worker(backend: str, n: int, size: int, reps: int) -> dict:
    """Measure one backend on one scene in this (fresh) process."""
    import numba
    import torch

    from pgpose.render import rasterize

    torch.set_num_threads(2)
    numba.set_num_threads(2)
    scene = object_scene(n, size)
    base = _rss_mb("VmRSS")
    params = {k: scene[k].clone().requires_grad_() for k in ("means", "quats", "scales", "opacities", "colors")}
    pose = scene["T_cam_world"].clone().requires_grad_()

    def forward():
        return rasterize(**params, K=scene["K"], T_cam_world=pose, width=size, height=size, backend=backend)

    def fwd_bwd():
        out = forward()
        (out["rgb"].sum() + out["depth"].sum() + out["plane_depth"].mean() + out["alpha"].sum()).backward()
        return out

    out = fwd_bwd()  # warm-up (first call may load compiled kernels)
    coverage = float((out["alpha"] > 0.5).float().mean())
    visible = int((out["radii"] > 0).sum())
    fwd, both = [], []
    for _ in range(reps):
        t = time.perf_counter()
        forward()
        fwd.append(time.perf_counter() - t)
        t = time.perf_counter()
        fwd_bwd()
        both.append(time.perf_counter() - t)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return dict(backend=backend, n=n, size=size, fwd_ms=1e3 * statistics.median(fwd),
                fwd_bwd_ms=1e3 * statistics.median(both), peak_mb=peak, base_mb=base,
                coverage=coverage, visible=visible)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the two smallest sizes")
    parser.add_argument("--reps", type=int, default=5, help="timed repetitions (median is reported)")
    parser.add_argument("--worker", nargs=3, metavar=("BACKEND", "N", "SIZE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        b, n, s = args.worker
        print(json.dumps(worker(b, int(n), int(s), args.reps)))
        return

    from pgpose import registry

    backends = ["torch"] + [b for b in registry.list("rasterizer") if b not in ("torch", "auto", "gsplat")]
    sizes = SIZES[:2] if args.quick else SIZES

    def run(b, n, s, reps):
        res = subprocess.run([sys.executable, __file__, "--reps", str(reps), "--worker", b, str(n), str(s)],
                             capture_output=True, text=True, check=True)
        return json.loads(res.stdout.strip().splitlines()[-1])

    run("cpu", 500, 64, 1)  # compile / populate the numba cache outside the measured processes
    rows = []
    for n, s in sizes:
        ref = None
        for b in backends:
            r = run(b, n, s, args.reps if b != "torch" else 2)
            ref = ref or r
            rows.append((r, ref))
    try:
        from rich.console import Console
        from rich.table import Table

        table = Table(title="pgpose rasterizer (2 threads; shared machine, timings are noisy)")
    except ImportError:  # pragma: no cover
        table = None
    headers = ["backend", "N", "image", "visible", "cover", "fwd ms", "fwd+bwd ms", "speed-up",
               "peak RSS MB", "peak-base MB", "mem ratio"]
    lines = []
    for r, ref in rows:
        lines.append([
            r["backend"], f"{r['n']:,}", f"{r['size']}x{r['size']}", f"{r['visible']:,}", f"{r['coverage']:.0%}",
            f"{r['fwd_ms']:.1f}", f"{r['fwd_bwd_ms']:.1f}", f"{ref['fwd_bwd_ms'] / r['fwd_bwd_ms']:.1f}x",
            f"{r['peak_mb']:.0f}", f"{r['peak_mb'] - r['base_mb']:.0f}",
            f"{(r['peak_mb'] - r['base_mb']) / (ref['peak_mb'] - ref['base_mb']):.2f}",
        ])
    if table is not None:
        for h in headers:
            table.add_column(h, justify="right")
        for line in lines:
            table.add_row(*line)
        Console(width=200).print(table)
    else:
        print(" | ".join(headers))
        for line in lines:
            print(" | ".join(line))


if __name__ == "__main__":
    main()
