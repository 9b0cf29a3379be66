"""Complexity scores of a trajectory."""

from __future__ import annotations
import math
from typing import Iterable, Mapping
import numpy as np
from quad_envs.dataset.records import COMPLEXITY_METHODS, Trajectory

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


def curvature_profile(points) -> tuple[np.ndarray, np.ndarray]:
    """(arc length s (m), curvature kappa (1/m)) along a path, as the "curvature" complexity
    sees it: resampled every ``CURVATURE_SPACING_M`` and smoothed over ``CURVATURE_SMOOTHING_M``.
    ``speed**2 * kappa`` is the sideways acceleration that flying it at ``speed`` takes."""
    pts = _clean(points)
    lengths, alpha = _turning_angles_deg(pts)
    return _kappa(pts, lengths, alpha)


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
