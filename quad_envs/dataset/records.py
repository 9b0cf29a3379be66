"""Trajectory records, the dataset index, and loading CSV files."""

from __future__ import annotations
import difflib
import functools
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence
import numpy as np
from quad_envs.dataset import shapes as _shapes
from quad_envs.dataset.procedural import MIXED_FRACTION, PROCEDURAL
from quad_envs._resources import data_root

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

#: Caps on a trajectory CSV: a file larger than MAX_CSV_BYTES is refused before it is read, one
#: with more than MAX_WAYPOINTS waypoints before it is parsed (the dataset's longest has 241;
#: 100,000 points 0.1 m apart are 10 km, far beyond a 16 s episode). A 100 MB file took 3 min and 4 GB.
MAX_CSV_BYTES = 10_000_000
MAX_WAYPOINTS = 100_000

_HEADER = ("x", "y", "z")
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
INDEX_FILE = "index.json"
SOURCE_FOLDER = Path(__file__).resolve().parents[2] / "trajectories"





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





def _data_dir():
    """The dataset folder: the installed package ``quad_envs.trajectory_data``, else the checkout's
    ``trajectories/`` folder next to ``quad_envs/``. Returns a Traversable (a Path in a checkout)."""
    return data_root("quad_envs.trajectory_data", "trajectories", INDEX_FILE)


@functools.lru_cache(maxsize=None)
def _index() -> tuple[dict, ...]:
    folder = _data_dir()
    index_file = folder.joinpath(INDEX_FILE)
    try:
        text = index_file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(
            f"trajectory index not found: {index_file}; run `python -m quad_envs.dataset regenerate`"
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
    return ValueError(f"unknown trajectory {name!r} (not a dataset name nor a tag; a file path must end in .csv "
                      f"or hold a separator, as ./{name}){hint}")





def load(name_or_path: str | os.PathLike) -> Trajectory:
    """A dataset trajectory by name, or a user's CSV by path (``str`` or ``pathlib.Path``).

    A ``Path``, or a string that is not a dataset name and looks like a path (ends in ``.csv``
    or contains a path separator, see :func:`looks_like_path`), is read with :func:`read_csv`; its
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
    if looks_like_path(name):
        return read_csv(name)
    raise _unknown_name(name)


def looks_like_path(text: str) -> bool:
    """A selection string names a file only if it looks like a path: it ends in ``.csv`` or
    holds a path separator (``./held_out``). Dataset names and tags never do, so a file or folder
    named ``common`` or ``held_out`` in the working directory never replaces them."""
    return text.lower().endswith(".csv") or any(sep and sep in text for sep in ("/", os.sep, os.altsep))


def dataset_files() -> dict[str, Path]:
    """The dataset's files by name (``index.json`` and each ``<name>.csv``), as real paths."""
    folder = _data_dir()
    files = {INDEX_FILE: folder.joinpath(INDEX_FILE)}
    files.update({f"{n}.csv": folder.joinpath(f"{n}.csv") for n in names()})
    return {k: Path(str(v)) for k, v in files.items()}


@functools.lru_cache(maxsize=None)
def _load_named(name: str) -> Trajectory:
    file = _data_dir().joinpath(f"{name}.csv")
    points = parse_csv(file.read_text(encoding="utf-8"), source=str(file))
    return Trajectory(name, points, tags(name))


def clear_caches() -> None:
    """Forget the index and the trajectories read so far (after the dataset folder is rewritten)."""
    _index.cache_clear()
    _load_named.cache_clear()


def read_csv(path: str | os.PathLike) -> Trajectory:
    """Read and validate a user's CSV (see :func:`parse_csv`); tags ``("user",)``, name = file stem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"trajectory file not found: {path}")
    size = path.stat().st_size
    if size > MAX_CSV_BYTES:
        raise ValueError(f"{path}: {size:,} bytes is more than a trajectory CSV may hold ({MAX_CSV_BYTES:,} bytes, "
                         f"at most {MAX_WAYPOINTS:,} waypoints)")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ValueError(f"{path}: line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start}); save the file as UTF-8") from None
    return Trajectory(path.stem, parse_csv(text, source=str(path)), (_USER_TAG,))


def parse_csv(text: str, source: str = "<string>") -> np.ndarray:
    """Parse and validate the text of a trajectory CSV into an (n, 3) float64 array.

    Format: a header line ``x,y,z`` (whitespace around the fields is ignored), then one waypoint
    per line, three comma-separated finite numbers in metres. Blank lines are skipped. Refused,
    with a ``ValueError`` of the form ``"<source>: line <k>: <problem>"`` (k counts lines of the
    file from 1): an empty file, a missing or wrong header, a row without exactly 3 columns, a
    non-numeric or non-finite value, a coordinate outside :data:`COORDINATE_BOUNDS`, a point equal
    to the one before it, fewer than 2 distinct points, and more than :data:`MAX_WAYPOINTS`.
    """
    lines = text.splitlines()
    numbered = [(k, line) for k, line in enumerate(lines, start=1) if line.strip()]

    def fail(lineno: int, problem: str) -> ValueError:
        return ValueError(f"{source}: line {lineno}: {problem}")

    if not numbered:
        raise fail(1, "empty file: expected a header line 'x,y,z' and at least 2 waypoints")
    if len(numbered) - 1 > MAX_WAYPOINTS:
        raise fail(numbered[MAX_WAYPOINTS + 1][0], f"too many waypoints: more than {MAX_WAYPOINTS:,} (MAX_WAYPOINTS)")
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
            text_value = cell.strip()
            try:
                value = float(text_value)
            except ValueError:
                raise fail(lineno, f"non-numeric value {text_value!r} in column {axis}") from None
            if not math.isfinite(value):
                raise fail(lineno, f"non-finite value {text_value!r} in column {axis}")
            if not _DECIMAL.fullmatch(text_value):  # float() also takes "1_0" (= 10) and " ١ "
                raise fail(lineno, f"{text_value!r} in column {axis} is not a plain decimal number "
                                   "(digits, one '.', optional exponent)")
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


def path_spec(path: str | os.PathLike) -> str:
    """A selection string that names ``path`` as a file: the path itself when it looks like one,
    else with ``./`` before it (a file ``mine`` without extension, given as a file)."""
    text = os.fspath(path)
    return text if looks_like_path(text) else os.path.join(os.curdir, text)


def mix_parts(spec: str) -> list[str]:
    """The parts of a ``+`` mix (``"train+procedural"`` -> ``["train", "procedural"]``); any other
    string as a list of itself. An empty part (``"train+"``, ``"+"``) is refused. A string that
    looks like a path to an existing file (``my+path.csv``) is that file, not a mix."""
    if "+" not in spec or (looks_like_path(spec) and os.path.isfile(spec)):
        return [spec]
    items = [s.strip() for s in spec.split("+")]
    if not all(items):
        raise ValueError(f"empty entry in the trajectory mix {spec!r}: write entries joined by '+', "
                         "such as 'train+procedural'")
    return items


def resolve_trajectories(spec: str | Sequence[str] | None) -> list[str]:
    """Entries to draw from: a dataset name, a CSV path (:func:`looks_like_path`: ends in
    ``.csv`` or holds a separator; names and tags win over files of the same name), a tag ("all",
    "common", "train", "held_out", a family), ``"procedural"`` (a new random path at every
    reset, see :mod:`quad_envs.dataset.procedural`), a mix joined by ``+`` such as
    ``"train+procedural"`` (no empty part), or a list of those. ``"procedural"`` stays in the
    list once as a token; :func:`split_pool` separates it."""
    if spec is None or (isinstance(spec, str) and spec == "all"):
        return names()
    if isinstance(spec, str) and spec == PROCEDURAL:
        return [PROCEDURAL]
    if isinstance(spec, str) and mix_parts(spec) != [spec]:
        return resolve_trajectories(mix_parts(spec))
    if isinstance(spec, str):
        if spec in names() or looks_like_path(spec):
            return [spec]
        try:
            return names(spec)
        except ValueError:
            raise _unknown_name(spec) from None
    out = [s for item in spec for s in resolve_trajectories(item)]
    if not out:
        raise ValueError("no trajectories selected")
    if PROCEDURAL in out:  # one token, wherever it came from
        out = [s for s in out if s != PROCEDURAL] + [PROCEDURAL]
    return out


def split_pool(entries: Sequence[str]) -> tuple[list[str], float]:
    """(dataset entries, probability that a reset draws a procedural path) of a resolved pool."""
    fixed = [e for e in entries if e != PROCEDURAL]
    if len(fixed) == len(entries):
        return fixed, 0.0
    return fixed, (MIXED_FRACTION if fixed else 1.0)
