"""The files mjexo ships: the MJCF models, their shared includes and the drive files.

They live in `exo_mjcf/` at the top of the repository (the models beside each other) and are
installed inside the package as `mjexo.exo_mjcf` (pyproject.toml maps the folder), so an installed
mjexo finds them wherever it runs. MuJoCo reads models and their includes from real files, so the
folder is returned as a path: a wheel installs unpacked, never as a zip.
"""

from __future__ import annotations

import pathlib
from importlib import resources


def models_dir() -> pathlib.Path:
    """The folder of the shipped models (exo_mjcf/; drive files in its drives/)."""
    return pathlib.Path(str(resources.files("mjexo.exo_mjcf")))
