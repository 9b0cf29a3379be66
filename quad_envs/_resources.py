"""Where the package's data lives: inside the installed wheel, or beside a source checkout."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

SOURCE_ROOT = Path(__file__).resolve().parent.parent


def data_root(package: str, source_folder: str, probe: str):
    """The folder holding ``probe``: data package ``package`` when installed (a Traversable,
    possibly a namespace package's MultiplexedPath), else ``<checkout>/<source_folder>``."""
    try:
        root = importlib.resources.files(package)
        if root.joinpath(probe).is_file():
            return root
    except (ModuleNotFoundError, TypeError):
        pass
    return SOURCE_ROOT / source_folder


def data_file(package: str, source_folder: str, name: str) -> Path:
    """A real filesystem path to data file ``name`` (see :func:`data_root`)."""
    path = Path(str(data_root(package, source_folder, name).joinpath(name)))
    if not path.is_file():
        raise FileNotFoundError(f"QuadTrack data file not found: {path} (package {package})")
    return path
