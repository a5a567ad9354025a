"""Plugin discovery through real entry points (a ``.dist-info`` on a temporary ``sys.path``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pgpose import registry

REPO = Path(__file__).resolve().parents[1]
EXAMPLE_SRC = REPO / "examples" / "pgpose-mssd" / "src"


def make_dist(site: Path, dist: str, entry_points: dict[str, str], modules: dict[str, str] | None = None) -> None:
    """Write an installed-distribution stub: ``<dist>.dist-info`` with METADATA and entry_points.txt."""
    info = site / f"{dist.replace('-', '_')}-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1.0\n")
    lines = ["[pgpose.plugins]"] + [f"{k} = {v}" for k, v in entry_points.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    for rel, src in (modules or {}).items():
        p = site / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(src)


GOOD = """
from pgpose.registry import register

@register("metric", "test-plugin-max")
def max_error(a, b):
    '''Largest absolute difference (test plugin).'''
    return float(abs(a - b).max())
"""

BROKEN = "raise ImportError('this plugin is broken on purpose')\n"


@pytest.fixture
def plugin_site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    site = tmp_path / "site"
    make_dist(site, "good-plugin", {"good": "good_plugin_mod"}, {"good_plugin_mod.py": GOOD})
    make_dist(site, "broken-plugin", {"broken": "broken_plugin_mod"}, {"broken_plugin_mod.py": BROKEN})
    make_dist(site, "pgpose-mssd", {"mssd": "pgpose_mssd.metric"})
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.syspath_prepend(str(EXAMPLE_SRC))
    yield site
    for kind, name in [("metric", "test-plugin-max"), ("metric", "mssd")]:
        registry.REGISTRY.unregister(kind, name)
    for mod in ["good_plugin_mod", "broken_plugin_mod", "pgpose_mssd", "pgpose_mssd.metric"]:
        sys.modules.pop(mod, None)
    registry.REGISTRY.failures = []


def test_discovery_records_source_and_failures(plugin_site: Path) -> None:
    registry.kinds()  # builtins loaded first
    failures = registry.REGISTRY.reload_plugins()
    entry = registry.get("metric", "test-plugin-max")
    assert entry.source == "good-plugin"
    assert entry.obj(np.array([1.0, 2.0]), np.array([1.5, 0.0])) == 2.0
    assert [f.distribution for f in failures] == ["broken-plugin"]
    assert "broken on purpose" in failures[0].error
    # the example plugin's component is real
    mssd = registry.get("metric", "mssd")
    assert mssd.source == "pgpose-mssd"
    pts = np.eye(3) * 0.1
    R = np.eye(3)
    assert mssd.obj(R, [0.01, 0, 0], R, [0, 0, 0], pts) == pytest.approx(0.01)


def test_cli_reports_broken_plugin_without_breaking(plugin_site: Path) -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(plugin_site), str(EXAMPLE_SRC)]), COLUMNS="200")
    out = subprocess.run([sys.executable, "-m", "pgpose.cli.main", "plugins"], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "test-plugin-max" in out.stdout and "good-plugin" in out.stdout
    assert "mssd" in out.stdout and "pgpose-mssd" in out.stdout
    assert "broken-plugin" in out.stdout and "broken on purpose" in out.stdout
    assert "Traceback" not in out.stdout + out.stderr
    out = subprocess.run([sys.executable, "-m", "pgpose.cli.main", "variants"], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
