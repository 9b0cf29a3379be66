"""Procedural trajectories: a new random smooth 3D path at every reset.

One pure generator, written once against an array namespace ``xp``: the CPU env calls it
with numpy and uniforms from its seeded ``np_random``; the MJX env calls it with
``jax.numpy`` and ``jax.random.uniform`` inside the jitted reset. All randomness enters
through one vector of ``N_UNIFORMS`` uniforms in [0, 1), so both runtimes give the same path
for the same uniforms, and the output has a fixed padded shape (``max_points(config)``, 3).

Families (``ProceduralConfig.families``, drawn with equal probability):

- ``spline``: a Catmull-Rom cubic spline through the vertices of a random walk (turns up to
  ``max_turn_deg`` per vertex, climb up to ``max_climb_deg``);
- ``lissajous``: a sum of sines about a random horizontal line (along it one sine that
  never turns the path back, across it two, in z one);
- ``helix``: a rising helix of random radius and pitch;
- ``lines``: the random walk itself, straight segments joined by turns.

Every path starts at (0, 0, z0) like the dataset (the drone starts at point 0), keeps
z in [z_min, z_max] (above the 0.8 m floor), is resampled at one random arc-length spacing in
[spacing_min, spacing_max] (the dataset's 0.05-0.25 m) and cut to a random length in
[length_min, length_max] (12 m fits the 16 s limit at 0.75 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PROCEDURAL = "procedural"
"""The trajectory-spec token: ``trajectories="procedural"`` or ``"train+procedural"``."""

MIXED_FRACTION = 0.5
"""Share of resets that draw a procedural path when the spec mixes it with dataset entries."""

FAMILIES = ("spline", "lissajous", "helix", "lines")
N_UNIFORMS = 96
"""Uniforms one draw consumes (fixed, so the jitted reset has one shape)."""

_N_WALK = 16  # random-walk vertices (spline and lines)
_N_DENSE = 480  # dense samples before arc-length resampling (a multiple of _N_WALK - 1)


@dataclass(frozen=True)
class ProceduralConfig:
    """Bounds of the generated paths (metres, degrees)."""

    z_min: float = 1.0
    """Lowest point (the floor is at 0.8 m)."""
    z_max: float = 2.5
    """Highest point."""
    spacing_min: float = 0.05
    spacing_max: float = 0.25
    """Arc length between consecutive waypoints, drawn once per path."""
    length_min: float = 3.0
    length_max: float = 12.0
    """Path length, drawn once per path."""
    box_half: float = 1.5
    """Random walks steer back towards the start once this far from it horizontally."""
    segment_min: float = 0.8
    segment_max: float = 1.6
    """Random-walk step (spline control points, line segments)."""
    max_turn_deg: float = 90.0
    """Largest heading change at a random-walk vertex."""
    max_climb_deg: float = 25.0
    """Largest climb or descent angle of a random-walk step."""
    helix_radius: tuple[float, float] = (0.4, 1.0)
    helix_pitch: tuple[float, float] = (0.05, 0.25)
    """Rise per turn (m)."""
    lissajous_amplitude: tuple[float, float] = (0.4, 1.2)
    lissajous_frequency: tuple[float, float] = (0.3, 1.0)
    """Angular frequency in rad per metre along the line (bounds the curvature)."""

    def __post_init__(self):
        pairs = {"z": (self.z_min, self.z_max), "spacing": (self.spacing_min, self.spacing_max),
                 "length": (self.length_min, self.length_max), "box_half": (self.box_half, self.box_half), "segment": (self.segment_min, self.segment_max),
                 "helix_radius": self.helix_radius, "helix_pitch": self.helix_pitch,
                 "lissajous_amplitude": self.lissajous_amplitude, "lissajous_frequency": self.lissajous_frequency}
        for name, (lo, hi) in pairs.items():
            if not (0 < lo <= hi and math.isfinite(hi)):
                raise ValueError(f"procedural {name} range must satisfy 0 < lo <= hi, got ({lo}, {hi})")
        if self.z_min <= 0.8:
            raise ValueError(f"procedural z_min must lie above the 0.8 m floor, got {self.z_min}")


def max_points(config: ProceduralConfig = ProceduralConfig()) -> int:
    """Padded number of waypoints of one draw."""
    return int(math.floor(config.length_max / config.spacing_min + 1e-9)) + 1


def _between(u, lo, hi):
    return lo + (hi - lo) * u


def _random_walk(u, cfg, xp):
    """(_N_WALK, 3) vertices from (0, 0, 0): bounded turns and climbs; outside ``box_half``
    of the start the turns steer back towards it (z is folded into its band later)."""
    n = _N_WALK - 1
    seg = _between(u[0:n], cfg.segment_min, cfg.segment_max)
    max_turn = math.radians(cfg.max_turn_deg)
    turn = _between(u[n:2 * n], -1.0, 1.0) * max_turn
    climb = _between(u[2 * n:3 * n], -1.0, 1.0) * math.radians(cfg.max_climb_deg)
    heading = u[3 * n] * 2 * math.pi
    xy = xp.zeros(2)
    vertices = [xp.zeros(3)]
    for k in range(n):
        home = xp.arctan2(-xy[1], -xy[0]) - heading
        home = xp.clip(xp.arctan2(xp.sin(home), xp.cos(home)), -max_turn, max_turn)
        w = xp.clip(xp.sqrt(xy @ xy) / cfg.box_half - 0.5, 0.0, 1.0)
        heading = heading + w * home + (1.0 - w) * turn[k]
        h = seg[k] * xp.cos(climb[k])
        xy = xy + h * xp.stack([xp.cos(heading), xp.sin(heading)])
        vertices.append(xp.concatenate([xy, (vertices[-1][2] + seg[k] * xp.sin(climb[k]))[None]]))
    return xp.stack(vertices)


def _polyline(v, xp):
    m = _N_DENSE // (v.shape[0] - 1)
    t = xp.arange(m) / m
    seg = v[:-1, None, :] + t[None, :, None] * (v[1:] - v[:-1])[:, None, :]
    return xp.concatenate([seg.reshape(-1, 3), v[-1:]], axis=0)


def _catmull_rom(v, xp):
    ghost = xp.concatenate([2 * v[:1] - v[1:2], v, 2 * v[-1:] - v[-2:-1]], axis=0)
    p0, p1, p2, p3 = ghost[:-3], ghost[1:-2], ghost[2:-1], ghost[3:]
    m = _N_DENSE // (v.shape[0] - 1)
    t = (xp.arange(m) / m)[None, :, None]
    p0, p1, p2, p3 = (p[:, None, :] for p in (p0, p1, p2, p3))
    seg = 0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t ** 2
                 + (3 * p1 - p0 - 3 * p2 + p3) * t ** 3)
    return xp.concatenate([seg.reshape(-1, 3), v[-1:]], axis=0)


def _lissajous(u, cfg, xp):
    """Sum of sines about a line: along it x = s + a0 sin(f0 s), a0 f0 <= 1/2 so the path
    never stops or turns back; across it two sines; z one sine."""
    s = xp.linspace(0.0, 1.0, _N_DENSE + 1) * (1.5 * cfg.length_max)
    freq = _between(u[0:4], *cfg.lissajous_frequency)
    amp = _between(u[4:8], *cfg.lissajous_amplitude) * xp.asarray([1.0, 1.0, 0.4, 0.3])
    amp = xp.concatenate([xp.minimum(amp[:1], 0.5 / freq[:1]), amp[1:]])
    waves = amp * xp.sin(s[:, None] * freq + u[8:12] * 2 * math.pi)
    along, across = s + waves[:, 0], waves[:, 1] + waves[:, 2]
    heading = u[12] * 2 * math.pi
    c, sn = xp.cos(heading), xp.sin(heading)
    return xp.stack([along * c - across * sn, along * sn + across * c, waves[:, 3]], axis=-1)


def _helix(u, cfg, xp):
    radius = _between(u[0], *cfg.helix_radius)
    pitch = _between(u[1], *cfg.helix_pitch)
    turns = cfg.length_max / (2 * math.pi * cfg.helix_radius[0]) + 1.0
    theta = xp.linspace(0.0, 1.0, _N_DENSE + 1) * (2 * math.pi * turns)
    sign = xp.where(u[2] < 0.5, 1.0, -1.0)
    return xp.stack([radius * (xp.cos(theta) - 1.0), sign * radius * xp.sin(theta),
                     pitch * theta / (2 * math.pi)], axis=-1)


def _resample(dense, spacing, length, n_max, xp):
    """Waypoints every ``spacing`` of arc length up to ``length``, padded with the last one."""
    seg = xp.sqrt(((dense[1:] - dense[:-1]) ** 2).sum(-1))
    cum = xp.concatenate([xp.zeros(1), xp.cumsum(seg)])
    length = xp.minimum(length, cum[-1])
    n = xp.floor(length / spacing + 1e-9).astype(xp.int32) + 1
    s = xp.minimum(xp.arange(n_max) * spacing, (n - 1) * spacing)
    i = xp.clip(xp.searchsorted(cum, s, side="right") - 1, 0, dense.shape[0] - 2)
    frac = ((s - cum[i]) / xp.maximum(seg[i], 1e-12))[:, None]
    return dense[i] + frac * (dense[i + 1] - dense[i]), n


def procedural_path(u, config: ProceduralConfig = ProceduralConfig(), *, xp):
    """One random path from ``N_UNIFORMS`` uniforms in [0, 1).

    Returns (points (max_points(config), 3) padded with the last point, number of valid
    points, family index into :data:`FAMILIES`).
    """
    cfg = config
    family = xp.minimum(xp.floor(u[0] * len(FAMILIES)).astype(xp.int32), len(FAMILIES) - 1)
    spacing = _between(u[1], cfg.spacing_min, cfg.spacing_max)
    length = _between(u[2], cfg.length_min, cfg.length_max)
    z0 = _between(u[3], cfg.z_min, 0.5 * (cfg.z_min + cfg.z_max))
    walk = _random_walk(u[8:56], cfg, xp)
    candidates = xp.stack([_catmull_rom(walk, xp), _lissajous(u[56:72], cfg, xp), _helix(u[72:75], cfg, xp),
                           _polyline(walk, xp)])
    dense = candidates[family]
    dense = dense - dense[:1] + xp.asarray([0.0, 0.0, 1.0]) * z0
    # Keep within the height band: fold the climb back at the ceiling and the floor band.
    band = cfg.z_max - cfg.z_min
    z = xp.abs(((dense[:, 2] - cfg.z_min) % (2 * band)) - band)
    dense = xp.concatenate([dense[:, :2], (cfg.z_max - z)[:, None]], axis=-1)
    points, n = _resample(dense, spacing, length, max_points(cfg), xp)
    return points, n, family


class _LibmNumpy:
    """numpy with ``sin``, ``cos`` and ``arctan2`` taken elementwise from the C library (``math``).
    numpy's own SIMD versions differ in the last bit between CPUs (with AVX-512 or without), and
    a path rounded to millimetres then differs too: the procedural test set's digests are pinned
    by the benchmark version, so the numpy draw must give the same path on every machine."""

    _sin, _cos, _atan2 = np.frompyfunc(math.sin, 1, 1), np.frompyfunc(math.cos, 1, 1), np.frompyfunc(math.atan2, 2, 1)

    def __getattr__(self, name):
        return getattr(np, name)

    def sin(self, x):
        return np.asarray(self._sin(x), dtype=np.float64)

    def cos(self, x):
        return np.asarray(self._cos(x), dtype=np.float64)

    def arctan2(self, y, x):
        return np.asarray(self._atan2(y, x), dtype=np.float64)


LIBM_NUMPY = _LibmNumpy()
"""The namespace of the numpy draw (:func:`draw`): numpy, its transcendental functions the C library's."""


def draw(rng: np.random.Generator, config: ProceduralConfig = ProceduralConfig()):
    """A numpy draw: (points (n, 3), family name); the same on every CPU (:data:`LIBM_NUMPY`)."""
    points, n, family = procedural_path(rng.uniform(size=N_UNIFORMS), config, xp=LIBM_NUMPY)
    return points[: int(n)], FAMILIES[int(family)]
