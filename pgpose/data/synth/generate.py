"""The synthetic low-texture dataset generator (``pgpose synth``).

Writes OnePose-layout object folders (see :mod:`pgpose.data.layout`): a reference sequence
``<name>-1`` on a table-like background and test sequences ``<name>-2, ...`` under other lights,
on photographs, with partial occluders in about a quarter of the frames. Every random choice is
drawn from generators seeded by ``(seed, object, sequence, frame)``, so the same seed gives
byte-identical files.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import shutil
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from pgpose.data.files import write_png
from pgpose.data.onepose import points_diameter
from pgpose.data.synth.backgrounds import random_table, reference_background, test_background
from pgpose.data.synth.cameras import box_crop, full_camera, path_params, path_pose, project
from pgpose.data.synth.contact_sheet import contact_sheet
from pgpose.data.synth.frames import FrameSpec, render_frame
from pgpose.data.synth.materials import random_lighting
from pgpose.data.synth.occluders import random_occluder
from pgpose.data.synth.renderer import RayCaster
from pgpose.data.synth.shapes import FAMILIES, make_shape
from pgpose.data.writer import write_frame, write_intrinsics, write_object_files, write_object_meta
from pgpose.errors import ConfigError
from pgpose.types import Camera

#: Fraction of test frames with a partial occluder.
OCCLUSION_RATE = 0.25
#: Frames per sequence shown on the contact sheet.
SHEET_COLUMNS = 5


def choose_families(n_objects: int, seed: int, shapes: list[str] | None = None) -> list[str]:
    """The shape family of each object: distinct families in a seeded order, cycling when needed.

    Raises:
        ConfigError: ``n_objects < 1`` or an unknown family in ``shapes``.
    """
    if n_objects < 1:
        raise ConfigError(f"synth: --objects must be at least 1, got {n_objects}")
    if shapes:
        unknown = [s for s in shapes if s not in FAMILIES]
        if unknown:
            raise ConfigError(f"synth: unknown shape families {unknown}; known: {', '.join(FAMILIES)}")
        order = list(shapes)
    else:
        order = [str(f) for f in np.random.default_rng([seed, 0]).permutation(list(FAMILIES))]
    return [order[i % len(order)] for i in range(n_objects)]


def _frame_specs(box3d: np.ndarray, diameter: float, cam: Camera, size: int, n: int,
                 reference: bool, seeds: list[int]) -> list[FrameSpec]:
    """Draw the poses, crops, backgrounds and occluders of one sequence."""
    rng = np.random.default_rng(seeds)
    frac = rng.uniform(0.3, 0.4)  # object size as a fraction of the frame height
    distance = cam.K[1, 1] * diameter / (frac * cam.height)
    path = path_params(rng, reference, distance)
    table = random_table(rng)
    specs = []
    for i in range(n):
        frng = np.random.default_rng(seeds + [i])
        t = i / max(n - 1, 1)
        T = path_pose(path, t, diameter, frng)
        for _ in range(20):  # back off until the projected box lies inside the frame
            uv = project(cam.K, T, box3d)
            if uv.min() >= 2 and uv[:, 0].max() <= cam.width - 2 and uv[:, 1].max() <= cam.height - 2:
                break
            T[:3, 3] *= 1.1
        crop = box_crop(uv, size, frng)
        if reference:
            bg = reference_background(table, t, frng, (cam.width, cam.height))
        else:
            bg = test_background(frng, (cam.width, cam.height))
        occ = random_occluder(frng, uv.min(0), uv.max(0)) if not reference and frng.random() < OCCLUSION_RATE else None
        specs.append(FrameSpec(T, crop, bg, occ, int(frng.integers(2**31)), 0.006 if reference else 0.01))
    return specs


#: Ray casters of the objects a (worker) process has rendered, by object folder name.
_CASTERS: dict[str, RayCaster] = {}


def _render_and_write(job: tuple) -> tuple[np.ndarray, np.ndarray] | None:
    """Render one frame and write its files; returns ``(crop, reproj_box)`` when ``keep`` is set."""
    key, shape, spec, cam, lighting, box3d, seq_dir, i, keep = job
    caster = _CASTERS.get(key)
    if caster is None:
        _CASTERS.clear()
        caster = _CASTERS[key] = RayCaster(shape)
    f = render_frame(caster, spec, cam, lighting, box3d)
    write_frame(seq_dir, i, f.crop, f.K_crop, spec.T_cam_obj, f.reproj_box, f.mask, f.full)
    return (f.crop, f.reproj_box) if keep else None


def generate(
    out_dir: str | Path,
    n_objects: int = 2,
    seed: int = 0,
    frames_ref: int = 60,
    frames_test: int = 30,
    size: int = 512,
    shapes: list[str] | None = None,
    progress: bool = True,
    test_sequences: int = 1,
    full_size: tuple[int, int] = (960, 720),
    workers: int | None = None,
) -> list[Path]:
    """Generate a synthetic OnePose-layout dataset of procedural low-texture objects.

    Each object folder is written to a temporary folder and renamed into place (replacing an
    older folder of the same name), so a folder is either complete or absent.

    Args:
        out_dir: dataset root (created).
        n_objects: number of objects; families are distinct until they run out, then cycle.
        seed: random seed; the same seed gives byte-identical files.
        frames_ref: frames of the reference sequence ``<name>-1``.
        frames_test: frames of each test sequence.
        size: side of the square crops ``color/{i}.png`` in pixels.
        shapes: families to use in order (default: all, in a seeded order); see
            :data:`~pgpose.data.synth.shapes.FAMILIES`.
        progress: show a rich progress bar.
        test_sequences: number of test sequences ``<name>-2, ...``.
        full_size: (width, height) of the full camera frames ``color_full/{i}.png``.
        workers: rendering processes (default: up to 2, the CPU count); 1 renders in this
            process. The files do not depend on it. Several workers are spawned processes, so a
            script calling this needs the usual ``if __name__ == "__main__":`` guard.

    Returns:
        The object folders written.

    Raises:
        ConfigError: a count or size is out of range, or a family is unknown.
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    if frames_ref < 1 or frames_test < 1 or test_sequences < 1:
        raise ConfigError("synth: --frames-ref, --frames-test and the number of test sequences must be at least 1")
    if size < 16:
        raise ConfigError(f"synth: --size must be at least 16 pixels, got {size}")
    families = choose_families(n_objects, seed, shapes)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    workers = min(2, os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise ConfigError(f"synth: workers must be at least 1, got {workers}")
    total = n_objects * (frames_ref + test_sequences * frames_test)
    written = []
    with contextlib.ExitStack() as stack:
        console = Console(stderr=True)  # a live bar only on a terminal: in a log it would be one cut-off frame
        bar = stack.enter_context(Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                           TimeRemainingColumn(), console=console,
                                           disable=not progress or not console.is_terminal))
        task = bar.add_task("synth", total=total)
        run: Callable = map
        if workers > 1:
            pool = stack.enter_context(ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")))
            run = pool.map
        for k, family in enumerate(families, start=1):
            written.append(_generate_object(out_dir, k, family, seed, frames_ref, frames_test, size, test_sequences,
                                            full_size, run, lambda d: bar.update(task, description=d),
                                            lambda: bar.advance(task)))
    return written


def _generate_object(out_dir: Path, k: int, family: str, seed: int, frames_ref: int, frames_test: int, size: int,
                     test_sequences: int, full_size: tuple[int, int], run: Callable,
                     describe: Callable[[str], None], advance: Callable[[], None]) -> Path:
    shape = make_shape(family, np.random.default_rng([seed, k]))
    folder = f"{k:04d}-{shape.family}-{shape.category}"
    final = out_dir / folder
    tmp = out_dir / f".{folder}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        box3d = shape.box3d()
        diameter = points_diameter(shape.vertices)
        write_object_files(tmp, box3d, diameter, shape.model_ply())
        write_object_meta(tmp, shape.symmetric)
        sheet_rows = []
        for s in range(1, test_sequences + 2):
            reference = s == 1
            n = frames_ref if reference else frames_test
            seeds = [seed, k, s]
            describe(f"{folder} {shape.family}-{s}")
            cam = full_camera(np.random.default_rng(seeds + [10**6]), *full_size)
            lighting = random_lighting(np.random.default_rng(seeds + [10**6 + 1]), 2 if reference else 3,
                                       warmth=-0.3 if reference else 0.4)
            seq_dir = tmp / f"{shape.family}-{s}"
            write_intrinsics(seq_dir, cam.K)
            show = set(np.linspace(0, n - 1, min(SHEET_COLUMNS, n)).round().astype(int).tolist())
            specs = _frame_specs(box3d, diameter, cam, size, n, reference, seeds)
            jobs = [(folder, shape, spec, cam, lighting, box3d, seq_dir, i, i in show) for i, spec in enumerate(specs)]
            row = []
            for shown in run(_render_and_write, jobs):
                if shown is not None:
                    row.append(shown)
                advance()
            sheet_rows.append((f"{shape.family}-{s} ({'reference' if reference else 'test'})", row))
        write_png(tmp / "contact_sheet.png", contact_sheet(sheet_rows, box3d))
    except BaseException:  # an error or Ctrl-C leaves no half-written object folder behind
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)
    return final
