"""Where the package's data lives: inside the installed wheel, or beside a source checkout."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

_SOURCE_ROOT = Path(__file__).resolve().parent.parent


def data_dir(package: str, source_folder: str) -> Path:
    """The folder of data package ``package`` (installed), else ``<checkout>/<source_folder>``."""
    try:
        root = importlib.resources.files(package)
        path = Path(str(root))
        if path.is_dir():
            return path
    except ModuleNotFoundError:
        pass
    path = _SOURCE_ROOT / source_folder
    if not path.is_dir():
        raise FileNotFoundError(f"QuadTrack data folder not found: neither package {package} nor {path}")
    return path
