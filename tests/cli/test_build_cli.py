"""`pgpose build` through the real CLI entry point, on a tiny synthetic object."""

from __future__ import annotations

from pgpose.cli.main import main


def test_build_then_reuse_and_warn_on_a_capped_network(tiny_object, tiny_overrides, tmp_path, capsys):
    def _sets(*extra: str) -> list[str]:
        return [a for o in (*tiny_overrides(), *extra) for a in ("--set", o)]

    store = str(tmp_path / "store")
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", *_sets()]) == 0
    err = capsys.readouterr().err
    assert "record" in err and "total" in err and "warning" not in err
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", *_sets()]) == 0
    assert "record exists" in capsys.readouterr().err
    # a training loop that hits its wall-clock cap says so: the weights then depend on the machine
    capped = _sets("corrnet.iterations=50", "corrnet.max_seconds=1e-9")
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", *capped]) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "warning" in err and "corrnet.max_seconds" in err and "of 50 steps" in err


def test_build_bad_override_is_a_clear_error(tiny_object, tmp_path, capsys):
    rc = main(["build", "--data", str(tiny_object), "--store", str(tmp_path), "--profile", "quick",
               "--set", "corrnet.nonsense=1"])
    assert rc == 2 and "nonsense" in capsys.readouterr().err
