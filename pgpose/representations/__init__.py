"""Object representations: vanilla 3DGS and planar GS (PGS), and their building blocks.

Importing this package registers the ``representation`` components ``vanilla`` and ``pgs``.
"""

from pgpose.representations import pgs, vanilla  # noqa: F401  (registration)
