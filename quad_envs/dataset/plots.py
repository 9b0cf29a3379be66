"""Pictures of the dataset (matplotlib)."""

from __future__ import annotations
import math
import os
from pathlib import Path
from typing import Mapping
import numpy as np
from quad_envs.dataset.records import COMMON_NAMES, COMPLEXITY_METHODS, Trajectory
from quad_envs.dataset.complexity import complexity, complexity_levels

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
