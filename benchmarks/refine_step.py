"""Refiner speed: time per ``gs`` refiner step, the general rasterizer against the posed fast path.

An object-like scene (flat Gaussians tiling the faces of a box, SH degree 1, as records are) is
rendered at a true pose to make the query crop and mask; the ``gs`` refiner then starts from the
true pose turned by ``--deg`` degrees and shifted by ``--cm`` cm, once with
``refiner.posed=false`` (every step re-projects through the general ``cpu`` rasterizer and
differentiates it with autograd), once with ``posed=true`` (object-frame factors precomputed,
analytic pose gradient) and once with the posed path and ``colour_pose_grad=false`` (the
view-dependent colour passes no gradient on to the pose: no SH backward). The first two must
land on the same pose; the third on nearly the same. The table gives milliseconds per step
(render, loss and backward), the ratio to the general path, and the largest difference of each
path's refined poses from the general path's.
Threads as the refiner uses them (1 torch thread; ``--numba-threads`` for compositing).

Usage::

    python benchmarks/refine_step.py                      # 4k and 15k Gaussians
    python benchmarks/refine_step.py --gaussians 4000 --trials 5
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import markdown_table, write_results  # noqa: E402
from pose import perturb  # noqa: E402
from raster import object_scene  # noqa: E402


def _model(n: int, seed: int):
    import torch

    from pgpose.representations.gaussians import GaussianModel

    s = object_scene(n, 128, seed)
    sh = s["colors"][:, :4].clone()  # SH degree 1, as records are
    model = GaussianModel(means=s["means"], quats=s["quats"], log_scales=s["scales"].log(),
                          opacity_logits=torch.logit(s["opacities"].clamp(1e-4, 1 - 1e-4)), sh=sh)
    return model, s["T_cam_world"].double().numpy()


def _query(model, T: np.ndarray, size: int):
    """A crop rendered at the true pose (RGB uint8, mask) and its intrinsics."""
    import torch

    from pgpose.render import rasterize

    f = 2.2 * size
    K = np.array([[f, 0.0, size / 2], [0.0, f, size / 2], [0.0, 0.0, 1.0]])
    with torch.no_grad():
        out = rasterize(model.means, model.quats, model.scales, model.opacities, model.sh,
                        torch.as_tensor(K, dtype=torch.float32), torch.as_tensor(T, dtype=torch.float32), size, size,
                        background=torch.tensor([0.4, 0.45, 0.5]))
    img = (out["rgb"].clamp(0, 1).numpy() * 255).round().astype(np.uint8)
    return img, K, out["alpha"].numpy() > 0.5


#: The paths compared: name -> refiner config overrides (the first is the baseline of the ratios).
PATHS = {
    "general": {"posed": False, "colour_pose_grad": True},
    "posed": {"posed": True, "colour_pose_grad": True},
    "posed, colour without pose gradient": {"posed": True, "colour_pose_grad": False},
}


def measure(n: int, trials: int, deg: float, cm: float, size: int) -> list[dict]:
    """Refine ``trials`` perturbed poses with each path of :data:`PATHS`; one row per path."""
    from pgpose.refiners.gs import GSRefiner, GSRefinerConfig

    model, T = _model(n, 0)
    img, K, mask = _query(model, T, size)
    center = model.means.double().mean(0).numpy()
    refiners = {}
    for name, cfg in PATHS.items():
        ref = GSRefiner(GSRefinerConfig(**cfg))
        ref.attach_gaussians(model, 0.23, center)
        ref.refine(img, K, mask, T)  # warm-up: numba kernels load from their cache
        refiners[name] = ref
    per_step = {name: [] for name in PATHS}
    steps = dict.fromkeys(PATHS, 0)
    poses = {name: [] for name in PATHS}
    names = list(PATHS)
    for k in range(trials):  # the paths take turns in a rotating order, so drifts of the machine's speed hit all alike
        start = perturb(T, center, deg, cm, np.random.default_rng(k))
        for name in names[k % len(names):] + names[:k % len(names)]:
            r = refiners[name].refine(img, K, mask, start)
            per_step[name].append(r.seconds / max(r.iterations, 1))
            steps[name] += r.iterations
            poses[name].append(r.T_cam_obj)
    base = names[0]
    rows = [{"gaussians": n, "path": name, "ms_per_step": 1e3 * statistics.median(per_step[name]), "steps": steps[name],
             "max_pose_diff": max(float(np.abs(a - b).max()) for a, b in zip(poses[base], poses[name], strict=True))}
            for name in names]
    for r in rows:
        r["speed_up"] = rows[0]["ms_per_step"] / r["ms_per_step"]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gaussians", type=int, nargs="+", default=[4000, 15000], help="scene sizes")
    ap.add_argument("--trials", type=int, default=8, help="refinements per path and size (the paths alternate)")
    ap.add_argument("--deg", type=float, default=8.0, help="initial rotation error, degrees")
    ap.add_argument("--cm", type=float, default=1.0, help="initial translation error, cm")
    ap.add_argument("--size", type=int, default=160, help="query crop side, px")
    ap.add_argument("--numba-threads", type=int, default=2, help="compositing threads")
    ap.add_argument("--out", type=Path, default=Path("runs/bench"), help="where refine_step.json/.csv/.md go")
    args = ap.parse_args()

    import numba

    numba.set_num_threads(args.numba_threads)
    t0 = time.perf_counter()
    rows = [r for n in args.gaussians for r in measure(n, args.trials, args.deg, args.cm, args.size)]
    header = ["Gaussians", "path", "ms / step", "speed-up", "steps", "max |T diff|"]
    lines = [[f"{r['gaussians']:,}", r["path"], f"{r['ms_per_step']:.1f}", f"{r['speed_up']:.2f}x", r["steps"],
              f"{r['max_pose_diff']:.1e}"] for r in rows]
    md = markdown_table(header, lines)
    try:
        from rich.console import Console
        from rich.table import Table

        table = Table(title=f"gs refiner step ({args.size} px crops, refiner sizes 96/128; {time.perf_counter() - t0:.0f} s)")
        for h in header:
            table.add_column(h, justify="right")
        for line in lines:
            table.add_row(*map(str, line))
        Console(width=160).print(table)
    except ImportError:  # pragma: no cover
        print(md)
    write_results(args.out, "refine_step", rows, md)


if __name__ == "__main__":
    main()
