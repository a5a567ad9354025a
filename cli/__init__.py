"""The ``pgpose`` command-line interface (installed as :mod:`pgpose.cli`)."""
