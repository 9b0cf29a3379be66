"""The deterministic geometry of the QuadTrack trajectory dataset (private helper).

``base_shapes()`` reproduces the 20 waypoint lists of the reference report (see
``docs/dataset.md``: point counts, parameter ranges and piece order are exactly the reference
ones), with one change: ``cross`` is raised by ``CROSS_LIFT_M`` so that it stays above the env's
0.8 m floor (the reference's descends to z = 0.5 m, which no episode can fly). ``variants()`` derives further trajectories from them (scaled, mirrored, rotated about z,
tilted, re-sampled denser, composed of two shapes). Coordinates are rounded to 3 decimals only at
the very end, by :func:`finish`, so every transform acts on the exact curve.

Everything here is pure numpy and has no side effects; ``quad_envs.dataset`` turns the
result into tagged :class:`~quad_envs.dataset.Trajectory` objects and files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PI = np.pi
R_PIECE = 0.5  # the radius ``r`` of the reference's piecewise shapes

#: The 14 trajectories of the report's Table II, in the table's order.
COMMON_NAMES: tuple[str, ...] = (
    "line_x", "line_xy", "line_xyz", "circle", "ellipse", "playground", "ouroboros",
    "ouroboros_z", "ouroboros_plus", "ouroboros_plus_z", "sin", "spiral_v", "tornado", "swirl",
)

#: Family tag of trajectories made by joining two base shapes.
COMPOSITE_FAMILY = "composite"

#: Rules every variant obeys (base shapes are kept exactly as the reference has them).
VARIANT_MIN_Z = 1.0
VARIANT_MAX_STEP = 0.5


def _xyz(x, y, z) -> np.ndarray:
    x, y, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(z, float))
    return np.stack([x, y, z], axis=1)


def finish(points: np.ndarray) -> np.ndarray:
    """Round to 3 decimals (millimetres); ``+ 0.0`` turns -0.0 into 0.0 so files never say -0.000."""
    return np.round(np.asarray(points, dtype=np.float64), 3) + 0.0


# --------------------------------------------------------------------------- base shapes


def _line_x() -> np.ndarray:
    t = np.linspace(0, 2, 10)
    return _xyz(0.0, t, 1.0)  # the reference data runs along y


def _line_xy() -> np.ndarray:
    t = np.linspace(0, 2, 50)
    return _xyz(t, t, 1.0)


def _line_xyz() -> np.ndarray:
    t = np.linspace(0, 2, 50)
    return _xyz(t, t, t + 1)


def _circle(n: int = 30, radius: float = 1.0) -> np.ndarray:
    t = np.linspace(0, 2 * PI, n)
    return _xyz(radius * (1 - np.cos(t)), radius * np.sin(t), 1.0)


def _ellipse() -> np.ndarray:
    t = np.linspace(-PI / 2, 3 * PI / 2, 50)
    return _xyz(np.cos(t), 0.5 * np.sin(t) + 0.5, 1.0)


def _ouroboros(n: int, ax: float, ay: float, dz: float) -> np.ndarray:
    t = np.linspace(0, 2 * PI, n)
    return _xyz(ax * np.sin(t), ay * np.cos(t) * np.sin(t), 1 + dz * np.sin(t) ** 2)


def _sin() -> np.ndarray:
    t = np.linspace(0, 3 * PI / 4, 100)
    return _xyz(t, np.sin(8 * t), 1.0)


def _spiral_v(radius: float = 1.0) -> np.ndarray:
    t = np.linspace(0, 6 * PI, 150)
    return _xyz(radius * (np.cos(t) - 1), radius * np.sin(t), 1 + 0.5 * t / (2 * PI))


def _spiral_h() -> np.ndarray:
    t = np.linspace(0, 6 * PI, 100)
    return _xyz(0.5 * t / (2 * PI), np.sin(t), 2 - np.cos(t))


def _swirl(n: int = 100, z_per_r: float = 0.0) -> np.ndarray:
    th = np.linspace(-4 * PI, 4 * PI, n)
    r = np.linspace(0, 2, n)
    return _xyz(r * np.cos(th), r * np.sin(th), 1 + z_per_r * r)


def _wheel() -> np.ndarray:
    t = np.linspace(0, 2 * PI, 50)
    return _xyz(np.sin(t), 0.0, 2 - np.cos(t))


def _line_fold() -> np.ndarray:
    t = np.linspace(0, 2, 10)
    y = np.where(np.arange(10) % 2 == 0, 0.5, -0.5)
    return _xyz(t, y, 1.0)


def _playground() -> np.ndarray:
    r = R_PIECE
    a = np.linspace(0, 0.9, 5)
    b = np.linspace(-PI / 2, PI / 2, 20)
    c = np.linspace(0.99, 0.01, 5)
    d = np.linspace(PI / 2, 3 * PI / 2, 20)
    return np.concatenate([
        _xyz(a, 0.0, 1.0),
        _xyz(r * np.cos(b) + 1, r * np.sin(b) + r, 1.0),
        _xyz(c, 1.0, 1.0),
        _xyz(r * np.cos(d), r * np.sin(d) + r, 1.0),
    ])


def _retreat() -> np.ndarray:
    r = R_PIECE
    a = np.linspace(0, 0.4, 5)
    b = np.linspace(-PI / 2, PI / 2, 20)
    c = np.linspace(0.4, -0.5, 10)
    return np.concatenate([
        _xyz(a, 0.0, 1.0),
        _xyz(r * np.cos(b) + 0.5, 0.0, r * np.sin(b) + 1.5),
        _xyz(c, 0.0, 2.0),
    ])


def _roll() -> np.ndarray:
    r = R_PIECE
    a = np.linspace(0, 0.4, 4)
    b = np.linspace(-PI / 2, 0.99 * PI / 2, 20)
    c = np.linspace(PI / 2, 3 * PI / 2, 20)
    d = np.linspace(0.6, 1.5, 9)
    return np.concatenate([
        _xyz(a, 0.0, 1.0),
        _xyz(r * np.cos(b) + 0.5, 0.0, r * np.sin(b) + 1.5),
        _xyz(r * np.cos(c) + 0.5, 0.0, r * np.sin(c) + 1.5),
        _xyz(d, 0.0, 1.0),
    ])


def _cross() -> np.ndarray:
    r = R_PIECE
    a = np.linspace(0, 0.75, 3)
    b = np.linspace(-PI / 2, 0.99 * PI / 2, 20)
    c = np.linspace(PI / 2, PI, 10)
    d = np.linspace(1.4, 0.5, 4)
    return np.concatenate([
        _xyz(a, 0.0, 1.0),
        _xyz(r * np.cos(b) + 1, 0.0, r * np.sin(b) + 1.5),
        _xyz(r * np.cos(c) + 1, 0.0, r * np.sin(c) + 1.5),
        _xyz(0.5, 0.0, d),
    ])


#: How far ``cross`` is raised above the reference's (whose last point lies at z = 0.5 m).
CROSS_LIFT_M = 0.5


def base_shapes() -> dict[str, np.ndarray]:
    """The reference's 20 base shapes, unrounded, in the order of the reference table
    (``cross`` raised by :data:`CROSS_LIFT_M`)."""
    return {
        "line_x": _line_x(),
        "line_xy": _line_xy(),
        "line_xyz": _line_xyz(),
        "circle": _circle(),
        "ellipse": _ellipse(),
        "ouroboros": _ouroboros(35, 2.0, 1.5, 0.0),
        "ouroboros_z": _ouroboros(50, 2.0, 1.5, 0.7),
        "ouroboros_plus": _ouroboros(100, 1.0, 2.5, 0.0),
        "ouroboros_plus_z": _ouroboros(80, 1.0, 2.5, 0.7),
        "sin": _sin(),
        "spiral_v": _spiral_v(),
        "spiral_h": _spiral_h(),
        "swirl": _swirl(),
        "tornado": _swirl(z_per_r=1.0),
        "wheel": _wheel(),
        "line_fold": _line_fold(),
        "playground": _playground(),
        "retreat": _retreat(),
        "roll": _roll(),
        "cross": _cross() + np.array([0.0, 0.0, CROSS_LIFT_M]),
    }


# --------------------------------------------------------------------------- variants


def to_start(points: np.ndarray, start=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Translate so that the first point is ``start``."""
    return points - points[0] + np.asarray(start, float)


def rotate_z(points: np.ndarray, degrees: float) -> np.ndarray:
    """Rotate about the vertical axis through the first point."""
    a = np.deg2rad(degrees)
    rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return (points - points[0]) @ rot.T + points[0]


def tilt_y(points: np.ndarray, degrees: float) -> np.ndarray:
    """Rotate about the y axis through the first point (positive lifts +x upwards)."""
    a = np.deg2rad(degrees)
    rot = np.array([[np.cos(a), 0.0, -np.sin(a)], [0.0, 1.0, 0.0], [np.sin(a), 0.0, np.cos(a)]])
    return (points - points[0]) @ rot.T + points[0]


def mirror(points: np.ndarray, axis: int) -> np.ndarray:
    """Mirror one horizontal axis (0 = x, 1 = y) through the first point."""
    out = points.copy()
    out[:, axis] = 2 * points[0, axis] - points[:, axis]
    return out


def scale(points: np.ndarray, factor: float, axes=(0, 1, 2)) -> np.ndarray:
    """Scale about the first point along ``axes``."""
    out = points.copy()
    for a in axes:
        out[:, a] = points[0, a] + factor * (points[:, a] - points[0, a])
    return out


def subdivide(points: np.ndarray, k: int) -> np.ndarray:
    """Insert ``k - 1`` evenly spaced points inside every segment (same path, denser)."""
    u = np.arange(k) / k
    seg = points[:-1, None, :] + u[None, :, None] * (points[1:] - points[:-1])[:, None, :]
    return np.concatenate([seg.reshape(-1, 3), points[-1:]])


def compose(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``first``, then ``second`` translated to continue from the last point of ``first``."""
    tail = second - second[0] + first[-1]
    return np.concatenate([first, tail[1:]])


@dataclass(frozen=True)
class VariantSpec:
    name: str
    family: str
    held_out: bool
    points: np.ndarray  # unrounded


def variants(base: dict[str, np.ndarray]) -> list[VariantSpec]:
    """The derived trajectories, in dataset order. See docs/dataset.md for the rationale."""
    t = np.linspace(0, 3 * PI / 4, 100)
    steep = np.linspace(0, 2, 41)  # steps of 0.05 / 0.025 m: exact in 3 decimals, so truly straight
    specs = [
        # lines
        VariantSpec("line_xyz_steep", "line_xyz", False, _xyz(0.5 * steep, 0.5 * steep, 1 + steep)),
        # circles: scale, density and inclination
        VariantSpec("circle_small", "circle", False, _circle(30, 0.5)),
        VariantSpec("circle_large", "circle", False, _circle(60, 2.0)),
        VariantSpec("circle_dense", "circle", False, _circle(300, 1.0)),
        VariantSpec("circle_tilted", "circle", True, tilt_y(_circle(40, 1.0), 45.0)),
        # planar figures rotated / mirrored
        VariantSpec("ellipse_rot45", "ellipse", False, rotate_z(base["ellipse"], 45.0)),
        VariantSpec("playground_mirror", "playground", False, mirror(base["playground"], 1)),
        VariantSpec("ouroboros_rot90", "ouroboros", False, rotate_z(base["ouroboros"], 90.0)),
        VariantSpec("ouroboros_plus_z_large", "ouroboros_plus_z", True, scale(base["ouroboros_plus_z"], 1.5)),
        # zig-zags
        VariantSpec("sin_mirror", "sin", False, mirror(base["sin"], 1)),
        VariantSpec("sin_vertical", "sin", True, _xyz(t, 0.0, 2 - np.cos(8 * t))),
        # spirals
        VariantSpec("spiral_v_reverse", "spiral_v", False, mirror(base["spiral_v"], 1)),
        VariantSpec("spiral_v_tight", "spiral_v", True, _spiral_v(radius=0.5)),
        VariantSpec("spiral_h_rot90", "spiral_h", False, rotate_z(base["spiral_h"], 90.0)),
        VariantSpec("swirl_small", "swirl", False, scale(base["swirl"], 0.5, axes=(0, 1))),
        VariantSpec("tornado_steep", "tornado", False, _swirl(n=150, z_per_r=2.0)),
        # uncommon families
        VariantSpec("wheel_rot90", "wheel", True, rotate_z(base["wheel"], 90.0)),
        VariantSpec("line_fold_dense", "line_fold", False, to_start(subdivide(base["line_fold"], 4))),
        VariantSpec("roll_mirror", "roll", True, mirror(base["roll"], 0)),
        # compositions of two shapes
        VariantSpec("circle_then_sin", COMPOSITE_FAMILY, True, compose(base["circle"], base["sin"])),
        VariantSpec("ellipse_then_spiral_v", COMPOSITE_FAMILY, True, compose(base["ellipse"], base["spiral_v"])),
    ]
    return specs


#: Base shapes kept out of training (whole families: their variants are held out too).
HELD_OUT_BASE: frozenset[str] = frozenset({"wheel", "roll", "cross"})


def check_variant(name: str, points: np.ndarray) -> None:
    """Raise if a (rounded) variant breaks the dataset's rules for derived trajectories."""
    if np.any(points[:, 2] < VARIANT_MIN_Z):
        raise AssertionError(f"variant {name} goes below z = {VARIANT_MIN_Z}")
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if steps.max() > VARIANT_MAX_STEP:
        raise AssertionError(f"variant {name} has a step of {steps.max():.3f} m > {VARIANT_MAX_STEP}")
    if steps.min() == 0.0:
        raise AssertionError(f"variant {name} repeats a point")
