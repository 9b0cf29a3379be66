"""The QuadTrack trajectory dataset: waypoint lists, their tags, loading, and complexity.

A trajectory is a list of 3D waypoints (metres, z up, no timing) that the drone must visit in
order. The dataset holds the reference report's 20 base shapes, exactly as it generates them,
plus derived variants; each has three tags: ``"common"`` (the 14 of the report's Table II) or
``"uncommon"``, its family (the base shape it comes from, or ``"composite"``), and its split
``"train"`` or ``"held_out"``::

    from quad_envs import trajectories
    trajectories.names("held_out")           # ['wheel', 'roll', ...]
    traj = trajectories.load("circle")       # or a path to your own CSV with header x,y,z
    traj.points, traj.tags, traj.length
    trajectories.complexity(traj.points, method="curvature")

Files: ``trajectories/<name>.csv`` (header ``x,y,z``, 3 decimals) and ``trajectories/index.json``,
installed as the package ``quad_envs.trajectory_data``. ``python -m quad_envs.trajectories
regenerate`` rewrites them from :func:`generate`; ``... plots --out DIR`` draws them.
See docs/dataset.md.
"""

from __future__ import annotations

import argparse
import difflib
import functools
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from quad_envs import _trajectory_shapes as _shapes
from quad_envs._resources import data_root

__all__ = [
    "COMMON_NAMES", "BASE_NAMES", "COMPLEXITY_METHODS", "COORDINATE_BOUNDS", "SPLITS",
    "Trajectory", "names", "tags", "load", "read_csv", "complexity", "complexity_levels",
    "generate", "write_dataset", "format_csv", "build_index", "plot_gallery", "plot_complexity", "main",
]

COMMON_NAMES: tuple[str, ...] = _shapes.COMMON_NAMES
BASE_NAMES: tuple[str, ...] = tuple(_shapes.base_shapes())
SPLITS: tuple[str, ...] = ("train", "held_out")
COMPLEXITY_METHODS: tuple[str, ...] = ("reference", "report", "curvature")

#: Bounds on every coordinate of a trajectory loaded from a CSV, in metres (inclusive), per axis
#: x, y, z. Beyond them a file is refused: it is almost surely in the wrong unit (mm) or corrupt.
COORDINATE_BOUNDS: tuple[tuple[float, float], ...] = ((-100.0, 100.0), (-100.0, 100.0), (0.0, 100.0))

#: Tags that are not family names.
_CLASS_TAGS = ("common", "uncommon")
_USER_TAG = "user"
_RESERVED_TAGS = frozenset(_CLASS_TAGS + SPLITS + (_USER_TAG,))

_HEADER = ("x", "y", "z")
_INDEX_FILE = "index.json"
_SOURCE_FOLDER = Path(__file__).resolve().parent.parent / "trajectories"


# =========================================================================== the record


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One trajectory: a name, waypoints ``points`` of shape (n, 3) in metres (read-only), and tags.

    Dataset trajectories have tags ``(class, family, split)``, e.g. ``("common", "circle",
    "train")``; a trajectory loaded from a user's CSV has ``("user",)``.
    """

    name: str
    points: np.ndarray
    tags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64)  # always a private copy
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ValueError(f"trajectory {self.name!r}: points must have shape (n >= 2, 3), got {pts.shape}")
        pts.flags.writeable = False
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "tags", tuple(self.tags))

    @property
    def family(self) -> str:
        """The base shape it derives from (``"composite"`` for joined shapes, ``"user"`` for a user CSV)."""
        for tag in self.tags:
            if tag not in _RESERVED_TAGS:
                return tag
        return _USER_TAG if _USER_TAG in self.tags else self.name

    @property
    def split(self) -> str:
        """``"train"`` or ``"held_out"``; a user's trajectory was never trained on, so ``"held_out"``."""
        return "train" if "train" in self.tags else "held_out"

    @property
    def length(self) -> float:
        """Path length in metres: the sum of the segment lengths."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trajectory):
            return NotImplemented
        return (self.name, self.tags) == (other.name, other.tags) and np.array_equal(self.points, other.points)

    def __hash__(self) -> int:
        return hash((self.name, self.tags, self.points.tobytes()))

    def __repr__(self) -> str:
        return f"Trajectory({self.name!r}, n_points={self.n_points}, length={self.length:.2f} m, tags={self.tags})"


# =========================================================================== where the data is


def _data_dir():
    """The dataset folder: the installed package ``quad_envs.trajectory_data``, else the checkout's
    ``trajectories/`` folder next to ``quad_envs/``. Returns a Traversable (a Path in a checkout)."""
    return data_root("quad_envs.trajectory_data", "trajectories", _INDEX_FILE)


@functools.lru_cache(maxsize=None)
def _index() -> tuple[dict, ...]:
    folder = _data_dir()
    index_file = folder.joinpath(_INDEX_FILE)
    try:
        text = index_file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(
            f"trajectory index not found: {index_file}; run `python -m quad_envs.trajectories regenerate`"
        ) from None
    return tuple(json.loads(text))


def _valid_tags() -> list[str]:
    tags: dict[str, None] = {"all": None}
    for tag in _CLASS_TAGS + SPLITS:
        tags[tag] = None
    for entry in _index():
        for tag in entry["tags"]:
            tags[tag] = None
    return list(tags)


def names(tag: str | None = None) -> list[str]:
    """Dataset names in index order; ``tag`` keeps those carrying it.

    Tags: ``"common"``, ``"uncommon"``, ``"train"``, ``"held_out"`` or a family name
    (``"circle"``, ``"composite"``, ...); ``None`` or ``"all"`` gives every name. An unknown tag
    raises ``ValueError`` listing the valid ones.
    """
    entries = _index()
    if tag is None or tag == "all":
        return [e["name"] for e in entries]
    valid = _valid_tags()
    if tag not in valid:
        raise ValueError(f"unknown trajectory tag {tag!r}; valid tags: {', '.join(valid)}")
    return [e["name"] for e in entries if tag in e["tags"]]


def tags(name: str) -> tuple[str, ...]:
    """The tags of a dataset trajectory."""
    for entry in _index():
        if entry["name"] == name:
            return tuple(entry["tags"])
    raise _unknown_name(name)


def _unknown_name(name: str) -> ValueError:
    all_names = names()
    close = difflib.get_close_matches(name, all_names, n=5, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else f"; known names: {', '.join(all_names)}"
    return ValueError(f"unknown trajectory {name!r} (not a dataset name nor an existing .csv file){hint}")


# =========================================================================== loading


def load(name_or_path: str | os.PathLike) -> Trajectory:
    """A dataset trajectory by name, or a user's CSV by path (``str`` or ``pathlib.Path``).

    A ``Path``, or a string that is not a dataset name and looks like a path (ends in ``.csv``,
    contains a path separator, or names an existing file), is read with :func:`read_csv`; its
    trajectory is named after the file stem and tagged ``("user",)``. An unknown name raises
    ``ValueError`` naming close matches; a missing file raises ``FileNotFoundError``.
    """
    if isinstance(name_or_path, Trajectory):
        return name_or_path
    if isinstance(name_or_path, os.PathLike):
        return read_csv(name_or_path)
    if not isinstance(name_or_path, str):
        raise TypeError(f"load() takes a dataset name or a path, got {type(name_or_path).__name__}")
    name = name_or_path
    if name in names():
        return _load_named(name)
    looks_like_path = name.lower().endswith(".csv") or "/" in name or os.sep in name or Path(name).is_file()
    if looks_like_path:
        return read_csv(name)
    raise _unknown_name(name)


@functools.lru_cache(maxsize=None)
def _load_named(name: str) -> Trajectory:
    file = _data_dir().joinpath(f"{name}.csv")
    points = parse_csv(file.read_text(encoding="utf-8"), source=str(file))
    return Trajectory(name, points, tags(name))


def read_csv(path: str | os.PathLike) -> Trajectory:
    """Read and validate a user's CSV (see :func:`parse_csv`); tags ``("user",)``, name = file stem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"trajectory file not found: {path}")
    text = path.read_text(encoding="utf-8-sig")
    return Trajectory(path.stem, parse_csv(text, source=str(path)), (_USER_TAG,))


def parse_csv(text: str, source: str = "<string>") -> np.ndarray:
    """Parse and validate the text of a trajectory CSV into an (n, 3) float64 array.

    Format: a header line ``x,y,z`` (whitespace around the fields is ignored), then one waypoint
    per line, three comma-separated finite numbers in metres. Blank lines are skipped. Refused,
    with a ``ValueError`` of the form ``"<source>: line <k>: <problem>"`` (k counts lines of the
    file from 1): an empty file, a missing or wrong header, a row without exactly 3 columns, a
    non-numeric or non-finite value, a coordinate outside :data:`COORDINATE_BOUNDS`, a point equal
    to the one before it, and fewer than 2 distinct points.
    """
    lines = text.splitlines()
    numbered = [(k, line) for k, line in enumerate(lines, start=1) if line.strip()]

    def fail(lineno: int, problem: str) -> ValueError:
        return ValueError(f"{source}: line {lineno}: {problem}")

    if not numbered:
        raise fail(1, "empty file: expected a header line 'x,y,z' and at least 2 waypoints")
    head_no, head = numbered[0]
    fields = tuple(f.strip() for f in head.split(","))
    if fields != _HEADER:
        if _all_numbers(fields):
            raise fail(head_no, f"missing header: the first line must be 'x,y,z', got {head.strip()!r}")
        raise fail(head_no, f"wrong header: expected 'x,y,z', got {head.strip()!r}")

    rows: list[tuple[float, float, float]] = []
    row_lines: list[int] = []
    for lineno, line in numbered[1:]:
        cells = line.split(",")
        if len(cells) != 3:
            raise fail(lineno, f"expected 3 columns (x,y,z), got {len(cells)} columns: {line.strip()!r}")
        values = []
        for axis, cell in zip(_HEADER, cells):
            try:
                value = float(cell.strip())
            except ValueError:
                raise fail(lineno, f"non-numeric value {cell.strip()!r} in column {axis}") from None
            if not math.isfinite(value):
                raise fail(lineno, f"non-finite value {cell.strip()!r} in column {axis}")
            values.append(value)
        for axis, value, (lo, hi) in zip(_HEADER, values, COORDINATE_BOUNDS):
            if not lo <= value <= hi:
                raise fail(lineno, f"{axis} = {value:g} m is out of bounds [{lo:g}, {hi:g}] m")
        if rows and tuple(values) == rows[-1]:
            raise fail(lineno, f"duplicate point: same as the previous waypoint (line {row_lines[-1]})")
        rows.append((values[0], values[1], values[2]))
        row_lines.append(lineno)

    if len(rows) < 2:
        where = row_lines[-1] if row_lines else head_no
        raise fail(where, f"too few points: {len(rows)} waypoint(s), need at least 2 distinct points")
    return np.array(rows, dtype=np.float64)


def _all_numbers(fields: Sequence[str]) -> bool:
    try:
        [float(f) for f in fields]
    except ValueError:
        return False
    return True


# =========================================================================== complexity


_ANGLE_ROUNDOFF_DEG = 1e-5  # arccos(1 - 2^-53) is 8.5e-7 deg: angles below this are round-off
_ONE_DEGREE_TOL = 1e-9

# The "curvature" method's constants (see complexity()).
CURVATURE_SPACING_M = 0.1  # arc-length step of the resampled path
CURVATURE_SMOOTHING_M = 0.1  # standard deviation of the Gaussian window on the turning density
CURVATURE_V_MAX = 6.0  # m/s, the report's top speed
CURVATURE_A_LAT = 9.81  # m/s^2 of lateral acceleration allowed (1 g; a Crazyflie has ~2 g)
CURVATURE_COLLINEAR_DEG = 1.0  # turns below this (e.g. 3-decimal rounding jitter) don't end a segment


def _clean(points) -> np.ndarray:
    pts = np.asarray(points.points if isinstance(points, Trajectory) else points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    if len(pts) > 1:  # consecutive duplicates have no direction: drop them
        keep = np.concatenate([[True], np.any(np.diff(pts, axis=0) != 0.0, axis=1)])
        pts = pts[keep]
    return pts


def _turning_angles_deg(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment lengths l_i and turning angles alpha_i (degrees) between consecutive segments."""
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    if len(seg) < 2:
        return lengths, np.zeros(0)
    unit = seg / lengths[:, None]
    cos = np.clip(np.sum(unit[:-1] * unit[1:], axis=1), -1.0, 1.0)
    alpha = np.degrees(np.arccos(cos))
    alpha[alpha < _ANGLE_ROUNDOFF_DEG] = 0.0
    return lengths, alpha


def complexity(points, method: str = "reference") -> float:
    """How hard a path is, by one of :data:`COMPLEXITY_METHODS`. ``points``: (n, 3) or a Trajectory.

    Common to all: consecutive duplicate points are dropped; ``l_i`` are the segment lengths,
    ``alpha_i`` the turning angles between consecutive segments, in degrees (the arccos of the
    clipped dot product of the unit directions; angles under 1e-5 deg are float round-off of
    arccos near 1 and count as 0, so straight lines score exactly 0).

    ``"reference"`` -- the reference code's score: ``C = sum(alpha_i) / ln(sum(l_i))``. A path
    without turns scores 0. If ``sum(l_i) == 1`` m the denominator is 0: returns ``inf``. Paths
    shorter than 1 m score negative (``ln`` < 0), as in the reference.

    ``"report"`` -- the report's printed equation 2, as written: ``sum(l_i) / ln(sum(alpha_i))``
    (which inverts the reference). Edge cases, defined explicitly and never a numpy warning:
    ``sum(alpha) == 0`` (a straight line) gives ``ln = -inf`` and the score ``0.0``, the limit of
    ``L / ln(A)`` as ``A -> 0+``; ``sum(alpha) == 1`` degree (within 1e-9) gives ``inf``;
    ``0 < sum(alpha) < 1`` gives a negative score.

    ``"curvature"`` -- QuadTrack's own, invariant to re-sampling and sensitive to tight turns:
    the fractional extra flight time that the path's bends force on a vehicle with top speed
    ``V = CURVATURE_V_MAX`` (6 m/s, the report's) and an acceleration limit
    ``A = CURVATURE_A_LAT`` (9.81 m/s^2, used both sideways and along the path)::

        C = T / T_straight - 1 = (1/|D|) * integral over D of (V / v(s)) ds - 1,
        v(s) = the largest speed profile with  v <= V,  v^2 kappa(s) <= A,  |d(v^2)/ds| <= 2 A

    (free speed at both ends). ``kappa(s)`` (1/m) is the curvature as a function of arc length:
    the polyline is re-sampled at a fixed arc-length spacing of about ``CURVATURE_SPACING_M``
    (0.1 m), its turning angles (radians) become a density over the resampled cells, smoothed by
    a Gaussian window of ``CURVATURE_SMOOTHING_M`` (0.1 m, reflected at the ends of ``D``).
    ``D`` is the stretch whose bends the waypoints describe: from the middle of the first
    straight run to the middle of the last (a run ends at a turn of at least
    ``CURVATURE_COLLINEAR_DEG`` = 1 deg), which makes a circle of 30 points score like one of 300,
    and adding points along a straight segment change nothing.
    Properties: straight lines score exactly 0; a circle of radius R scores
    ``sqrt(V^2 / (A R)) - 1`` when ``R < V^2 / A`` (0.92 for R = 1 m, 1.71 for R = 0.5 m, 0 for
    R >= 3.7 m); sharp zig-zags (``sin``, ``line_fold``) and small loops score highest, since a
    corner of angle ``a`` becomes a curvature of about ``a / (2.5 * 0.1 m)`` and forces braking
    before it and acceleration after it. Rotations, mirroring and translations change nothing.
    """
    if method not in COMPLEXITY_METHODS:
        raise ValueError(f"unknown complexity method {method!r}; valid: {', '.join(COMPLEXITY_METHODS)}")
    pts = _clean(points)
    if len(pts) < 2:
        return 0.0
    lengths, alpha = _turning_angles_deg(pts)
    total_alpha = float(alpha.sum())
    total_length = float(lengths.sum())
    if method == "reference":
        if total_alpha == 0.0:
            return 0.0
        log_length = math.log(total_length)
        return math.inf if log_length == 0.0 else total_alpha / log_length
    if method == "report":
        if total_alpha == 0.0:
            return 0.0  # L / ln(0) = L / -inf -> -0.0: reported as 0.0
        if abs(total_alpha - 1.0) <= _ONE_DEGREE_TOL:
            return math.inf
        return total_length / math.log(total_alpha)
    return _curvature_score(pts, lengths, alpha)


def curvature_profile(points) -> tuple[np.ndarray, np.ndarray]:
    """Arc length ``s`` (m) and the smoothed curvature ``kappa(s)`` (1/m) used by ``"curvature"``."""
    pts = _clean(points)
    lengths, alpha = _turning_angles_deg(pts) if len(pts) >= 2 else (np.zeros(0), np.zeros(0))
    return _kappa(pts, lengths, alpha)


def _resample(pts: np.ndarray, lengths: np.ndarray, n_seg: int) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(lengths)])
    target = np.linspace(0.0, s[-1], n_seg + 1)
    return np.stack([np.interp(target, s, pts[:, k]) for k in range(3)], axis=1)


def _described_stretch(lengths: np.ndarray, alpha: np.ndarray) -> tuple[float, float]:
    """The arc-length interval whose curvature the vertices describe: from the middle of the first
    segment to the middle of the last, where runs of (nearly) collinear points count as one segment,
    so that adding points along a straight segment changes nothing."""
    s_vertex = np.cumsum(lengths)[:-1]  # arc length at interior vertices 1..n-2
    turning = np.flatnonzero(alpha >= CURVATURE_COLLINEAR_DEG)
    if turning.size == 0:  # only gentle turns (a densely sampled curve): plain half segments
        return float(lengths[0] / 2), float(lengths.sum() - lengths[-1] / 2)
    first, last, total = s_vertex[turning[0]], s_vertex[turning[-1]], lengths.sum()
    return float(first / 2), float(last + (total - last) / 2)


def _kappa(pts: np.ndarray, lengths: np.ndarray, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if len(alpha) == 0 or not np.any(alpha > 0):
        total = float(lengths.sum())
        return np.array([0.0, total]), np.zeros(2)
    total = float(lengths.sum())
    n_seg = max(2, int(round(total / CURVATURE_SPACING_M)))
    step = total / n_seg
    res = _resample(pts, lengths, n_seg)
    _, theta_deg = _turning_angles_deg(res)
    theta = np.radians(theta_deg)  # turn at resampled vertex k = 1..n_seg-1, at s = k * step
    # Piecewise-constant turning density on a fine grid, each vertex owning [s_k - step/2, s_k + step/2].
    sub = 10
    g = step / sub
    density = np.repeat(theta / step, sub)  # covers [step/2, total - step/2]
    s_grid = step / 2 + g * (np.arange(density.size) + 0.5)
    lo, hi = _described_stretch(lengths, alpha)
    inside = (s_grid >= lo) & (s_grid <= hi)
    if not np.any(inside):
        return np.array([0.0, total]), np.zeros(2)
    density, s_grid = density[inside], s_grid[inside]
    # Gaussian smoothing, reflected at both ends (turning is conserved inside the stretch).
    half = int(math.ceil(4 * CURVATURE_SMOOTHING_M / g))
    taps = np.exp(-0.5 * ((np.arange(-half, half + 1) * g) / CURVATURE_SMOOTHING_M) ** 2)
    taps /= taps.sum()
    padded = np.pad(density, half, mode="symmetric")  # repeats reflections if half > size
    kappa = np.convolve(padded, taps, mode="valid")
    return s_grid, kappa


def _speed_profile(s: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """Fastest speed along the path: v <= V, v^2 * kappa <= A, |d(v^2)/ds| <= 2 A (free ends)."""
    v2 = np.minimum(CURVATURE_V_MAX**2, CURVATURE_A_LAT / np.maximum(kappa, 1e-12))
    a2 = 2.0 * CURVATURE_A_LAT
    forward = a2 * s + np.minimum.accumulate(v2 - a2 * s)  # v2[i] <= v2[j] + 2A (s_i - s_j), j <= i
    backward = -a2 * s + np.minimum.accumulate((v2 + a2 * s)[::-1])[::-1]  # ... for j >= i
    return np.sqrt(np.minimum(v2, np.minimum(forward, backward)))


def _curvature_score(pts: np.ndarray, lengths: np.ndarray, alpha: np.ndarray) -> float:
    s, kappa = _kappa(pts, lengths, alpha)
    if not np.any(kappa > 0):
        return 0.0
    v = _speed_profile(s, kappa)
    return max(0.0, float(np.mean(CURVATURE_V_MAX / v)) - 1.0)


def complexity_levels(scores: Iterable[float] | Mapping[str, float]) -> np.ndarray:
    """The reference's rescale of a set of scores to integer levels 1..10 (its Fig. 10).

    ``level = round(1 + 9 * (score - min) / (max - min))``: the smallest score gets 1, the
    largest 10. If all scores are equal every level is 1. Scores must be finite.
    """
    values = np.asarray(list(scores.values()) if isinstance(scores, Mapping) else list(scores), dtype=np.float64)
    if values.size == 0:
        return np.zeros(0, dtype=int)
    if not np.all(np.isfinite(values)):
        raise ValueError("complexity_levels needs finite scores")
    lo, hi = values.min(), values.max()
    if hi == lo:
        return np.ones(values.size, dtype=int)
    return np.rint(1 + 9 * (values - lo) / (hi - lo)).astype(int)


# =========================================================================== the dataset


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


# =========================================================================== pictures


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_gallery(dataset: Mapping[str, Trajectory], path: str | os.PathLike, dpi: int = 80) -> Path:
    """Every trajectory in 3D, one subplot each; start green, end red; held-out ones titled in red."""
    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator

    items = list(dataset.values())
    cols = min(7, len(items))
    rows = int(math.ceil(len(items) / cols))
    fig = plt.figure(figsize=(3.0 * cols, 3.0 * rows))
    for k, traj in enumerate(items):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        p = traj.points
        ax.plot(p[:, 0], p[:, 1], p[:, 2], "-", color="tab:blue", lw=1.2)
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=2, color="tab:blue")
        ax.scatter(*p[0], s=40, color="green", depthshade=False, label="start")
        ax.scatter(*p[-1], s=40, color="red", marker="s", depthshade=False, label="end")
        lo, hi = p.min(axis=0), p.max(axis=0)
        mid, span = (lo + hi) / 2, max(float((hi - lo).max()), 0.5) / 2
        ax.set_xlim(mid[0] - span, mid[0] + span)
        ax.set_ylim(mid[1] - span, mid[1] + span)
        ax.set_zlim(mid[2] - span, mid[2] + span)
        ax.set_box_aspect((1, 1, 1))
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(3))
        ax.tick_params(labelsize=6, pad=0)
        ax.set_xlabel("x", fontsize=7, labelpad=-8)
        ax.set_ylabel("y", fontsize=7, labelpad=-8)
        ax.set_zlabel("z", fontsize=7, labelpad=-8)
        cls = traj.tags[0] if traj.tags else ""
        color = "darkred" if traj.split == "held_out" else "black"
        ax.set_title(f"{traj.name}\n{cls}, {traj.split}, n={traj.n_points}", fontsize=9, color=color)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("QuadTrack trajectories (start: green dot, end: red square; held-out titles in red)", fontsize=14)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_complexity(dataset: Mapping[str, Trajectory], path: str | os.PathLike, dpi: int = 100) -> Path:
    """Bar charts over the 14 common trajectories: reference levels 1..10 (the report's Fig. 10),
    then the raw score of every method, one panel each."""
    plt = _pyplot()
    common = [n for n in COMMON_NAMES if n in dataset]
    raw = {m: np.array([complexity(dataset[n].points, m) for n in common]) for m in COMPLEXITY_METHODS}
    panels = [("reference level (1..10)", complexity_levels(raw["reference"]))]
    panels += [(f"{m} (raw score)", raw[m]) for m in COMPLEXITY_METHODS]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 5.5), sharey=True)
    ypos = np.arange(len(common))
    for ax, (title, values) in zip(axes, panels):
        finite = np.where(np.isfinite(values), values, 0.0)
        ax.barh(ypos, finite, color="tab:blue" if "level" not in title else "tab:orange")
        for y, v in zip(ypos, values):
            ax.text(finite[y], y, f" {v:.3g}" if "level" not in title else f" {int(v)}", va="center", fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.axvline(0, color="k", lw=0.5)
        ax.margins(x=0.18)
        if "level" in title:
            ax.set_xlim(0, 11)
            ax.set_xticks(range(0, 11, 2))
    axes[0].set_yticks(ypos)
    axes[0].set_yticklabels(common, fontsize=9)
    axes[0].invert_yaxis()
    fig.suptitle("Complexity of the 14 common trajectories, by method", fontsize=12)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


# =========================================================================== command line


def _default_out() -> Path | None:
    return _SOURCE_FOLDER if (_SOURCE_FOLDER.parent / "pyproject.toml").is_file() else None


def main(argv: Sequence[str] | None = None) -> int:
    """``quadtrack-dataset regenerate [--out DIR]`` | ``quadtrack-dataset plots --out DIR [--names ...]``."""
    parser = argparse.ArgumentParser(prog="quadtrack-dataset", description="The QuadTrack trajectory dataset.")
    sub = parser.add_subparsers(dest="command", required=True)
    regen = sub.add_parser("regenerate", help="rewrite the CSVs and index.json from generate()")
    regen.add_argument("--out", type=Path, default=None,
                       help="folder to write (default: the source checkout's trajectories/ folder)")
    plots = sub.add_parser("plots", help="write gallery.png and complexity_common.png")
    plots.add_argument("--out", type=Path, required=True, help="folder for the PNGs")
    plots.add_argument("--dpi", type=int, default=80, help="resolution of the PNGs (default 80)")
    plots.add_argument("--names", nargs="+", metavar="NAME", default=None,
                       help="draw only these trajectories in the gallery (default: all)")
    args = parser.parse_args(argv)

    if args.command == "regenerate":
        out = args.out if args.out is not None else _default_out()
        if out is None:
            parser.error("no source checkout found: pass --out DIR")
        folder = write_dataset(out)
        print(f"wrote {len(names_in(folder))} trajectories and {_INDEX_FILE} to {folder}")
        return 0
    if args.dpi <= 0:
        parser.error("--dpi must be positive")
    dataset = generate()
    shown = dataset
    if args.names is not None:
        unknown = [n for n in args.names if n not in dataset]
        if unknown:
            parser.error(f"unknown trajectory name(s): {', '.join(unknown)}")
        shown = {n: dataset[n] for n in args.names}
    args.out.mkdir(parents=True, exist_ok=True)
    gallery = plot_gallery(shown, args.out / "gallery.png", dpi=args.dpi)
    chart = plot_complexity(dataset, args.out / "complexity_common.png", dpi=max(args.dpi, 60))
    print(f"wrote {gallery} and {chart}")
    return 0


def names_in(folder: str | os.PathLike) -> list[str]:
    """The names listed by ``index.json`` in ``folder``."""
    return [e["name"] for e in json.loads((Path(folder) / _INDEX_FILE).read_text(encoding="utf-8"))]


if __name__ == "__main__":
    sys.exit(main())
