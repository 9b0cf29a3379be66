"""Robustness (domain randomisation) and agility (timed reference) reports.

- Robustness: ``quadtrack-bench --domain-randomization eval --episodes K`` flies K draws
  per trajectory; :func:`robustness_markdown` gives, per trajectory, the mean tracking error
  over all steps, the worst episode's mean error, the worst step, and the completion rate.
- Agility: ``quadtrack-bench --reference-mode timed --speeds 1,2,3`` flies each trajectory
  at each commanded speed; :func:`agility_markdown` gives error and completion per speed per
  trajectory, :func:`plot_agility` the error against speed. Given the vehicle's sideways limit
  (``VehicleParams.max_sideways_accel``), it marks the paths that take more than the rotors give
  at a speed (:func:`sideways_demand`) and counts those within it: the vehicle's frontier.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from quad_envs.benchmark.results import TrajectoryResult


def parse_speeds(text: str) -> list[float]:
    try:
        speeds = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        speeds = []
    if not speeds or not all(np.isfinite(s) and s > 0 for s in speeds):
        raise ValueError(f"--speeds: expected comma-separated positive m/s, got {text!r}")
    if len(set(speeds)) != len(speeds):
        raise ValueError(f"--speeds: each speed once, got {text!r}")
    return speeds


def sideways_demand(points, speed: float, a_max: float) -> tuple[float, float]:
    """(largest sideways acceleration v^2 kappa a path takes at ``speed`` (m/s^2), share of its
    length taking more than ``a_max``); kappa is the dataset's ``curvature_profile`` (resampled
    every 0.1 m, smoothed over 0.1 m). At constant height no controller stays on the path where
    it takes more than the rotors give."""
    from quad_envs.dataset import curvature_profile

    s, kappa = curvature_profile(np.asarray(points, dtype=float))
    weights = np.gradient(s) if len(s) > 1 else np.ones_like(s)
    demand = speed * speed * kappa
    return float(demand.max()), float(weights[demand > a_max].sum() / weights.sum())


def worst_episode_cm(result: TrajectoryResult) -> float:
    means = [float(np.mean(e.tracking_error_cm)) if len(e.tracking_error_cm) else float("nan") for e in result.episodes]
    return max(means)


def robustness_markdown(results: Sequence[TrajectoryResult], title: str) -> str:
    lines = [f"## {title}", "", "| trajectory | episodes | mean cm | worst episode mean cm | worst step cm | completed |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in results:
        lines.append(f"| {r.name} | {r.n_episodes} | {r.mean_cm:.2f} | {worst_episode_cm(r):.2f} | {r.max_cm:.2f} | "
                     f"{r.completion_rate:.0%} |")
    rates = [r.completion_rate for r in results]
    lines.append(f"| **all** | | {np.mean([r.mean_cm for r in results]):.2f} | "
                 f"{max(worst_episode_cm(r) for r in results):.2f} | {max(r.max_cm for r in results):.2f} | "
                 f"{np.mean(rates):.0%} |")
    return "\n".join(lines) + "\n"


def agility_markdown(by_speed: Mapping[float, Sequence[TrajectoryResult]], title: str,
                     sideways_limit: float | None = None) -> str:
    """Error and completion per trajectory and speed; with ``sideways_limit`` (m/s^2, the
    vehicle's), cells of paths that take more somewhere are marked ``*`` and a row counts the
    paths within the limit at each speed."""
    speeds = list(by_speed)
    results = by_speed[speeds[0]]
    names = [r.name for r in results]
    head = " | ".join(f"{s:g} m/s" for s in speeds)
    over = {(i, s): sideways_limit is not None and sideways_demand(r.points, s, sideways_limit)[1] > 0.0
            for i, r in enumerate(results) for s in speeds}
    intro = "Mean tracking error to the scheduled point, cm (completion rate)."
    if sideways_limit is not None:
        intro += (f" `*`: the path takes more sideways acceleration somewhere than the vehicle's rotors give "
                  f"({sideways_limit:.1f} m/s^2 at constant height); no controller stays on schedule there.")
    lines = [f"## {title}", "", intro, "", f"| trajectory | {head} |", "| --- |" + " --- |" * len(speeds)]
    for i, name in enumerate(names):
        cells = [f"{by_speed[s][i].mean_cm:.2f} ({by_speed[s][i].completion_rate:.0%}){' *' if over[i, s] else ''}"
                 for s in speeds]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    mean = [f"{np.mean([r.mean_cm for r in by_speed[s]]):.2f} ({np.mean([r.completion_rate for r in by_speed[s]]):.0%})"
            for s in speeds]
    lines.append("| **all** | " + " | ".join(mean) + " |")
    if sideways_limit is not None:
        lines.append("| within the limit | " + " | ".join(
            f"{sum(not over[i, s] for i in range(len(names)))}/{len(names)}" for s in speeds) + " |")
    return "\n".join(lines) + "\n"


def plot_agility(by_speed: Mapping[float, Sequence[TrajectoryResult]], out_dir) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speeds = list(by_speed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, r in enumerate(by_speed[speeds[0]]):
        ax.plot(speeds, [by_speed[s][i].mean_cm for s in speeds], marker="o", label=r.name)
    ax.set_xlabel("commanded speed (m/s)")
    ax.set_ylabel("mean tracking error (cm)")
    ax.set_yscale("log")
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)
    path = out / "agility.png"
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
