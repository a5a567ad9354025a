"""Entry point of the ``pgpose`` command.

Each sub-command lives in its own module of this package and exposes ``register(app)``. The
:func:`main` wrapper turns every :class:`~pgpose.errors.PgposeError`, and every ``OSError`` (a
folder that cannot be written, a full disk), into one line on stderr and exit code 2 (1 is
reserved for "ran, but nothing could be estimated"), never a traceback.
"""

from __future__ import annotations

import importlib
import os
import sys

import typer

from pgpose.errors import PgposeError

#: Sub-command modules, in the order ``pgpose --help`` lists them.
COMMAND_MODULES = [
    "pgpose.cli.plugins",
    "pgpose.cli.variants",
    "pgpose.cli.synth",
    "pgpose.cli.check",
    "pgpose.cli.build",
    "pgpose.cli.records",
    "pgpose.cli.render",
    "pgpose.cli.demo",
    "pgpose.cli.pose",
    "pgpose.cli.evaluate",
]

app = typer.Typer(
    name="pgpose",
    help="Model-free 6D pose estimation of low-texture objects with planar Gaussian splatting.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)

for _mod in COMMAND_MODULES:
    importlib.import_module(_mod).register(app)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    try:
        rv = app(args=argv, standalone_mode=False)
        if isinstance(rv, int):
            return rv
    except PgposeError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        return 2
    except OSError as e:  # a folder that cannot be written, a full disk, a path that is a file
        if os.environ.get("PGPOSE_DEBUG"):
            raise
        where = f"{e.filename}: " if e.filename else ""
        typer.secho(f"error: {where}{e.strerror or e}", fg="red", err=True)
        return 2
    except KeyboardInterrupt:
        typer.secho("interrupted; re-run the same command to continue where it stopped", fg="yellow", err=True)
        return 130
    except typer.Exit as e:
        return e.exit_code
    except typer.Abort:
        return 130
    except Exception as e:  # usage errors and the like
        # Usage errors are click's ClickException, or typer's own copy of it where typer no longer
        # depends on click (0.2x): both show themselves and carry an exit code.
        show, code = getattr(e, "show", None), getattr(e, "exit_code", None)
        if callable(show) and isinstance(code, int):
            show()
            return code
        if os.environ.get("PGPOSE_DEBUG"):
            raise
        typer.secho(f"internal error: {type(e).__name__}: {e} (set PGPOSE_DEBUG=1 for a traceback)", fg="red", err=True)
        return 3
    return 0


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    run()
