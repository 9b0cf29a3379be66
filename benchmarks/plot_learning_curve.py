"""Learning curve of a quadtrack-train run from its progress.csv: PNG of tracking error,
speed, waypoint captures and episode return against wall-clock time and env steps.

    python benchmarks/plot_learning_curve.py runs/<run>/progress.csv --out docs/learning_curve.png
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PANELS = (
    ("quadtrack/tracking_error", "tracking error (cm)", 100.0),
    ("quadtrack/speed", "speed (m/s)", 1.0),
    ("quadtrack/captured", "steps within 5 cm of the first target", 1.0),
    ("rollout/ep_rew_mean", "episode return", 1.0),
)


def read_progress(path: Path) -> list[dict[str, float]]:
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            rows.append({k: float(v) for k, v in row.items() if v not in ("", None)})
    if not rows:
        raise SystemExit(f"plot_learning_curve: error: {path} has no rows")
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("progress", type=Path, help="progress.csv of a run")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--title", default=None)
    args = p.parse_args(argv)
    if not args.progress.is_file():
        p.error(f"no such file: {args.progress}")
    rows = read_progress(args.progress)
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4 * len(PANELS), 3.2))
    for ax, (key, label, scale) in zip(axes, PANELS):
        pts = [(r["time/time_elapsed"] / 60.0, r[key] * scale) for r in rows if key in r and "time/time_elapsed" in r]
        if pts:
            ax.plot(*zip(*pts), lw=1.2)
        ax.set_xlabel("wall-clock time (min)")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    steps = rows[-1].get("time/total_timesteps", 0)
    fig.suptitle(args.title or f"{args.progress.parent.name}: {steps / 1e6:.1f} M env steps", fontsize=11)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
