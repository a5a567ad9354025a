"""Typed errors raised by pgpose.

Every error a user can trigger with bad input derives from :class:`PgposeError`. The CLI turns
these into a one-line message and a non-zero exit code instead of a traceback, so each message
must say *what* was wrong, *where* (file, field, component) and *what was expected*.
"""

from __future__ import annotations

from pathlib import Path


class PgposeError(Exception):
    """Base class of every error pgpose raises on purpose."""


class ShapeError(PgposeError, ValueError):
    """A tensor or array has the wrong shape, dtype or value range."""


class ConfigError(PgposeError, ValueError):
    """A configuration value, override string or variant is invalid."""


class RegistryError(PgposeError, KeyError):
    """Base class of registry lookup and registration errors."""

    def __str__(self) -> str:  # KeyError quotes its message; we want it verbatim.
        return str(self.args[0]) if self.args else ""


class UnknownComponentError(RegistryError):
    """A component name or kind is not registered."""


class DuplicateComponentError(RegistryError):
    """Two components were registered under the same kind and name."""


class DataError(PgposeError):
    """A dataset file is missing, unreadable or holds unexpected content.

    Args:
        path: the offending file or folder.
        problem: what is wrong, phrased so that ``f"{path}: {problem}"`` reads as a sentence.
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class RecordError(DataError):
    """An object record is missing, corrupt, incomplete or of an unsupported format version."""


class NewerFormatError(RecordError):
    """A record written by a newer pgpose, in a format this one cannot read."""


class EstimationError(PgposeError):
    """A pose could not be estimated for one image (object not found, too few correspondences)."""


class MissingDependencyError(PgposeError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""
