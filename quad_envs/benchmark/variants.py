"""Robustness (domain randomisation) and agility (timed reference) reports.

- Robustness: ``quadtrack-bench --domain-randomization eval --episodes K`` flies K draws
  per trajectory; :func:`robustness_markdown` gives, per trajectory, the mean tracking error
  over all steps, the worst episode's mean error, the worst step, and the completion rate.
- Agility: ``quadtrack-bench --reference-mode timed --speeds 1,2,3`` flies each trajectory
  at each commanded speed; :func:`agility_rows` gives per (trajectory, speed) the schedule and
  path errors, completion and the share of the path within the vehicle's sideways limit,
  :func:`agility_summary` counts the feasible pairs completed within 3 cm,
  :func:`agility_markdown` tabulates them and :func:`plot_agility` draws error against speed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from quad_envs.benchmark.feasibility import WITHIN_CM, path_feasibility, sideways_accel_limit, timed_limits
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


def agility_rows(by_speed: Mapping[float, Sequence[TrajectoryResult]]) -> dict[str, list[dict]]:
    """The JSON rows per speed (key ``f"{speed:g}"``): each result's timed row (schedule and path
    errors, see :data:`~quad_envs.benchmark.results.TIMED_ERROR_KEYS`) with ``speed``, the
    vehicle's ``sideways_accel_limit`` (m/s^2, from the model flown), the path's
    ``max_sideways_accel`` at that speed, ``share_within_limit`` (of its length), ``schedule_s``
    and ``within_time`` (the schedule reaches the path's end within the episode), ``feasible``
    (within the limit along its whole length, and within the time) and ``completed_within_3cm``."""
    out = {}
    for speed, results in by_speed.items():
        rows = []
        for r in results:
            a_max = sideways_accel_limit(r.vehicle)
            time_limit, accel = timed_limits(r.env_config, r.ctrl_dt)
            row = dict(r.to_row(), speed=float(speed), sideways_accel_limit=a_max,
                       **path_feasibility(r.points, speed, a_max, time_limit, accel))
            error = row.get("schedule_error_mean_cm")
            row["completed_within_3cm"] = bool(row["completed"] and error is not None and error <= WITHIN_CM)
            rows.append(row)
        out[f"{speed:g}"] = rows
    return out


def schedule_error(row: Mapping) -> float | None:
    """A timed row's mean schedule error (cm); rows written before the timed keys were renamed
    call it ``mean_cm``."""
    return row.get("schedule_error_mean_cm", row.get("mean_cm"))


def _mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def agility_summary(rows_by_speed: Mapping[str, Sequence[Mapping]]) -> dict:
    """Counts over the (trajectory, speed) pairs of :func:`agility_rows`: ``feasible_pairs``, and
    ``completed_within_3cm_feasible`` among them (the agility score), with per speed the
    completion, mean schedule and path errors and the feasible count; ``line`` says it in words."""
    pairs = [r for rows in rows_by_speed.values() for r in rows]
    feasible = [r for r in pairs if r["feasible"]]
    k = sum(bool(r["completed_within_3cm"]) for r in feasible)
    limits = sorted({round(r["sideways_accel_limit"], 3) for r in pairs})
    by_speed = {speed: {"pairs": len(rows), "feasible_pairs": sum(bool(r["feasible"]) for r in rows),
                        "completed_within_3cm_feasible": sum(bool(r["feasible"] and r["completed_within_3cm"])
                                                             for r in rows),
                        "completion_rate": _mean(r["completion_rate"] for r in rows),
                        "schedule_error_mean_cm": _mean(schedule_error(r) for r in rows),
                        "path_error_mean_cm": _mean(r.get("path_error_mean_cm") for r in rows)}
                for speed, rows in rows_by_speed.items()}
    limit_text = ", ".join(f"{a:.1f}" for a in limits)
    line = (f"completed within {WITHIN_CM:g} cm: {k} of the {len(feasible)} feasible pairs "
            f"({len(pairs)} (trajectory, speed) pairs flown; feasible = within the vehicle's sideways "
            f"acceleration limit, {limit_text} m/s^2 from its model, along the whole path, and the schedule "
            f"ends within the episode)")
    return {"pairs": len(pairs), "feasible_pairs": len(feasible), "completed_within_3cm_feasible": k,
            "within_cm": WITHIN_CM, "sideways_accel_limit": limits[0] if len(limits) == 1 else limits,
            "by_speed": by_speed, "line": line}


def agility_markdown(rows_by_speed: Mapping[str, Sequence[Mapping]], title: str) -> str:
    """Per trajectory and speed: schedule error / path error (cm), completion, and the share of
    the path within the vehicle's sideways limit; then the per-speed means and the summary line."""
    speeds = list(rows_by_speed)
    names = [r["name"] for r in rows_by_speed[speeds[0]]]
    head = " | ".join(f"{s} m/s" for s in speeds)
    lines = [f"## {title}", "",
             "Each cell: mean schedule error (to the scheduled point) / mean path error (to the polyline), cm; "
             "completion rate; share of the path within the vehicle's sideways acceleration limit "
             "(100% = feasible).", "",
             f"| trajectory | {head} |", "| --- |" + " --- |" * len(speeds)]

    def cm(value):
        return "—" if value is None else f"{value:.2f}"

    for i, name in enumerate(names):
        cells = []
        for s in speeds:
            r = rows_by_speed[s][i]
            cells.append(f"{cm(schedule_error(r))} / {cm(r.get('path_error_mean_cm'))} ({r['completion_rate']:.0%}; "
                         f"{100 * r['share_within_limit']:.0f}%)")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    summary = agility_summary(rows_by_speed)
    mean = []
    for s in speeds:
        b = summary["by_speed"][s]
        mean.append(f"{cm(b['schedule_error_mean_cm'])} / {cm(b['path_error_mean_cm'])} ({b['completion_rate']:.0%}; "
                    f"{b['feasible_pairs']}/{b['pairs']} feasible)")
    lines.append("| **all** | " + " | ".join(mean) + " |")
    lines += ["", summary["line"][0].upper() + summary["line"][1:] + "."]
    return "\n".join(lines) + "\n"


def plot_agility(rows_by_speed: Mapping[str, Sequence[Mapping]], out_dir) -> Path:
    """``agility.png``: mean schedule error against commanded speed, one line per trajectory;
    filled markers where the pair is feasible, open ones beyond the vehicle's sideways limit, and
    a dotted line at the speed where each curved path reaches the limit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speeds = list(rows_by_speed)
    xs = np.array([float(s) for s in speeds])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    limit = None
    for i, r in enumerate(rows_by_speed[speeds[0]]):
        rows = [rows_by_speed[s][i] for s in speeds]
        ys = np.array([np.nan if schedule_error(q) is None else schedule_error(q) for q in rows], dtype=float)
        ok = np.array([bool(q["feasible"]) for q in rows])
        (line,) = ax.plot(xs, ys, "-", lw=1.0, label=r["name"])
        ax.plot(xs[ok], ys[ok], "o", color=line.get_color(), ms=4)
        ax.plot(xs[~ok], ys[~ok], "o", mfc="none", color=line.get_color(), ms=5)
        v_lim = limit_speed(rows[0])
        if v_lim is not None and xs.min() <= v_lim <= xs.max():
            ax.axvline(v_lim, color=line.get_color(), ls=":", lw=0.8)
        limit = rows[0]["sideways_accel_limit"]
    ax.set_xlabel("commanded speed (m/s)")
    ax.set_ylabel("mean schedule error (cm)")
    ax.set_yscale("log")
    ax.set_title(f"open markers: beyond the sideways limit ({limit:.1f} m/s^2, from the model); "
                 "dotted: each path's limit speed", fontsize=8)
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)
    path = out / "agility.png"
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def limit_speed(row: Mapping) -> float | None:
    """The speed at which a row's path first reaches the sideways limit (None for a straight
    path), from the row's speed and the largest sideways acceleration it takes there."""
    need = row["max_sideways_accel"]
    if need <= 0:
        return None
    return float(row["speed"] * np.sqrt(row["sideways_accel_limit"] / need))
