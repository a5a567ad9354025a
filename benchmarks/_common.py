"""Shared helpers of the benchmark scripts: subprocess runs with peak RSS, tables, result files."""

from __future__ import annotations

import csv
import json
import resource
import subprocess
import sys
from pathlib import Path
from typing import Any


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_json_subprocess(args: list[str]) -> dict[str, Any]:
    """Run ``python <args>`` and parse the JSON object printed on the last stdout line."""
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"subprocess {' '.join(args)} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def write_results(out: Path, name: str, rows: list[dict[str, Any]], markdown: str) -> None:
    """Write ``name``.json, .csv and .md into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(rows, indent=2))
    if rows:
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with open(out / f"{name}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
    (out / f"{name}.md").write_text(markdown)


def markdown_table(header: list[str], rows: list[list[Any]]) -> str:
    """A GitHub-flavoured Markdown table."""
    fmt = lambda v: f"{v:.3g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def print_table(title: str, header: list[str], rows: list[list[Any]]) -> None:
    """Print a rich table of ``rows`` under ``header`` on stdout."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for h in header:
        table.add_column(h)
    for r in rows:
        table.add_row(*map(str, r))
    Console().print(table)


def full_record_key(profile: str, overrides: list[str], seed: int = 0) -> str:
    """The store key of the ``full`` variant's record built with ``profile``, ``overrides`` and ``seed``."""
    from pgpose.build import apply_profile, record_key

    return record_key(*apply_profile("full", profile, list(overrides)), seed)


def full_record(store: Any, object_name: str, profile: str, overrides: list[str], seed: int = 0) -> str | None:
    """The store key of ``object_name``'s record of the ``full`` variant for ``profile``,
    ``overrides`` and ``seed`` (one built before some of today's config fields existed counts,
    :func:`pgpose.build.matching_record`), or None."""
    from pgpose.build import apply_profile, matching_record

    return matching_record(store, object_name, *apply_profile("full", profile, list(overrides)), seed)


def full_records(store: Any, objects: list[Any], profile: str, overrides: list[str], seed: int = 0) -> dict[str, str]:
    """The store key of each object's record of the ``full`` variant for ``profile``,
    ``overrides`` and ``seed`` (by object name), checked present for every object before any
    work is done.

    Another configuration's record (an ablation row, another profile) would answer for another
    configuration, so none is taken in its place.

    Raises:
        SystemExit: an object lacks the record; the message lists the object's records and the
            ``pgpose build`` command that makes the missing one.
    """
    keys = {}
    for obj in objects:
        key = full_record(store, obj.name, profile, overrides, seed)
        if key is None:
            sets = "".join(f" --set {o}" for o in overrides) + (f" --seed {seed}" if seed else "")
            known = store.keys(obj.name) if obj.name in store.objects() else []
            raise SystemExit(f"{obj.name}: no record of the full variant with the {profile} profile (key "
                             f"{full_record_key(profile, overrides, seed)}) in {store.root}; its records: "
                             f"{', '.join(known) or 'none'}. Build it with: pgpose build --data {obj.path} "
                             f"--profile {profile} --store {store.root}{sets}")
        keys[obj.name] = key
    return keys
