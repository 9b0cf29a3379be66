"""Pictures of benchmark results (matplotlib)."""

from __future__ import annotations
import math
import re
from pathlib import Path
from typing import Sequence
import numpy as np
from quad_envs import dataset
from quad_envs.benchmark.report import format_number
from quad_envs.benchmark.results import TrajectoryResult, summarize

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
        error_name = "schedule error" if r.timed else "tracking error"  # timed: distance to the scheduled point
        ax.set_title(f"{r.name}: mean {error_name} {format_number(r.mean_cm)} cm")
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
        ax.set_ylabel(f"{error_name} (cm)")
        ax.set_title(f"{r.name}, episode 1 (seed {ep.seed})")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        written.append(_save(fig, out / f"{stem}_error.png", plt))

    methods = dataset.COMPLEXITY_METHODS
    rho = summarize(results)["spearman"]
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.8), squeeze=False)
    for ax, method in zip(axes[0], methods):
        xs = np.array([r.complexity.get(method, math.nan) for r in results], dtype=float)
        ys = np.array([r.mean_cm for r in results], dtype=float)
        ok = np.isfinite(xs) & np.isfinite(ys)
        crashed = np.array([r.crash_rate > 0 for r in results], dtype=bool)
        ax.scatter(xs[ok & ~crashed], ys[ok & ~crashed], s=18, label="no crash")
        if (ok & crashed).any():  # an error over a crashed episode is never shown as a plain point
            ax.scatter(xs[ok & crashed], ys[ok & crashed], s=30, marker="x", color="tab:red", label="crashed")
            ax.legend(fontsize=7)
        for r, x, y, good, bad in zip(results, xs, ys, ok, crashed):
            if good:
                ax.annotate(r.name + (" (crashed)" if bad else ""), (x, y), fontsize=6, xytext=(2, 2),
                            textcoords="offset points")
        ax.set_xlabel(f"complexity ({method})")
        ax.set_ylabel("mean tracking error (cm)")
        ax.set_title(f"{method}: Spearman ρ = {format_number(rho[method])}")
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
