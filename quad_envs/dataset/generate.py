"""Generating the dataset files from the shapes."""

from __future__ import annotations
import json
import math
import os
import re
from pathlib import Path
from typing import Mapping
import numpy as np
from quad_envs.dataset import shapes as _shapes
from quad_envs.dataset.records import COMMON_NAMES, COMPLEXITY_METHODS, Trajectory, INDEX_FILE, clear_caches
from quad_envs.dataset.complexity import complexity, complexity_levels

def generate() -> dict[str, Trajectory]:
    """Build the whole dataset deterministically: the 20 base shapes, then the variants."""
    base = _shapes.base_shapes()
    out: dict[str, Trajectory] = {}
    for name, pts in base.items():
        cls = "common" if name in COMMON_NAMES else "uncommon"
        split = "held_out" if name in _shapes.HELD_OUT_BASE else "train"
        out[name] = Trajectory(name, _shapes.finish(pts), (cls, name, split))
    for spec in _shapes.variants(base):
        if spec.name in out:
            raise AssertionError(f"duplicate trajectory name {spec.name}")
        pts = _shapes.finish(spec.points)
        _shapes.check_variant(spec.name, pts)
        held = spec.held_out or spec.family in _shapes.HELD_OUT_BASE
        out[spec.name] = Trajectory(spec.name, pts, ("uncommon", spec.family, "held_out" if held else "train"))
    return out


def format_csv(points: np.ndarray) -> str:
    """The CSV text of a waypoint array: header ``x,y,z``, 3 decimals, ``\\n`` line ends."""
    pts = np.round(np.asarray(points, dtype=np.float64), 3) + 0.0  # + 0.0: never "-0.000"
    rows = ["x,y,z"] + [f"{x:.3f},{y:.3f},{z:.3f}" for x, y, z in pts]
    return "\n".join(rows) + "\n"


def _json_number(value: float, digits: int) -> float | None:
    return round(float(value), digits) if math.isfinite(value) else None


def build_index(dataset: Mapping[str, Trajectory]) -> list[dict]:
    """The content of ``index.json`` for a dataset (as returned by :func:`generate`)."""
    common = [n for n in dataset if "common" in dataset[n].tags]
    levels = dict(zip(common, complexity_levels([complexity(dataset[n].points) for n in common]).tolist()))
    index = []
    for name, traj in dataset.items():
        index.append({
            "name": name,
            "tags": list(traj.tags),
            "n_points": traj.n_points,
            "length_m": _json_number(traj.length, 4),
            "complexity": {m: _json_number(complexity(traj.points, m), 6) for m in COMPLEXITY_METHODS},
            "complexity_level_common": levels.get(name),
        })
    return index


def format_index(index: list[dict]) -> str:
    """One JSON object per line, so that diffs of the index stay readable."""
    rows = [json.dumps(entry, allow_nan=False) for entry in index]
    return "[\n" + ",\n".join(rows) + "\n]\n"


_INDEX_KEYS = ("name", "tags", "n_points", "length_m", "complexity", "complexity_level_common")
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


class DatasetFolderError(ValueError):
    """A folder ``write_dataset`` refuses to write: not one it wrote, or a name leaving it."""


def _csv_path(folder: Path, name: object) -> Path:
    """``folder/<name>.csv``, refusing a name that is not a plain file name (separators, ``..``,
    an absolute path) or a file that resolves outside ``folder`` (a symbolic link)."""
    if not isinstance(name, str) or not _PLAIN_NAME.fullmatch(name) or ".." in name:
        raise DatasetFolderError(f"{folder / INDEX_FILE}: trajectory name {name!r} is not a plain file name; "
                                 "refusing to touch a path outside the folder")
    path = folder / f"{name}.csv"
    if path.resolve().parent != folder.resolve():
        raise DatasetFolderError(f"{path} resolves outside {folder} (a link?); refusing to write it")
    return path


def _names_written_here(folder: Path) -> list[str]:
    """The names of the ``index.json`` this module wrote in ``folder`` ([] for a new or empty
    folder). Refused: a non-empty folder without one, or an index that ``format_index`` did not
    write (other keys, other layout): the user's own files are never overwritten."""
    if not folder.exists():
        return []
    if not folder.is_dir():
        raise DatasetFolderError(f"--out {folder} is a file, not a folder")
    index = folder / INDEX_FILE
    if not index.is_file():
        if any(folder.iterdir()):
            raise DatasetFolderError(f"{folder} is not empty and holds no {INDEX_FILE} written by quadtrack-dataset; "
                                     "pass --out a new or empty folder")
        return []
    if index.is_symlink():
        raise DatasetFolderError(f"{index} is a link; refusing to write through it")
    try:
        text = index.read_text(encoding="utf-8")
        entries = json.loads(text)
        ours = (isinstance(entries, list) and all(isinstance(e, dict) and tuple(e) == _INDEX_KEYS for e in entries)
                and text == format_index(entries))
    except (ValueError, OSError):
        ours = False
    if not ours:
        raise DatasetFolderError(f"{index} was not written by quadtrack-dataset; refusing to overwrite the folder "
                                 "(pass --out a new or empty folder)")
    return [e["name"] for e in entries]


def write_dataset(folder: str | os.PathLike, dataset: Mapping[str, Trajectory] | None = None) -> Path:
    """Write one CSV per trajectory and ``index.json`` into ``folder`` (created if needed).

    ``folder`` must be new, empty, or one this function wrote (its ``index.json`` as
    :func:`format_index` writes it); else :class:`DatasetFolderError`, before anything is
    touched. CSVs listed in the old index but no longer in the dataset are removed. Every name
    must be a plain file name: no path outside ``folder`` is ever read, written or removed.
    """
    folder = Path(folder)
    old_names = _names_written_here(folder)
    dataset = generate() if dataset is None else dataset
    stale = [_csv_path(folder, n) for n in old_names if n not in dataset]
    targets = {name: _csv_path(folder, name) for name in dataset}
    folder.mkdir(parents=True, exist_ok=True)
    for path in stale:
        path.unlink(missing_ok=True)
    for name, traj in dataset.items():
        targets[name].write_text(format_csv(traj.points), encoding="utf-8", newline="\n")
    (folder / INDEX_FILE).write_text(format_index(build_index(dataset)), encoding="utf-8", newline="\n")
    clear_caches()
    return folder
