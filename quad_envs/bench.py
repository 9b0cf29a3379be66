"""The QuadTrack benchmark: evaluate any policy on a set of trajectories, compare with the
reference report's Table II, write JSON / markdown / pictures. CLI: ``quadtrack-bench``.

Python::

    from quad_envs.bench import evaluate, to_markdown, write_json
    results = evaluate("baseline", "common", episodes=3, seed=0)   # or a callable, or a .npz path
    print(to_markdown(results))
    write_json(results, "out/bench.json")

Command line::

    quadtrack-bench --policy policy.npz --trajectories common --episodes 3 \\
        --json out/bench.json --markdown out/bench.md --plots out/plots

A policy is any callable ``obs (19,) -> action (4,)`` in the env's CTBR action space, a path to
a weights-only policy file (``.npz``, :mod:`quad_envs.policy_io`), ``"baseline"`` (the classical
controller of :mod:`quad_envs.baseline`) or ``"pretrained"``. A policy file is flown on envs
built with the settings its meta records (``action_mode``, ``n_targets``,
``observe_previous_target``: e.g. 22-number observations for a policy trained with
``--observe-previous-target``). A Stable-Baselines3 ``.zip``
checkpoint is unpickled when loaded, so it is accepted only with ``trust_checkpoint=True``
(``--trust-checkpoint``). See docs/benchmark.md for the metric definitions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from quad_envs import trajectories as trajectory_data

PROG = "quadtrack-bench"

TABLE_II: dict[str, tuple[float, float, float, float]] = {
    # The reference report's Table II: tracking error in cm, (mean, std, max, min), one policy
    # trained per trajectory (docs: /work/shared/REFERENCE.md, "Results to beat").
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

SPECIAL_POLICIES = ("baseline", "pretrained")
PRETRAINED_FILE = "pretrained/policy.npz"


class UntrustedCheckpointError(ValueError):
    """A pickled checkpoint was given without ``trust_checkpoint``."""


# =========================================================================== results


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
        """The reference's numbers for this trajectory (dataset trajectories tagged common)."""
        return TABLE_II.get(self.name) if "common" in self.tags else None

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
        return row


def _finite_or_none(value, key: str | None = None, reasons: dict | None = None, why: str = ""):
    if value is None:
        return None
    value = float(value)
    if math.isfinite(value):
        return value
    if reasons is not None and key is not None:
        reasons[key] = f"{value} {why}".strip()
    return None


# =========================================================================== geometry, statistics


def polyline_distance(positions, points) -> np.ndarray:
    """Distance (m) from each position (T, 3) to the closest point of the polyline ``points``."""
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 1:
        return np.linalg.norm(pos - pts[0], axis=1)
    a, b = pts[:-1], pts[1:]
    ab = b - a  # (S, 3)
    denom = np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-18)
    ap = pos[:, None, :] - a[None, :, :]  # (T, S, 3)
    t = np.clip(np.einsum("tsk,sk->ts", ap, ab) / denom, 0.0, 1.0)
    diff = ap - t[..., None] * ab[None]
    return np.sqrt(np.einsum("tsk,tsk->ts", diff, diff).min(axis=1))


def rankdata(values) -> np.ndarray:
    """Ranks 1..n, ties getting the average of the ranks they span."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x), dtype=np.float64)
    sorted_x = x[order]
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and sorted_x[j + 1] == sorted_x[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return ranks


def spearman(x, y) -> float | None:
    """Spearman rank correlation (Pearson correlation of average ranks). None when there are
    fewer than 3 pairs, a value is NaN, or either input is constant."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"spearman: x and y differ in length ({len(x)} vs {len(y)})")
    if len(x) < 3 or np.isnan(x).any() or np.isnan(y).any():
        return None
    rx, ry = rankdata(x), rankdata(y)
    rx, ry = rx - rx.mean(), ry - ry.mean()
    den = math.sqrt(float(rx @ rx) * float(ry @ ry))
    if den == 0.0:
        return None
    return float(np.clip((rx @ ry) / den, -1.0, 1.0))


def summarize(results: Sequence[TrajectoryResult]) -> dict[str, Any]:
    """Over the set: means of the per-trajectory metrics and, per complexity method, the
    Spearman correlation between complexity and mean tracking error (JSON-safe)."""
    reasons: dict[str, str] = {}
    rho: dict[str, float | None] = {}
    means = [r.mean_cm for r in results]
    for method in trajectory_data.COMPLEXITY_METHODS:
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
    if not compared:
        reasons["beats_table_ii"] = "no Table II trajectory in the set"
    out["null_reasons"] = reasons
    return out


# =========================================================================== policies


def _pretrained_path() -> Path:
    from quad_envs._resources import data_file

    try:
        return data_file("quad_envs.agents", "agents", PRETRAINED_FILE)
    except FileNotFoundError:
        raise FileNotFoundError(
            "no pretrained policy is shipped yet (looked for quad_envs.agents/"
            f"{PRETRAINED_FILE}); train one with quadtrack-train and pass its .npz with --policy"
        ) from None


class SB3Policy:
    """A trusted Stable-Baselines3 PPO checkpoint as ``obs -> action``: deterministic, with the
    VecNormalize observation statistics of a ``vecnormalize.pkl`` beside it when present."""

    def __init__(self, path: Path):
        import pickle

        from stable_baselines3 import PPO

        self.path = Path(path)
        self.model = PPO.load(str(self.path), device="cpu")
        self.obs_mean = self.obs_var = None
        self.clip_obs, self.epsilon = 10.0, 1e-8
        vn_path = self.path.parent / "vecnormalize.pkl"
        if vn_path.is_file():
            with open(vn_path, "rb") as f:  # trusted: the user passed --trust-checkpoint
                vecnorm = pickle.load(f)
            if getattr(vecnorm, "norm_obs", True) and getattr(vecnorm, "obs_rms", None) is not None:
                self.obs_mean = np.asarray(vecnorm.obs_rms.mean, dtype=np.float64)
                self.obs_var = np.asarray(vecnorm.obs_rms.var, dtype=np.float64)
                self.clip_obs = float(getattr(vecnorm, "clip_obs", 10.0))
                self.epsilon = float(getattr(vecnorm, "epsilon", 1e-8))
        self.normalised = self.obs_mean is not None

    def __call__(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if self.obs_mean is not None:
            x = np.clip((x - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)
        action, _ = self.model.predict(x.astype(np.float32), deterministic=True)
        return np.asarray(action, dtype=np.float32)


def load_policy_spec(policy, env_config=None, trust_checkpoint: bool = False) -> tuple[Callable, str]:
    """(callable obs -> action, a description) for a callable, a path, "baseline" or "pretrained".

    Raises FileNotFoundError for a missing file, :class:`UntrustedCheckpointError` for a
    ``.zip`` without ``trust_checkpoint``, ValueError (PolicyFileError) for a bad file.
    """
    from quad_envs.policy_io import load_policy

    if callable(policy) and not isinstance(policy, (str, os.PathLike)):
        return policy, getattr(policy, "__name__", type(policy).__name__)
    if isinstance(policy, str) and policy == "baseline":
        from quad_envs.baseline import BaselineController

        return BaselineController.from_env_config(env_config), "baseline"
    if isinstance(policy, str) and policy == "pretrained":
        path = _pretrained_path()
        return load_policy(path), f"pretrained ({path})"
    if not isinstance(policy, (str, os.PathLike)):
        raise TypeError(f"policy must be a callable, a path, 'baseline' or 'pretrained', got {type(policy).__name__}")
    path = Path(policy)
    suffix = path.suffix.lower()
    if suffix == ".zip":
        if not trust_checkpoint:
            raise UntrustedCheckpointError(
                f"refusing to load {path}: a Stable-Baselines3 .zip checkpoint is unpickled when loaded and can "
                f"run arbitrary code; export it to a weights-only file with `quadtrack-train export {path} "
                "--out policy.npz` and pass that, or pass --trust-checkpoint if you trust where it came from"
            )
        if not path.is_file():
            raise FileNotFoundError(f"policy file not found: {path}")
        try:
            return SB3Policy(path), f"sb3 checkpoint {path}"
        except ImportError as exc:
            raise ValueError(f"loading {path} needs stable-baselines3 ({exc}); pip install 'quadtrack[train]'") from None
        except Exception as exc:  # a corrupt or foreign file: zipfile, pickle, torch errors
            raise ValueError(f"cannot load {path} as a Stable-Baselines3 PPO checkpoint: {exc}") from None
    if not path.is_file():
        raise FileNotFoundError(
            f"policy file not found: {path} (expected a .npz policy file, 'baseline' or 'pretrained')"
        )
    if suffix != ".npz":
        raise ValueError(f"unknown policy file type {path.suffix!r} for {path}: expected a .npz policy file "
                         "(or a .zip SB3 checkpoint with --trust-checkpoint)")
    return load_policy(path), f"policy file {path}"


POLICY_ENV_KEYS = ("action_mode", "n_targets", "observe_previous_target")
"""Settings of a policy file's ``meta["env"]`` that the evaluation env is built with."""


def policy_env_kwargs(policy) -> dict[str, Any]:
    """The env settings (:data:`POLICY_ENV_KEYS`) recorded in a loaded policy's ``meta["env"]``
    (e.g. a :class:`quad_envs.policy_io.MLPPolicy`); entries that are missing or null are left
    out, so the env's defaults apply."""
    meta = getattr(policy, "meta", None)
    env = meta.get("env") if isinstance(meta, Mapping) else None
    if not isinstance(env, Mapping):
        return {}
    return {k: env[k] for k in POLICY_ENV_KEYS if env.get(k) is not None}


def _check_action(action, name: str) -> np.ndarray:
    arr = np.asarray(action, dtype=np.float64)
    if arr.shape != (4,):
        raise ValueError(f"policy returned an action of shape {arr.shape} on {name}; expected shape (4,) "
                         "(body rates x, y, z and collective thrust, each in [-1, 1])")
    return arr


# =========================================================================== evaluation


def _resolve_specs(trajectories) -> list[str]:
    from quad_envs.env import resolve_trajectories

    if isinstance(trajectories, (trajectory_data.Trajectory, os.PathLike)):
        trajectories = [trajectories]
    if isinstance(trajectories, str) or trajectories is None:
        return resolve_trajectories(trajectories)
    specs: list = []
    for item in trajectories:
        if isinstance(item, os.PathLike):
            specs.append(os.fspath(item))
        elif isinstance(item, trajectory_data.Trajectory):
            raise TypeError("pass trajectories by dataset name or CSV path, not Trajectory objects")
        else:
            specs.extend(resolve_trajectories(item))
    if not specs:
        raise ValueError("no trajectories selected")
    return specs


def _make_env(spec: str, reset_noise: float, env_kwargs: Mapping[str, Any]):
    """``QuadTrackEnv(trajectory=spec, ...)`` for a dataset name. A CSV path goes in as a pool of
    one and is selected at reset (``trajectory=<path>`` is refused by the env, which re-loads the
    trajectory by its name, the file stem); reset options choose it without drawing from the
    env's random stream, so both give identical episodes."""
    from quad_envs.env import QuadTrackEnv

    if spec in trajectory_data.names():
        return QuadTrackEnv(trajectory=spec, reset_noise=reset_noise, **env_kwargs)
    return QuadTrackEnv(trajectories=[spec], reset_noise=reset_noise, **env_kwargs)


def _run_episode(env, policy, spec: str, seed: int, name: str, validate: bool) -> EpisodeResult:
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()
    obs, _ = env.reset(seed=seed, options={"trajectory": spec})
    points = np.asarray(env.trajectory.points)
    errors, speeds, positions = [], [], [np.array(env.state().pos, dtype=np.float64)]
    completed = crashed = truncated = False
    nonfinite = 0
    steps = 0
    while True:
        action = _check_action(policy(obs.copy()), name)
        if validate and steps == 0 and not np.isfinite(action).all():
            raise ValueError(f"policy returned a non-finite action {action.tolist()} of shape (4,) on {name}")
        obs, _, terminated, trunc, info = env.step(action)
        steps += 1
        nonfinite += bool(info.get("nonfinite_action", False))
        errors.append(100.0 * info["tracking_error"])
        speeds.append(info["speed"])
        positions.append(np.array(env.state().pos, dtype=np.float64))
        completed = bool(info.get("completed", False))
        if completed or terminated or trunc:
            crashed = bool(terminated) and not completed
            truncated = bool(trunc) and not (completed or terminated)
            break
    pos = np.asarray(positions)
    if not np.isfinite(pos).all():  # a non-finite state ends the episode; keep the traces usable
        pos = np.where(np.isfinite(pos), pos, np.nan)
    dist = 100.0 * polyline_distance(np.nan_to_num(pos[1:], nan=0.0), points)
    dist = np.where(np.isfinite(pos[1:]).all(axis=1), dist, np.inf)
    return EpisodeResult(
        seed=int(seed), steps=steps, completed=completed, crashed=crashed, truncated=truncated,
        tracking_error_cm=np.asarray(errors, dtype=np.float64), polyline_distance_cm=dist,
        speed=np.asarray(speeds, dtype=np.float64), positions=pos, nonfinite_actions=int(nonfinite),
    )


def evaluate(policy, trajectories="common", episodes: int = 1, seed: int = 0, reset_noise: float = 0.0,
             env_kwargs: Mapping[str, Any] | None = None, trust_checkpoint: bool = False) -> list[TrajectoryResult]:
    """Fly ``policy`` on each trajectory for ``episodes`` episodes on the CPU env.

    Args:
        policy: a callable obs (19,) -> action (4,), a path to a ``.npz`` policy file,
            ``"baseline"`` or ``"pretrained"`` (a ``.zip`` SB3 checkpoint needs
            ``trust_checkpoint=True``). A policy with a ``reset()`` method has it called at
            the start of every episode. A policy file (or a loaded policy with a ``meta``
            dict) whose ``meta["env"]`` records ``action_mode``, ``n_targets`` or
            ``observe_previous_target`` is flown on envs built with those settings (see
            :func:`policy_env_kwargs`); ``env_kwargs`` given here win over them.
        trajectories: what :func:`quad_envs.env.resolve_trajectories` accepts: a tag
            ("common", "all", ...), a dataset name, a CSV path, or a list of those.
        episodes: episodes per trajectory; episode k uses ``seed + k``.
        reset_noise: start-state perturbation (see :class:`quad_envs.config.TaskConfig`).
        env_kwargs: more keywords for :class:`quad_envs.env.QuadTrackEnv` (e.g. ``max_steps``,
            ``config``); not ``trajectory``, ``trajectories`` or ``reset_noise``.
        trust_checkpoint: allow a ``.zip`` SB3 checkpoint (unpickled: only for trusted files).

    Returns one :class:`TrajectoryResult` per trajectory, in order; ``.to_row()`` gives its
    JSON row, :func:`to_json` / :func:`to_markdown` / :func:`plot_results` the reports.

    An episode ends at the first of: completion (the last waypoint reached; the drone is not
    flown on, so hovering at the end does not bias the error), termination (a crash) or
    truncation (the step limit). Deterministic given the seed for a deterministic policy.

    Raises ValueError if the policy's first action is not a finite array of shape (4,).
    """
    episodes = int(episodes)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    reset_noise = float(reset_noise)
    if not (math.isfinite(reset_noise) and reset_noise >= 0.0):
        raise ValueError(f"reset_noise must be a finite number >= 0, got {reset_noise}")
    env_kwargs = dict(env_kwargs or {})
    clash = {"trajectory", "trajectories", "reset_noise"} & set(env_kwargs)
    if clash:
        raise ValueError(f"env_kwargs may not set {sorted(clash)}: use evaluate()'s own arguments")
    specs = _resolve_specs(trajectories)
    loaded = [trajectory_data.load(s) for s in specs]  # fail early on a bad name or file

    act = None
    if not (isinstance(policy, str) and policy == "baseline"):  # the baseline is built from the env's config
        act, _ = load_policy_spec(policy, None, trust_checkpoint)
        env_kwargs = {**policy_env_kwargs(act), **env_kwargs}
    results: list[TrajectoryResult] = []
    used: dict[str, int] = {}
    for spec, traj in zip(specs, loaded):
        env = _make_env(spec, reset_noise, env_kwargs)
        try:
            if act is None:
                act, _ = load_policy_spec(policy, env.config, trust_checkpoint)
            name = traj.name
            used[name] = used.get(name, 0) + 1
            if used[name] > 1:  # two CSVs with the same stem, or a name given twice
                name = f"{name}_{used[name]}"
            eps = tuple(_run_episode(env, act, spec, seed + k, name, validate=True) for k in range(episodes))
            complexity = {m: trajectory_data.complexity(traj.points, m) for m in trajectory_data.COMPLEXITY_METHODS}
            results.append(TrajectoryResult(name=name, spec=str(spec), points=np.array(traj.points), tags=traj.tags,
                                            ctrl_dt=env.ctrl_dt, episodes=eps, complexity=complexity))
        finally:
            env.close()
    return results


# =========================================================================== outputs


def to_rows(results: Iterable[TrajectoryResult]) -> list[dict[str, Any]]:
    return [r.to_row() for r in results]


def to_json(results: Sequence[TrajectoryResult], meta: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """{"meta", "rows", "summary"}, JSON-safe (``json.dumps(..., allow_nan=False)`` passes)."""
    import quad_envs

    out_meta = {"quadtrack_version": quad_envs.__version__, "metric_units": "cm (errors), m/s (speeds), s (time)"}
    if results:
        out_meta["ctrl_dt"] = results[0].ctrl_dt
    out_meta.update(_json_safe(dict(meta or {})))
    return {"meta": out_meta, "rows": to_rows(results), "summary": summarize(results)}


def _json_safe(value):
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def write_json(results: Sequence[TrajectoryResult], path, meta: Mapping[str, Any] | None = None) -> Path:
    path = Path(path)
    text = json.dumps(to_json(results, meta), indent=2, allow_nan=False)
    _write_text(path, text + "\n")
    return path


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _fmt(value, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{digits}f}"


def to_markdown(results: Sequence[TrajectoryResult], title: str | None = None) -> str:
    """A markdown table: our tracking error beside Table II's on its trajectories (our mean in
    bold and ✓ where it beats Table II's mean with every episode completed), then the
    completion, time, speeds, and the Spearman correlations of the set."""
    lines = []
    if title:
        lines += [f"### {title}", ""]
    lines += [
        "| trajectory | mean ± std (cm) | max | min | RMSE (cm) | Table II mean ± std | max | min | beats II "
        "| completed | time (s) | mean / peak speed (m/s) | crashes |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | :---: | :---: | ---: | ---: | ---: |",
    ]
    for r in results:
        ref = r.table_ii
        beat = r.beats_table_ii
        mean = _fmt(r.mean_cm)
        ours = f"**{mean}** ± {_fmt(r.std_cm)}" if beat else f"{mean} ± {_fmt(r.std_cm)}"
        ref_cells = [f"{ref[0]:.2f} ± {ref[1]:.2f}", f"{ref[2]:.2f}", f"{ref[3]:.2f}"] if ref else ["—", "—", "—"]
        done = f"{r.completion_rate:.0%}" if r.n_episodes > 1 else ("yes" if r.completed else "no")
        lines.append(
            f"| {r.name} | {ours} | {_fmt(r.max_cm)} | {_fmt(r.min_cm)} | {_fmt(r.rmse_cm)} | "
            + " | ".join(ref_cells)
            + f" | {'—' if beat is None else ('✓' if beat else '✗')} | {done} | {_fmt(r.time_s)} | "
            f"{_fmt(r.mean_speed)} / {_fmt(r.peak_speed)} | {r.crash_rate:.0%} |"
        )
    s = summarize(results)
    lines.append("")
    lines.append(
        f"{s['n_trajectories']} trajectories, {results[0].n_episodes if results else 0} episode(s) each; "
        f"mean tracking error {_fmt(s['mean_cm'])} cm; completion {_fmt(100 * s['completion_rate'] if results else None, 0)}%"
        + (f"; beats Table II's mean on {s['beats_table_ii']}" if s["beats_table_ii"] else "")
        + "."
    )
    rho = ", ".join(f"{m} {_fmt(v)}" for m, v in s["spearman"].items())
    lines.append(f"Spearman correlation of complexity with mean tracking error: {rho}.")
    return "\n".join(lines) + "\n"


def write_markdown(results: Sequence[TrajectoryResult], path, title: str | None = None) -> Path:
    path = Path(path)
    _write_text(path, to_markdown(results, title))
    return path


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "trajectory"


def plot_results(results: Sequence[TrajectoryResult], out_dir) -> list[Path]:
    """Write ``<name>_path.png`` (first episode's flight over the reference, 3D),
    ``<name>_error.png`` (its tracking error over time) per trajectory, and
    ``error_vs_complexity.png``. Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for r in results:
        ep = r.episodes[0]
        stem = _safe_name(r.name)
        pos = ep.positions[np.isfinite(ep.positions).all(axis=1)]
        fig = plt.figure(figsize=(6.4, 5.2))
        ax = fig.add_subplot(projection="3d")
        ax.plot(*r.points.T, "o-", color="0.55", ms=2.5, lw=1.0, label="reference")
        ax.plot(*pos.T, "-", color="tab:red", lw=1.2, label="flown (episode 1)")
        ax.scatter(*pos[0], color="tab:green", s=40, marker="o", label="start", depthshade=False)
        end_label = "end (completed)" if ep.completed else ("end (crashed)" if ep.crashed else "end (time limit)")
        ax.scatter(*pos[-1], color="black", s=50, marker="X", label=end_label, depthshade=False)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        _equal_3d(ax, np.vstack([r.points, pos]))
        ax.set_title(f"{r.name}: mean error {_fmt(r.mean_cm)} cm")
        ax.legend(loc="upper left", fontsize=7)
        fig.tight_layout()
        written.append(_save(fig, out / f"{stem}_path.png", plt))

        fig, ax = plt.subplots(figsize=(6.4, 3.2))
        t = np.arange(1, ep.steps + 1) * r.ctrl_dt
        ax.plot(t, ep.tracking_error_cm, lw=0.9)
        if r.table_ii is not None:
            ax.axhline(r.table_ii[0], color="tab:orange", ls="--", lw=1, label=f"Table II mean {r.table_ii[0]:.2f} cm")
        ax.axhline(float(np.mean(ep.tracking_error_cm)), color="tab:blue", ls=":", lw=1,
                   label=f"mean {np.mean(ep.tracking_error_cm):.2f} cm")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("tracking error (cm)")
        ax.set_title(f"{r.name}, episode 1 (seed {ep.seed})")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        written.append(_save(fig, out / f"{stem}_error.png", plt))

    methods = trajectory_data.COMPLEXITY_METHODS
    rho = summarize(results)["spearman"]
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.8), squeeze=False)
    for ax, method in zip(axes[0], methods):
        xs = np.array([r.complexity.get(method, math.nan) for r in results], dtype=float)
        ys = np.array([r.mean_cm for r in results], dtype=float)
        ok = np.isfinite(xs) & np.isfinite(ys)
        ax.scatter(xs[ok], ys[ok], s=18)
        for r, x, y, good in zip(results, xs, ys, ok):
            if good:
                ax.annotate(r.name, (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
        ax.set_xlabel(f"complexity ({method})")
        ax.set_ylabel("mean tracking error (cm)")
        ax.set_title(f"{method}: Spearman ρ = {_fmt(rho[method])}")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    written.append(_save(fig, out / "error_vs_complexity.png", plt))
    return written


def _equal_3d(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.05)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def _save(fig, path: Path, plt) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# =========================================================================== CLI


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description="Evaluate a policy on QuadTrack trajectories (CPU MuJoCo env) and compare with the "
                    "reference report's Table II. Prints a markdown table.",
        epilog="Metrics and formats: docs/benchmark.md.",
    )
    p.add_argument("--policy", default="baseline",
                   help="PATH to a weights-only .npz policy file, 'baseline' (classical controller) or "
                        "'pretrained' (default: baseline); a .zip SB3 checkpoint needs --trust-checkpoint")
    p.add_argument("--trajectories", default="common",
                   help="comma-separated dataset names, or one tag (common, all, held_out, a family ...), or "
                        "'none' to fly only --trajectory-file entries (default: common)")
    p.add_argument("--trajectory-file", action="append", default=[], metavar="CSV",
                   help="your own trajectory CSV (header x,y,z); repeatable, added to the set")
    p.add_argument("--episodes", type=int, default=1, help="episodes per trajectory (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of episode 1; episode k uses seed + k - 1 (default 0)")
    p.add_argument("--reset-noise", type=float, default=0.0,
                   help="start-state perturbation, m (and m/s, rad/s, rad) uniform (default 0)")
    p.add_argument("--max-steps", type=int, default=None, help="episode step limit (default: the env's, 1600)")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON here")
    p.add_argument("--markdown", metavar="OUT", help="write the markdown table here")
    p.add_argument("--plots", metavar="DIR", help="write PNG pictures into this folder")
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="allow loading a Stable-Baselines3 .zip checkpoint (it is unpickled: only for files you trust)")
    p.add_argument("--quiet", action="store_true", help="do not print the table")
    return p


def _trajectory_selection(text: str, files: Sequence[str]) -> list[str]:
    from quad_envs.env import resolve_trajectories

    text = (text or "").strip()
    specs: list[str] = []
    if text.lower() != "none":
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise ValueError("--trajectories is empty")
        for item in items:
            specs.extend(resolve_trajectories(item))
    for f in files:
        trajectory_data.read_csv(f)  # FileNotFoundError / ValueError with the line at fault
        specs.append(str(f))
    if not specs:
        raise ValueError("no trajectories selected (--trajectories none and no --trajectory-file)")
    return specs


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a bad option (one line already printed)
        return int(exc.code or 0)
    try:
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        if args.max_steps is not None and args.max_steps < 1:
            raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
        specs = _trajectory_selection(args.trajectories, args.trajectory_file)
        # Resolve the policy before flying, so a bad file fails at once.
        from quad_envs.config import make_config

        env_kwargs = {} if args.max_steps is None else {"max_steps": args.max_steps}
        policy, description = load_policy_spec(args.policy, make_config(**env_kwargs), args.trust_checkpoint)
        results = evaluate(policy, specs, episodes=args.episodes, seed=args.seed, reset_noise=args.reset_noise,
                           env_kwargs=env_kwargs)
        meta = {"policy": description, "trajectories": args.trajectories, "trajectory_files": list(args.trajectory_file),
                "episodes": args.episodes, "seed": args.seed, "reset_noise": args.reset_noise,
                "max_steps": args.max_steps, "env_kwargs": {**policy_env_kwargs(policy), **env_kwargs}}
        table = to_markdown(results, title=f"QuadTrack benchmark: {description}")
        if args.json:
            write_json(results, args.json, meta)
        if args.markdown:
            write_markdown(results, args.markdown, title=f"QuadTrack benchmark: {description}")
        if args.plots:
            plot_results(results, args.plots)
    except (ValueError, FileNotFoundError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2
    if not args.quiet:
        sys.stdout.write(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
