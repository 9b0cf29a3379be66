"""Generating the dataset files from the shapes."""

from __future__ import annotations
import json
import math
import os
from pathlib import Path
from typing import Mapping
import numpy as np
from quad_envs.dataset import shapes as _shapes
from quad_envs.dataset.records import COMMON_NAMES, COMPLEXITY_METHODS, Trajectory, _INDEX_FILE, _index, _load_named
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


def write_dataset(folder: str | os.PathLike, dataset: Mapping[str, Trajectory] | None = None) -> Path:
    """Write one CSV per trajectory and ``index.json`` into ``folder`` (created if needed).

    CSVs listed in an ``index.json`` already there but no longer in the dataset are removed.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    dataset = generate() if dataset is None else dataset
    old_index = folder / _INDEX_FILE
    if old_index.is_file():
        try:
            stale = {e["name"] for e in json.loads(old_index.read_text(encoding="utf-8"))} - set(dataset)
        except (ValueError, KeyError, TypeError):
            stale = set()
        for name in stale:
            (folder / f"{name}.csv").unlink(missing_ok=True)
    for name, traj in dataset.items():
        (folder / f"{name}.csv").write_text(format_csv(traj.points), encoding="utf-8", newline="\n")
    old_index.write_text(format_index(build_index(dataset)), encoding="utf-8", newline="\n")
    _index.cache_clear()
    _load_named.cache_clear()
    return folder
