"""Learning curves of quadtrack-train runs from their progress.csv: tracking error, speed,
completed fraction of ended episodes, episode return and the policy's action std (log scale),
against env steps (top row) and wall-clock minutes (bottom row).

Reads both learners' progress.csv: Stable-Baselines3's (``time/total_timesteps``,
``quadtrack/tracking_error``, ...) and the JAX learner's (``env_steps``, ``wall_s``,
``tracking_error``, ...). Give several runs (seeds of one recipe) to draw each thinly and their
mean thickly, with the min-max band, over the range of env steps / minutes they all cover.

    python benchmarks/plot_learning_curve.py runs/recipe_seed0 runs/recipe_seed1 runs/recipe_seed2 \\
        --out docs/images/learning_curve.png --json learning_curve.json
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

PROG = "plot_learning_curve"
PROGRESS = "progress.csv"

# One entry per format: the x columns (env steps, wall-clock seconds) and, per panel, the column
# (first one present) and its scale to the plotted unit.
FORMATS = {
    "jax": {
        "steps": "env_steps", "wall_s": "wall_s",
        "panels": {"tracking_error": ("tracking_error",), "speed": ("speed",),
                   "completed": ("completed_fraction",), "episode_return": ("episode_return",),
                   "action_std": ("std",)},
    },
    "sb3": {
        "steps": "time/total_timesteps", "wall_s": "time/time_elapsed",
        "panels": {"tracking_error": ("quadtrack/tracking_error",), "speed": ("quadtrack/speed",),
                   "completed": ("quadtrack/completion_rate",), "episode_return": ("rollout/ep_rew_mean",),
                   "action_std": ("train/std",)},
    },
}
PANELS = {  # name: (title, scale)
    "tracking_error": ("tracking error (cm)", 100.0),
    "speed": ("speed (m/s)", 1.0),
    "completed": ("completed fraction of ended episodes", 1.0),
    "episode_return": ("episode return", 1.0),
    "action_std": ("action std, mean of the 4 (log)", 1.0),
}
LOG_PANELS = ("action_std",)  # drawn on a log scale
X_AXES = {"steps": ("env steps (M)", 1e-6), "minutes": ("wall-clock time (min)", 1.0)}


class Run:
    """One run's columns: ``x["steps"]``, ``x["minutes"]`` and ``y[panel]`` (NaN where not logged)."""

    def __init__(self, label: str, path: Path, fmt: str, x: dict, y: dict):
        self.label, self.path, self.fmt, self.x, self.y = label, path, fmt, x, y

    def points(self, axis: str, panel: str, smooth: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The (x, y) points of a panel, NaN rows of either left out; ``smooth`` > 1: y as the
        trailing mean of that many points."""
        x, y = self.x[axis], self.y[panel]
        keep = np.isfinite(x) & np.isfinite(y)
        x, y = x[keep], y[keep]
        if smooth > 1 and y.size:
            c = np.concatenate([[0.0], np.cumsum(y)])
            k = np.minimum(np.arange(1, y.size + 1), smooth)
            y = (c[1:] - c[np.arange(1, y.size + 1) - k]) / k
        return x, y

    def final(self) -> dict:
        out = {"env_steps": _last(self.x["steps"]), "wall_min": _last(self.x["minutes"] * 60.0) / 60.0}
        out.update({p: _last(v) for p, v in self.y.items()})
        return out


def _last(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite[-1]) if finite.size else None


def _fail(msg: str):
    raise SystemExit(f"{PROG}: error: {msg}")


def _float(value: str | None) -> float:
    try:
        return float(value) if value not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _continuous_clock(wall_s: np.ndarray) -> np.ndarray:
    """A resumed run's clock restarts at 0 in its appended rows: carry it on from the last value."""
    out, offset, prev = wall_s.copy(), 0.0, -math.inf
    for i, w in enumerate(wall_s):
        if not np.isfinite(w):
            continue
        if w + offset < prev:
            offset = prev
        out[i] = prev = w + offset
    return out


def _read_csv(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def _resume_index(path: Path) -> int:
    digits = path.stem.removeprefix("progress.resume")
    return int(digits) if digits.isdigit() else 1 << 30


def read_run(path: Path | str, label: str | None = None) -> Run:
    """A run folder or its progress.csv (with any progress.resume<k>.csv beside it, in order),
    of either format; SystemExit with one line otherwise."""
    path = Path(path)
    csv_path = path / PROGRESS if path.is_dir() else path
    if not csv_path.is_file():
        _fail(f"no such file: {csv_path}" + (" (not a run folder with a progress.csv)" if path.is_dir() else ""))
    fields, rows = _read_csv(csv_path)
    if csv_path.name == PROGRESS:  # an SB3 run's later invocations write progress.resume<k>.csv beside it
        for extra in sorted(csv_path.parent.glob("progress.resume*.csv"), key=_resume_index):
            more_fields, more_rows = _read_csv(extra)
            fields += [f for f in more_fields if f not in fields]
            rows += more_rows
    if not fields or not rows:
        _fail(f"{csv_path} is empty (no header or no rows)")
    fmt = next((name for name, spec in FORMATS.items() if spec["steps"] in fields and spec["wall_s"] in fields), None)
    if fmt is None:
        _fail(f"{csv_path} is neither a JAX learner's progress.csv (env_steps, wall_s, ...) nor an SB3 one "
              f"(time/total_timesteps, time/time_elapsed, ...); its columns: {', '.join(fields[:8])}")
    spec = FORMATS[fmt]

    def column(name):
        return np.array([_float(r.get(name)) for r in rows])

    x = {"steps": column(spec["steps"]), "minutes": _continuous_clock(column(spec["wall_s"])) / 60.0}
    y = {}
    for panel, candidates in spec["panels"].items():
        name = next((c for c in candidates if c in fields), None)
        y[panel] = column(name) * PANELS[panel][1] if name else np.full(len(rows), math.nan)
    if label is None:
        label = (csv_path.parent if csv_path.name == PROGRESS else csv_path.with_suffix("")).name or str(csv_path)
    return Run(label, csv_path, fmt, x, y)


def mean_curve(runs: list[Run], axis: str, panel: str, n: int = 200, smooth: int = 1):
    """(grid, mean, min, max) of the runs' panel, each linearly interpolated onto ``n`` points
    spanning the range every run covers; None when fewer than two runs have points there."""
    series = [r.points(axis, panel, smooth) for r in runs]
    series = [(x, y) for x, y in series if x.size >= 2]
    if len(series) < 2:
        return None
    lo, hi = max(x[0] for x, _ in series), min(x[-1] for x, _ in series)
    if not hi > lo:
        return None
    grid = np.linspace(lo, hi, n)
    ys = np.stack([np.interp(grid, x, y) for x, y in series])
    return grid, ys.mean(0), ys.min(0), ys.max(0)


def summary(runs: list[Run]) -> dict:
    """Final values per run, and their mean, min and max over the runs."""
    finals = {r.label: r.final() for r in runs}
    keys = ["env_steps", "wall_min", *PANELS]
    stats = {}
    for k in keys:
        vals = [f[k] for f in finals.values() if f[k] is not None]
        if vals:
            stats[k] = {"mean": float(np.mean(vals)), "min": float(np.min(vals)), "max": float(np.max(vals)),
                        "n": len(vals)}
    units = {"tracking_error": "cm", "speed": "m/s", "wall_min": "min"}
    return {"runs": {r.label: {"path": str(r.path), "format": r.fmt, "final": finals[r.label]} for r in runs},
            "final_over_runs": stats, "units": units}


def plot(runs: list[Run], out: Path, title: str | None = None, smooth: int = 1, show_mean: bool = True) -> list[str]:
    """One column per panel, env steps and wall-clock rows; with several runs and ``show_mean``
    (seeds of one recipe) their mean and min-max band too; without (different configs) not.
    Returns the first panel's legend labels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(PANELS), figsize=(4 * len(PANELS), 6.4), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    several = len(runs) > 1
    for row, (axis, (xlabel, xscale)) in enumerate(X_AXES.items()):
        for col, (panel, (ptitle, _)) in enumerate(PANELS.items()):
            ax = axes[row][col]
            for i, run in enumerate(runs):
                x, y = run.points(axis, panel, smooth)
                if x.size:
                    ax.plot(x * xscale, y, lw=0.8 if several else 1.3, alpha=0.6 if several else 1.0,
                            color=colors[i % len(colors)], label=run.label)
            logged = any(run.points(axis, panel)[0].size for run in runs)
            if not logged:
                ax.text(0.5, 0.5, "not logged", transform=ax.transAxes, ha="center", color="0.5")
            stats = mean_curve(runs, axis, panel, smooth=smooth) if several and show_mean else None
            if stats is not None:
                grid, mean, lo, hi = stats
                ax.fill_between(grid * xscale, lo, hi, color="0.5", alpha=0.25, lw=0, label="min-max")
                ax.plot(grid * xscale, mean, color="black", lw=2.2, label=f"mean of {len(runs)}")
            if panel in LOG_PANELS and logged:
                ax.set_yscale("log")
            ax.set_xlabel(xlabel)
            ax.set_title(ptitle, fontsize=10)
            ax.grid(alpha=0.3)
            if row == 0 and col == 0 and (several or runs[0].label):
                ax.legend(fontsize=7)
    steps = [r.final()["env_steps"] or 0 for r in runs]
    default = (f"{runs[0].label}: {steps[0] / 1e6:.1f} M env steps" if not several
               else f"{len(runs)} runs, {min(steps) / 1e6:.1f}-{max(steps) / 1e6:.1f} M env steps")
    labels = axes[0][0].get_legend_handles_labels()[1]
    fig.suptitle(title or default, fontsize=11)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return labels


def main(argv=None):
    p = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run folders or progress.csv files (SB3 or JAX learner)")
    p.add_argument("--label", action="append", default=None,
                   help="a legend label per run, in order (default: the run folder's name)")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--json", type=Path, default=None, help="also write the final values per run, mean and spread")
    p.add_argument("--smooth", type=int, default=1, metavar="K",
                   help="plot each curve as the trailing mean of K logged points (default 1: raw)")
    p.add_argument("--title", default=None)
    p.add_argument("--no-mean", action="store_true",
                   help="runs of different configs: draw each, without the mean and min-max band of seeds")
    args = p.parse_args(argv)
    if args.label is not None and len(args.label) != len(args.runs):
        p.error(f"got {len(args.label)} --label for {len(args.runs)} runs; give one per run or none")
    if args.out.suffix.lower() != ".png":
        p.error(f"--out must be a .png file, got {args.out}")
    runs = [read_run(path, args.label[i] if args.label else None) for i, path in enumerate(args.runs)]
    if args.smooth < 1:
        p.error(f"--smooth must be >= 1, got {args.smooth}")
    plot(runs, args.out, args.title, args.smooth, show_mean=not args.no_mean)
    print(f"wrote {args.out} ({len(runs)} run{'s' * (len(runs) > 1)}: {', '.join(r.label for r in runs)})")
    if args.json:
        from quad_envs._files import write_json

        write_json(args.json, summary(runs))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    main()
