"""Benchmark results: per-episode and per-trajectory records, Table II, summaries."""

from __future__ import annotations
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence
import numpy as np
from quad_envs import dataset

PROG = "quadtrack-bench"

TABLE_II: dict[str, tuple[float, float, float, float]] = {
    # The reference report's Table II: tracking error in cm, (mean, std, max, min), one policy
    # trained per trajectory (see docs/benchmark.md).
    "line_x": (1.74, 0.87, 3.62, 0.02),
    "line_xy": (1.74, 0.91, 3.71, 0.02),
    "line_xyz": (1.75, 0.92, 3.72, 0.03),
    "circle": (1.08, 0.69, 3.53, 0.03),
    "ellipse": (1.12, 0.89, 3.65, 0.05),
    "playground": (1.09, 0.75, 3.54, 0.04),
    "ouroboros": (1.34, 0.92, 3.82, 0.05),
    "ouroboros_z": (1.35, 0.91, 3.84, 0.05),
    "ouroboros_plus": (1.37, 0.95, 3.75, 0.06),
    "ouroboros_plus_z": (1.41, 0.82, 3.85, 0.06),
    "sin": (1.86, 0.98, 4.51, 0.23),
    "spiral_v": (1.65, 0.71, 3.94, 0.09),
    "tornado": (1.70, 0.98, 5.21, 0.03),
    "swirl": (1.52, 0.95, 3.82, 0.06),
}

ROW_FIELDS = (
    "name", "mean_cm", "std_cm", "max_cm", "min_cm", "rmse_cm", "completed", "completion_rate",
    "crash_rate", "truncation_rate", "time_s", "mean_speed", "peak_speed", "episodes", "steps",
    "length_m", "n_points", "complexity", "table_ii", "beats_table_ii", "nonfinite_actions",
    "episode_details", "null_reasons",
)
"""Keys of a JSON row, in order."""

TIMED_ERROR_KEYS = {
    "mean_cm": "schedule_error_mean_cm", "std_cm": "schedule_error_std_cm", "max_cm": "schedule_error_max_cm",
    "min_cm": "schedule_error_min_cm", "rmse_cm": "path_error_rmse_cm",
}
"""Timed mode's names of a row's error keys: there ``info["tracking_error"]`` is the schedule error
(distance to the scheduled point), and the polyline distance is the path error; a timed row also
has ``path_error_mean_cm`` and no Table II fields (Table II measured the waypoint task)."""

SPECIAL_POLICIES = ("baseline", "pretrained")


class UntrustedCheckpointError(ValueError):
    """A pickled checkpoint was given without ``trust_checkpoint``."""





@dataclass(frozen=True)
class EpisodeResult:
    """One episode: its seed, how it ended and the per-step traces (numpy arrays)."""

    seed: int
    steps: int
    completed: bool
    crashed: bool  # terminated: left the corridor, below the floor, or non-finite
    truncated: bool  # hit the step limit
    tracking_error_cm: np.ndarray  # (steps,) Table II's metric, after each step
    polyline_distance_cm: np.ndarray  # (steps,) distance to the whole reference polyline
    speed: np.ndarray  # (steps,) m/s
    positions: np.ndarray  # (steps + 1, 3) the start and the position after each step
    nonfinite_actions: int  # steps whose action had a NaN/inf entry (sanitised by the env)


@dataclass(frozen=True)
class TrajectoryResult:
    """Metrics of one trajectory aggregated over its episodes (see :func:`evaluate`)."""

    name: str
    spec: str  # what was passed to the env: a dataset name or a CSV path
    points: np.ndarray  # the reference waypoints
    tags: tuple[str, ...]
    ctrl_dt: float
    episodes: tuple[EpisodeResult, ...]
    complexity: Mapping[str, float] = field(default_factory=dict)
    env_options: Mapping[str, Any] = field(default_factory=dict)  # what evaluate() built the env with
    env_config: Mapping[str, Any] | None = None  # the env's resolved EnvConfig, as a dict
    vehicle: Any = None  # the VehicleParams of the env flown (its limits, for feasibility)

    @property
    def timed(self) -> bool:
        """Flown on the timed reference (``reference_mode="timed"``)."""
        return ((self.env_config or {}).get("task") or {}).get("reference_mode") == "timed"

    # ------------------------------------------------------------- aggregates
    def _all(self, attr: str) -> np.ndarray:
        return np.concatenate([getattr(e, attr) for e in self.episodes])

    @property
    def n_episodes(self) -> int:
        return len(self.episodes)

    @property
    def steps(self) -> int:
        return int(sum(e.steps for e in self.episodes))

    @property
    def mean_cm(self) -> float:
        return float(np.mean(self._all("tracking_error_cm")))

    @property
    def std_cm(self) -> float:
        return float(np.std(self._all("tracking_error_cm")))

    @property
    def max_cm(self) -> float:
        return float(np.max(self._all("tracking_error_cm")))

    @property
    def min_cm(self) -> float:
        return float(np.min(self._all("tracking_error_cm")))

    @property
    def rmse_cm(self) -> float:
        d = self._all("polyline_distance_cm")
        return float(np.sqrt(np.mean(d * d)))

    @property
    def path_error_mean_cm(self) -> float:
        """Mean distance to the reference polyline (cm): the path error of the timed mode."""
        return float(np.mean(self._all("polyline_distance_cm")))

    @property
    def completion_rate(self) -> float:
        return sum(e.completed for e in self.episodes) / self.n_episodes

    @property
    def completed(self) -> bool:
        return all(e.completed for e in self.episodes)

    @property
    def crash_rate(self) -> float:
        return sum(e.crashed for e in self.episodes) / self.n_episodes

    @property
    def truncation_rate(self) -> float:
        return sum(e.truncated for e in self.episodes) / self.n_episodes

    @property
    def time_s(self) -> float | None:
        """Mean flight time of the completed episodes (s); None if none completed."""
        done = [e.steps * self.ctrl_dt for e in self.episodes if e.completed]
        return float(np.mean(done)) if done else None

    @property
    def mean_speed(self) -> float:
        return float(np.mean(self._all("speed")))

    @property
    def peak_speed(self) -> float:
        return float(np.max(self._all("speed")))

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    @property
    def table_ii(self) -> tuple[float, float, float, float] | None:
        """The reference's numbers for this trajectory (dataset trajectories tagged common, flown
        on the waypoint task: Table II has no timed form)."""
        return TABLE_II.get(self.name) if "common" in self.tags and not self.timed else None

    @property
    def beats_table_ii(self) -> bool | None:
        """Mean error below Table II's mean, with every episode completed; None if no entry."""
        ref = self.table_ii
        if ref is None:
            return None
        return bool(self.completed and self.mean_cm < ref[0])

    def to_row(self) -> dict[str, Any]:
        """A JSON-safe dict (no NaN/inf: such values are null, with a reason in null_reasons)."""
        reasons: dict[str, str] = {}
        complexity = {}
        for method, value in self.complexity.items():
            complexity[method] = _finite_or_none(value, f"complexity.{method}", reasons, "is not finite")
        ref = self.table_ii
        row: dict[str, Any] = {
            "name": self.name,
            "mean_cm": self.mean_cm,
            "std_cm": self.std_cm,
            "max_cm": self.max_cm,
            "min_cm": self.min_cm,
            "rmse_cm": self.rmse_cm,
            "completed": self.completed,
            "completion_rate": self.completion_rate,
            "crash_rate": self.crash_rate,
            "truncation_rate": self.truncation_rate,
            "time_s": self.time_s,
            "mean_speed": self.mean_speed,
            "peak_speed": self.peak_speed,
            "episodes": self.n_episodes,
            "steps": self.steps,
            "length_m": self.length_m,
            "n_points": int(len(self.points)),
            "complexity": complexity,
            "table_ii": None if ref is None else dict(zip(("mean_cm", "std_cm", "max_cm", "min_cm"), ref)),
            "beats_table_ii": self.beats_table_ii,
            "nonfinite_actions": int(sum(e.nonfinite_actions for e in self.episodes)),
            "episode_details": [
                {"seed": e.seed, "steps": e.steps, "completed": e.completed, "crashed": e.crashed,
                 "truncated": e.truncated, "mean_cm": _finite_or_none(float(np.mean(e.tracking_error_cm)))}
                for e in self.episodes
            ],
        }
        if row["time_s"] is None:
            reasons["time_s"] = "no episode completed the trajectory"
        if ref is None:
            reasons["table_ii"] = "not one of the reference's Table II trajectories"
            reasons["beats_table_ii"] = reasons["table_ii"]
        for key in ("mean_cm", "std_cm", "max_cm", "min_cm", "rmse_cm", "mean_speed", "peak_speed", "time_s"):
            row[key] = _finite_or_none(row[key], key, reasons, "is not finite (a non-finite state)")
        row["null_reasons"] = reasons
        if not self.timed:
            return row
        path_mean = _finite_or_none(self.path_error_mean_cm, "path_error_mean_cm", reasons,
                                    "is not finite (a non-finite state)")
        return timed_row(row, path_mean)


def timed_row(row: Mapping[str, Any], path_error_mean_cm: float | None) -> dict[str, Any]:
    """A timed-mode row: the error keys renamed (:data:`TIMED_ERROR_KEYS`), ``path_error_mean_cm``
    added after ``path_error_rmse_cm``, no Table II fields."""
    out: dict[str, Any] = {}
    reasons = {TIMED_ERROR_KEYS.get(k, k): v for k, v in row.get("null_reasons", {}).items()
               if k not in ("table_ii", "beats_table_ii")}
    for key, value in row.items():
        if key in ("table_ii", "beats_table_ii", "null_reasons"):
            continue
        out[TIMED_ERROR_KEYS.get(key, key)] = value
        if key == "rmse_cm":
            out["path_error_mean_cm"] = path_error_mean_cm
    out["episode_details"] = [{("schedule_error_mean_cm" if k == "mean_cm" else k): v for k, v in e.items()}
                              for e in row.get("episode_details", [])]
    out["null_reasons"] = reasons
    return out


def _finite_or_none(value, key: str | None = None, reasons: dict | None = None, why: str = ""):
    if value is None:
        return None
    value = float(value)
    if math.isfinite(value):
        return value
    if reasons is not None and key is not None:
        reasons[key] = f"{value} {why}".strip()
    return None





POLYLINE_CHUNK_ELEMENTS = 1 << 20
"""Position x segment pairs :func:`polyline_distance` holds at once (about 24 MiB per array)."""


def polyline_distance(positions, points) -> np.ndarray:
    """Distance (m) from each position (T, 3) to the closest point of the polyline ``points``.

    Positions go in chunks of about POLYLINE_CHUNK_ELEMENTS / segments, so memory grows with
    the polyline's length, never with its length times the number of positions.
    """
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 1:
        return np.linalg.norm(pos - pts[0], axis=1)
    a, ab = pts[:-1], pts[1:] - pts[:-1]  # (S, 3)
    denom = np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-18)
    chunk = max(1, POLYLINE_CHUNK_ELEMENTS // len(a))
    out = np.empty(len(pos))
    for start in range(0, len(pos), chunk):
        ap = pos[start : start + chunk, None, :] - a[None, :, :]  # (chunk, S, 3)
        t = np.clip(np.einsum("tsk,sk->ts", ap, ab) / denom, 0.0, 1.0)
        diff = ap - t[..., None] * ab[None]
        out[start : start + chunk] = np.sqrt(np.einsum("tsk,tsk->ts", diff, diff).min(axis=1))
    return out


def spearman(x, y) -> float | None:
    """Spearman rank correlation (``scipy.stats.spearmanr``). None when there are fewer than
    3 pairs, a value is NaN, or either input is constant (the callers say which)."""
    from scipy import stats

    x = np.asarray(x, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"spearman: x and y differ in length ({len(x)} vs {len(y)})")
    if len(x) < 3 or np.isnan(x).any() or np.isnan(y).any() or np.all(x == x[0]) or np.all(y == y[0]):
        return None
    return float(np.clip(stats.spearmanr(x, y).statistic, -1.0, 1.0))


def summarize(results: Sequence[TrajectoryResult]) -> dict[str, Any]:
    """Over the set: means of the per-trajectory metrics and, per complexity method, the
    Spearman correlation between complexity and mean tracking error (JSON-safe)."""
    reasons: dict[str, str] = {}
    rho: dict[str, float | None] = {}
    means = [r.mean_cm for r in results]
    for method in dataset.COMPLEXITY_METHODS:
        xs = [r.complexity.get(method, math.nan) for r in results]
        value = spearman(xs, means) if results else None
        rho[method] = value
        if value is None:
            if len(results) < 3:
                reasons[f"spearman.{method}"] = f"needs at least 3 trajectories, got {len(results)}"
            elif any(math.isnan(v) for v in xs):
                reasons[f"spearman.{method}"] = "a complexity value is missing"
            else:
                reasons[f"spearman.{method}"] = "constant input (all complexities or all errors equal)"
    compared = [r for r in results if r.table_ii is not None]
    out: dict[str, Any] = {
        "n_trajectories": len(results),
        "mean_cm": _finite_or_none(np.mean(means)) if results else None,
        "completion_rate": float(np.mean([r.completion_rate for r in results])) if results else None,
        "crash_rate": float(np.mean([r.crash_rate for r in results])) if results else None,
        "all_completed": all(r.completed for r in results),
        "beats_table_ii": f"{sum(bool(r.beats_table_ii) for r in compared)}/{len(compared)}" if compared else None,
        "spearman": rho,
    }
    if not results:
        reasons["mean_cm"] = "no trajectories"
    if results and all(r.timed for r in results):  # named as in the timed rows
        out = {("schedule_error_mean_cm" if k == "mean_cm" else k): v for k, v in out.items() if k != "beats_table_ii"}
        out["path_error_mean_cm"] = _finite_or_none(np.mean([r.path_error_mean_cm for r in results]))
        out["null_reasons"] = reasons
        return out
    if not compared:
        reasons["beats_table_ii"] = "no Table II trajectory in the set"
    out["null_reasons"] = reasons
    return out
