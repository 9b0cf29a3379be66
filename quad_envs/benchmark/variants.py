"""Robustness (domain randomisation) and agility (timed reference) reports.

- Robustness: ``quadtrack-bench --domain-randomization eval --episodes K`` flies K draws
  per trajectory; :func:`robustness_markdown` gives, per trajectory, the mean tracking error
  over all steps, the worst episode's mean error, the worst step, and the completion rate.
- Agility: ``quadtrack-bench --reference-mode timed --speeds 1,2,3`` flies each trajectory
  at each commanded speed; :func:`agility_markdown` gives error and completion per speed per
  trajectory, :func:`plot_agility` the error against speed.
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


def agility_markdown(by_speed: Mapping[float, Sequence[TrajectoryResult]], title: str) -> str:
    speeds = list(by_speed)
    names = [r.name for r in by_speed[speeds[0]]]
    head = " | ".join(f"{s:g} m/s" for s in speeds)
    lines = [f"## {title}", "", "Mean tracking error to the scheduled point, cm (completion rate).", "",
             f"| trajectory | {head} |", "| --- |" + " --- |" * len(speeds)]
    for i, name in enumerate(names):
        cells = [f"{by_speed[s][i].mean_cm:.2f} ({by_speed[s][i].completion_rate:.0%})" for s in speeds]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    mean = [f"{np.mean([r.mean_cm for r in by_speed[s]]):.2f} ({np.mean([r.completion_rate for r in by_speed[s]]):.0%})"
            for s in speeds]
    lines.append("| **all** | " + " | ".join(mean) + " |")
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
