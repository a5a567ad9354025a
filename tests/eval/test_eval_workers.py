"""Parallel frame estimation gives the rows of a serial run, frame for frame."""

from __future__ import annotations

import pytest

from pgpose.errors import ConfigError
from pgpose.eval.runner import EvalSettings
from pgpose.eval.session import run_eval
from pgpose.eval.workers import FramePool, resolve_workers
from pgpose.record import RecordStore

ESTIMATE_FIELDS = ("key", "status", "T_init", "T_est", "init", "refined")


def test_workers_reproduce_the_serial_rows(tiny_object, tiny_overrides, tmp_path):
    store = RecordStore(tmp_path / "store")
    kw = dict(variant="full", overrides=tiny_overrides(), profile="quick", overlays=1)
    serial = run_eval(tiny_object.parent, EvalSettings(workers=1, **kw), store, tmp_path / "serial")
    parallel = run_eval(tiny_object.parent, EvalSettings(workers=2, **kw), store, tmp_path / "parallel")
    assert len(serial["rows"]) == len(parallel["rows"]) >= 2
    for a, b in zip(serial["rows"], parallel["rows"]):
        assert {k: a[k] for k in ESTIMATE_FIELDS} == {k: b[k] for k in ESTIMATE_FIELDS}
    assert _same_rates(serial["summary"], parallel["summary"])
    assert list((tmp_path / "parallel" / "overlays").rglob("*.png"))


def _same_rates(a, b):
    """Summaries equal up to the timing medians (those differ between runs)."""

    def strip(s):
        return {o: {k: v for k, v in d.items() if not k.startswith("median_s/")} for o, d in s["objects"].items()}

    return strip(a) == strip(b) and a["average"] == b["average"]


def test_worker_counts():
    assert resolve_workers(0) >= 1
    assert resolve_workers(3) == 3
    with pytest.raises(ConfigError, match="workers"):
        resolve_workers(-1)
    with pytest.raises(ConfigError, match="at least 2"):
        FramePool(1)


def test_a_dead_worker_is_a_clear_error(tiny_object):
    import os
    import signal
    import time

    from pgpose.data.onepose import read_object
    from pgpose.errors import EstimationError
    from pgpose.eval.workers import FrameJob

    frame = read_object(tiny_object).tests[0].frames[0]
    with FramePool(2) as pool:
        for f in [pool._pool.submit(time.sleep, 0.3) for _ in range(2)]:  # start both workers
            f.result()
        for pid in list(pool._pool._processes):
            os.kill(pid, signal.SIGKILL)
        with pytest.raises(EstimationError, match="worker process died"):
            list(pool.run([FrameJob("no-record", {}, "learned", frame)] * 3))


def test_workers_end_with_a_killed_parent(tmp_path):
    """A killed evaluating process (no clean-up) must not leave its workers waiting forever."""
    import os
    import signal
    import subprocess
    import sys
    import time

    code = ("import os, sys, time\n"
            "from pgpose.eval.workers import FramePool\n"
            "pool = FramePool(2)\n"
            "futures = [pool._pool.submit(time.sleep, 0.3) for _ in range(2)]\n"
            "[f.result() for f in futures]\n"
            "print(' '.join(map(str, pool._pool._processes)), flush=True)\n"
            "time.sleep(120)\n")
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}  # the orphaned resource tracker's leak report
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env)
    try:
        pids = [int(x) for x in proc.stdout.readline().split()]
        assert len(pids) == 2
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()

    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/status") as f:
                return "zombie" not in f.read()
        except FileNotFoundError:
            return False

    deadline = time.monotonic() + 20
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [p for p in pids if alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"workers {left} outlived their parent"
