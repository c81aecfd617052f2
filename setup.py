"""Shim for colcon's ament_python build (`setup.py install`, `develop`): pyproject.toml configures the package."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from setuptools import setup
from setuptools.dist import Distribution

SOURCE = Path(__file__).resolve().parent  # the checkout, also when colcon runs this file through a link


class ColconDistribution(Distribution):
    """Two things colcon does not expect of a pyproject.toml-configured package, mended where they arise."""

    def parse_config_files(self, filenames: Iterable[str | os.PathLike[str]] | None = None,
                           ignore_option_errors: bool = False) -> None:
        if filenames is None and not Path("pyproject.toml").is_file():
            # `colcon build --symlink-install` runs `setup.py develop` in its build directory, where it links
            # setup.py, setup.cfg, the packages and the data files but not pyproject.toml
            filenames = [*self.find_config_files(), str(SOURCE / "pyproject.toml")]
        super().parse_config_files(filenames, ignore_option_errors)
        requires = getattr(self, "python_requires", None)
        if requires is not None:
            # colcon-python-setup-py reads this distribution back with ast.literal_eval, and setuptools keeps
            # requires-python from pyproject.toml as a SpecifierSet: keep the string setup(python_requires=...) keeps
            self.python_requires = self.metadata.python_requires = str(requires)


setup(distclass=ColconDistribution)
