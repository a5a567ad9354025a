"""Package discovery that installs the top-level ``cli/`` folder as ``pgpose.cli``.

Everything else is declared in pyproject.toml; this file only exists because setuptools'
declarative ``packages.find`` cannot map a top-level folder into the package.
"""

from setuptools import find_packages, setup

packages = find_packages(include=["pgpose", "pgpose.*"])
packages += ["pgpose.cli"] + [f"pgpose.cli.{p}" for p in find_packages("cli")]

setup(packages=packages, package_dir={"pgpose": "pgpose", "pgpose.cli": "cli"})
