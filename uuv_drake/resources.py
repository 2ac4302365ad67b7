"""Where the package's data are: the robot models and the scenario files.

The one definition of both folders. In a checkout the top-level ``models/`` and
``diagrams/`` are the source, reached through the symlinks ``uuv_drake/models``
and ``uuv_drake/diagrams``; a built wheel holds real copies of them (setuptools
package data, pyproject.toml). Either way they are found through
``importlib.resources``, so an installed package uses its own copies, wherever
it runs from.
"""

from importlib.resources import files
from pathlib import Path

__all__ = ["DIAGRAMS_DIR", "MODELS_DIR", "PACKAGE_XML"]


def _package_folder(name: str) -> Path:
    # Drake's parser takes file paths, so the folder must be on disk (not in a zip).
    return Path(str(files("uuv_drake") / name)).resolve()


MODELS_DIR: Path = _package_folder("models")
"""SDF models and meshes; ``package://uuv_drake/...`` resolves here (``PACKAGE_XML``)."""
DIAGRAMS_DIR: Path = _package_folder("diagrams")
"""The shipped scenarios, one ``<name>.yaml`` each."""
PACKAGE_XML: Path = MODELS_DIR / "package.xml"
"""Register with ``parser.package_map().AddPackageXml(str(PACKAGE_XML))``."""
