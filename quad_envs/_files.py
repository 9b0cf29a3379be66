"""File writing shared by every layer: atomic writes and JSON-safe values."""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np


def atomic_write(path: str | os.PathLike, write: Callable) -> Path:
    """``write(binary file)`` into a temporary file beside ``path``, fsync, then rename over it:
    readers see the old file or the whole new one, never a part."""
    path = check_output_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # never leave the temporary file behind
        tmp.unlink(missing_ok=True)
        raise
    return path


def check_output_path(path: str | os.PathLike, what: str = "output file", folder: bool = False) -> Path:
    """``path`` as a Path if a file (``folder``: a folder) can be written there, else an
    ``OSError`` in one line: a folder where a file is wanted or the reverse, a nearest existing
    parent that is a file, or one that is not writable. Call it before long work."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{what} {path} is a file, not a folder")
    if not folder and path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder; give a file name")
    nearest = path if folder else path.parent
    while not nearest.exists() and nearest != nearest.parent:
        nearest = nearest.parent
    if not nearest.is_dir():
        raise NotADirectoryError(f"{what} {path}: {nearest} is a file, not a folder")
    if not os.access(nearest, os.W_OK | os.X_OK):
        raise PermissionError(f"{what} {path}: {nearest} is not writable")
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    data = text.encode("utf-8")
    return atomic_write(path, lambda f: f.write(data))


def json_safe(value: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays unwrapped, non-finite floats as None, paths
    and other objects as strings. ``json.dumps(json_safe(x), allow_nan=False)`` always passes."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def write_json(path: str | os.PathLike, data: Any) -> Path:
    """``data`` as indented JSON (see :func:`json_safe`), written atomically."""
    return atomic_write_text(path, json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
