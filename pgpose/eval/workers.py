"""Estimating evaluation frames in parallel worker processes.

Each frame's estimate depends only on the record, the resolved variant and the frame: the
stages that run threaded code use a fixed thread count for their arithmetic (the refiner and the
network's inference one torch thread; the rasterizer's per-entry gradients do not depend on
numba's thread count), so a pool of workers gives the same numbers as a serial run, frame for
frame. Workers are spawned processes (forking a process that has run OpenMP code can hang),
each holding the pipeline of the last record it served; every worker computes with one thread,
so two workers on a 2-core machine keep both cores busy through the refiner's single-threaded
tensor code.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np

from pgpose.errors import ConfigError, EstimationError, PgposeError
from pgpose.types import Frame


@dataclass(frozen=True)
class FrameJob:
    """What a worker needs to estimate one frame.

    Attributes:
        record: path of the object record.
        variant: the resolved variant (:meth:`ResolvedVariant.to_dict`).
        query_masks: ``learned`` or ``dataset`` (see :class:`~pgpose.eval.runner.EvalSettings`).
        frame: the frame (paths and intrinsics; pixels are read by the worker).
    """

    record: str
    variant: dict[str, Any]
    query_masks: str
    frame: Frame


def estimate_frame(pipe: Any, frame: Frame, query_masks: str) -> dict[str, Any]:
    """Run ``pipe`` on one frame; the fields of a result row that come from the estimate.

    Returns:
        ``{"status", "T_init", "T_est", "info"}`` with poses as nested lists (or None) and
        ``info`` holding the initializer, refiner and timings summaries.
    """
    try:
        mask = frame.mask() if query_masks == "dataset" else None
        res = pipe.estimate(frame.image(), frame.K, mask=mask)
        status, T_init, T_est = res.status, res.T_init, res.T_cam_obj
        info = {"initializer": res.initializer, "refiner": res.refiner, "timings": res.timings,
                "quality": res.quality}
    except PgposeError as e:
        status, T_init, T_est, info = f"error: {e}", None, None, {"timings": {}}
    return {"status": status, "T_init": None if T_init is None else np.asarray(T_init).tolist(),
            "T_est": None if T_est is None else np.asarray(T_est).tolist(), "info": info}


#: The worker's pipeline: ``(key, PosePipeline)`` of the last job's record and variant.
_PIPELINE: tuple[tuple[str, str, str], Any] | None = None


def _exit_with_parent() -> None:
    """End this worker as soon as the process that spawned it is gone.

    A pool's workers wait for jobs on a pipe; when the evaluating process is killed without
    running its clean-up (``kill``, an OOM kill), nothing else stops them and they would wait
    forever, each holding a record in memory. The parent's sentinel becomes ready when it dies.
    """
    import threading
    from multiprocessing.connection import wait as wait_ready

    parent = multiprocessing.parent_process()
    if parent is None:  # pragma: no cover - not a spawned child
        return

    def watch() -> None:
        wait_ready([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="pgpose-parent-watch", daemon=True).start()


def _worker_init() -> None:
    _exit_with_parent()
    import torch

    torch.set_num_threads(1)
    try:
        import numba

        numba.set_num_threads(1)
    except ImportError:  # pragma: no cover - numba is a dependency
        pass


def _run_job(job: FrameJob) -> dict[str, Any]:
    global _PIPELINE
    import json

    from pgpose.pose import PosePipeline
    from pgpose.record import load_record
    from pgpose.variants import ResolvedVariant

    key = (job.record, json.dumps(job.variant, sort_keys=True), job.query_masks)
    if _PIPELINE is None or _PIPELINE[0] != key:
        _PIPELINE = None  # free the previous record first
        rec = load_record(job.record)
        _PIPELINE = (key, PosePipeline(rec, ResolvedVariant.from_dict(job.variant), query_segmenter=job.query_masks))
    return estimate_frame(_PIPELINE[1], job.frame, job.query_masks)


def resolve_workers(workers: int) -> int:
    """The number of worker processes for ``workers`` (0 = one per CPU core available)."""
    if workers < 0:
        raise ConfigError(f"workers must be 0 (one per CPU core) or more, got {workers}")
    if workers == 0:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # pragma: no cover - not Linux
            return max(1, os.cpu_count() or 1)
    return workers


class FramePool:
    """A pool of spawned worker processes estimating :class:`FrameJob` s.

    Args:
        workers: number of processes (at least 2; a serial run needs no pool).

    Use as a context manager; :meth:`run` yields ``(index, result)`` as results arrive.
    """

    def __init__(self, workers: int) -> None:
        if workers < 2:
            raise ConfigError(f"FramePool needs at least 2 workers, got {workers}")
        self.workers = workers
        self._pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_worker_init)

    def run(self, jobs: Sequence[FrameJob]) -> Iterator[tuple[int, dict[str, Any]]]:
        """Estimate ``jobs``; yields ``(position in jobs, estimate_frame result)`` in completion order.

        At most ``2 * workers`` jobs are in flight, so an interruption loses little work.

        Raises:
            EstimationError: a worker process died (killed, out of memory); the frames already
                yielded are kept by the caller's journal.
        """
        pending: dict[Future, int] = {}
        nxt = 0
        try:
            while nxt < len(jobs) or pending:
                while nxt < len(jobs) and len(pending) < 2 * self.workers:
                    pending[self._pool.submit(_run_job, jobs[nxt])] = nxt
                    nxt += 1
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=pending.__getitem__):
                    result = f.result()
                    yield pending.pop(f), result
        except BrokenProcessPool:
            raise EstimationError(
                "a frame-estimation worker process died (killed or out of memory); the finished frames are kept: "
                "run the same command again, with --workers 1 to estimate in this process") from None

    def _kill_workers(self) -> None:
        """Kill the worker processes still alive. A broken pool may have spawned a replacement
        after a worker died; left alive, it waits for jobs forever and ``shutdown`` waits for it."""
        for p in list((getattr(self._pool, "_processes", None) or {}).values()):
            if p.is_alive():
                p.kill()

    def close(self) -> None:
        """Stop the workers (pending jobs are cancelled)."""
        if getattr(self._pool, "_broken", False):
            self._kill_workers()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> FramePool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
