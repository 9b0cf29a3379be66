"""Writing benchmark results: JSON and markdown."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from quad_envs import _files
from quad_envs._files import json_safe
from quad_envs.benchmark.results import TrajectoryResult, summarize
from quad_envs.benchmark.provenance import benchmark_meta


def to_rows(results: Iterable[TrajectoryResult]) -> list[dict[str, Any]]:
    return [r.to_row() for r in results]


def to_json(results: Sequence[TrajectoryResult], meta: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """{"meta", "rows", "summary"}, JSON-safe (``json.dumps(..., allow_nan=False)`` passes). ``meta``
    always records the benchmark version, QuadTrack version, trajectory files with SHA-256
    digests, env options and seeds (:func:`quad_envs.benchmark.provenance.benchmark_meta`)."""
    import quad_envs

    out_meta = {"quadtrack_version": quad_envs.__version__, "metric_units": "cm (errors), m/s (speeds), s (time)"}
    if results:
        out_meta["ctrl_dt"] = results[0].ctrl_dt
    out_meta.update(json_safe(dict(meta or {})))
    out_meta.update(benchmark_meta(results))  # version, trajectory digests, env options, seeds: not overridable
    return {"meta": out_meta, "rows": to_rows(results), "summary": summarize(results)}


def write_json(results: Sequence[TrajectoryResult], path, meta: Mapping[str, Any] | None = None) -> Path:
    return _files.write_json(path, to_json(results, meta))


def format_number(value, digits: int = 2) -> str:
    """``value`` with ``digits`` decimals; a dash for None or a non-finite number."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{digits}f}"


def to_markdown(results: Sequence[TrajectoryResult], title: str | None = None) -> str:
    """A markdown table: our tracking error beside Table II's on its trajectories (our mean in
    bold and ✓ where it beats Table II's mean with every episode completed), then the
    completion, time, speeds, and the Spearman correlations of the set."""
    timed = bool(results) and all(r.timed for r in results)
    lines = []
    if title:
        lines += [f"### {title}", ""]
    error_head = "schedule error mean ± std (cm) | max | min | path error RMSE (cm)" if timed else \
        "mean ± std (cm) | max | min | RMSE (cm)"
    lines += [
        f"| trajectory | {error_head} | Table II mean ± std | max | min | beats II "
        "| completed | time (s) | mean / peak speed (m/s) | crashes |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | :---: | :---: | ---: | ---: | ---: |",
    ]
    for r in results:
        ref = r.table_ii
        beat = r.beats_table_ii
        mean = format_number(r.mean_cm)
        ours = f"**{mean}** ± {format_number(r.std_cm)}" if beat else f"{mean} ± {format_number(r.std_cm)}"
        crashes = sum(e.crashed for e in r.episodes)
        if crashes:  # a crash cuts the flight short: its error is never shown as low on its own
            ours += f" (crashed {crashes}/{r.n_episodes})"
        ref_cells = [f"{ref[0]:.2f} ± {ref[1]:.2f}", f"{ref[2]:.2f}", f"{ref[3]:.2f}"] if ref else ["—", "—", "—"]
        done = f"{r.completion_rate:.0%}" if r.n_episodes > 1 else ("yes" if r.completed else "no")
        lines.append(
            f"| {r.name} | {ours} | {format_number(r.max_cm)} | {format_number(r.min_cm)} | {format_number(r.rmse_cm)} | "
            + " | ".join(ref_cells)
            + f" | {'—' if beat is None else ('✓' if beat else '✗')} | {done} | {format_number(r.time_s)} | "
            f"{format_number(r.mean_speed)} / {format_number(r.peak_speed)} | {r.crash_rate:.0%} |"
        )
    s = summarize(results)
    lines.append("")
    error = (f"mean schedule error {format_number(s['schedule_error_mean_cm'])} cm, mean path error "
             f"{format_number(s['path_error_mean_cm'])} cm" if timed else f"mean tracking error {format_number(s['mean_cm'])} cm")
    lines.append(
        f"{s['n_trajectories']} trajectories, {results[0].n_episodes if results else 0} episode(s) each; "
        f"{error}; completion {format_number(100 * s['completion_rate'] if results else None, 0)}%"
        + (f"; beats Table II's mean on {s['beats_table_ii']}" if s.get("beats_table_ii") else "")
        + "."
    )
    rho = ", ".join(f"{m} {format_number(v)}" for m, v in s["spearman"].items())
    lines.append(f"Spearman correlation of complexity with mean {'schedule' if timed else 'tracking'} error: {rho}.")
    return "\n".join(lines) + "\n"


def write_markdown(results: Sequence[TrajectoryResult], path, title: str | None = None) -> Path:
    path = Path(path)
    _files.atomic_write_text(path, to_markdown(results, title))
    return path
