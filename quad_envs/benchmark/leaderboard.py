"""Comparison tables of result JSON files: ``quadtrack-bench compare`` and ``quadtrack-bench
leaderboard``. Results measured on different benchmark versions are not placed in one table
unless asked (``--allow-mixed-versions``); then a version column tells them apart.

A leaderboard entry is a folder under ``benchmarks/results/leaderboard/`` holding
``entry.json`` (name, how it was made: commands, training budget, hardware, wall-clock) and the
result JSON files (``quadtrack-bench --json``) it names per evaluation set. See docs/benchmark.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from quad_envs import dataset
from quad_envs._files import atomic_write_text, sha256_file
from quad_envs.benchmark.provenance import result_vehicle, result_version
from quad_envs.benchmark.results import PROG
from quad_envs._cli import OneLineParser
from quad_envs.task.model import DEFAULT_VEHICLE

ENTRY_FILE = "entry.json"
RESULT_SETS = ("common", "held_out", "dr", "timed", "procedural")
"""Evaluation sets an entry may name: the 14 common trajectories, the held-out split, a
domain-randomised evaluation, a timed-mode evaluation and the procedural test set
(``--trajectories procedural:100``; each optional but ``common``). An entry folder's
``procedural.json`` is read as its ``procedural`` set when ``entry.json`` does not name one."""
PROCEDURAL_PATHS = 100
"""The leaderboard's procedural column flies ``procedural:100``."""
DEFAULT_ENTRIES = "benchmarks/results/leaderboard"
DEFAULT_OUT = "docs/leaderboard.md"
NOT_MEASURED = "n/m"


class MixedVersionsError(ValueError):
    """Results of different benchmark versions were put in one table without asking."""


def _read_json(path: Path):
    """The JSON in ``path``; a ValueError naming the file if it is not UTF-8 JSON text."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not JSON text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start} "
                         "is not UTF-8)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON ({exc})") from None


def is_timed(data: Mapping) -> bool:
    """A timed-mode agility file (``--reference-mode timed``): rows per commanded speed."""
    return "results_by_speed" in data


def result_rows(data: Mapping) -> list[dict]:
    """Every row of a loaded result: its ``rows``, or those of every speed of a timed file."""
    if is_timed(data):
        return [r for rows in data["results_by_speed"].values() for r in rows]
    return list(data["rows"])


def load_result(path) -> dict[str, Any]:
    """A result JSON written by ``quadtrack-bench --json`` / ``write_json`` (clear errors)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"result file not found: {path}")
    data = _read_json(path)
    agility = isinstance(data, dict) and {"meta", "results_by_speed"} <= set(data)
    if not agility and (not isinstance(data, dict) or not {"meta", "rows", "summary"} <= set(data)):
        raise ValueError(f"{path} is not a QuadTrack result file (expected keys meta, rows, summary; "
                         "or meta, results_by_speed for a timed-mode agility file)")
    by_speed = data.get("results_by_speed")
    groups = list(by_speed.values()) if agility and isinstance(by_speed, dict) else [by_speed if agility else data["rows"]]
    well_formed = isinstance(data["meta"], dict) and (agility or isinstance(data["summary"], dict)) and groups and all(
        isinstance(g, list) and g and all(isinstance(r, dict) and "name" in r for r in g) for g in groups)
    if not well_formed:
        raise ValueError(f"{path} is a malformed QuadTrack result file (meta and summary must be objects, "
                         "rows non-empty lists of rows with a name)")
    return data


def _summaries(label: str, data: Mapping) -> list[tuple[str, Mapping, list]]:
    """(row label, summary, rows): the file's, or one per speed of a timed file (its summary the
    means of the speed's rows, its error the schedule error; a timed result is not compared with
    Table II)."""
    from quad_envs.benchmark.variants import schedule_error

    if not is_timed(data):
        return [(label, data["summary"], data["rows"])]
    out = []
    for speed, rows in data["results_by_speed"].items():
        errors = [schedule_error(r) for r in rows]
        out.append((f"{label} at {speed} m/s", {
            "n_trajectories": len(rows),
            "mean_cm": None if None in errors else sum(errors) / len(errors),
            "completion_rate": sum(r.get("completion_rate") or 0.0 for r in rows) / len(rows),
            "beats_table_ii": None}, rows))
    return out


def check_dataset_trajectories(data: Mapping, where: str) -> None:
    """Refuse a result not flown on the shipped dataset: every trajectory file its ``meta``
    records must be a dataset CSV whose SHA-256 is the shipped one (or a path of the procedural
    test set with the digest this version draws), and every row one of them.
    A user's own CSVs (even named like dataset trajectories) are not a leaderboard set."""
    shipped = {Path(k).stem: sha256_file(p) for k, p in dataset.dataset_files().items() if k.endswith(".csv")}
    files = ((data.get("meta") or {}).get("trajectory_set") or {}).get("files")
    if not isinstance(files, list) or not files:
        raise ValueError(f"{where} records no trajectory files with digests (meta.trajectory_set); "
                         "evaluate with a current quadtrack-bench --json")
    from quad_envs.benchmark import procedural_set

    for f in files:
        f = f if isinstance(f, dict) else {}
        name = f.get("name")
        k = procedural_set.member_index(str(f.get("path", "")))
        if f.get("source") == "procedural" and k is not None and procedural_set.member_sha256(k) == f.get("sha256"):
            continue  # a path of the benchmark's procedural test set, as this version draws it
        if f.get("source") != "dataset" or shipped.get(name) != f.get("sha256"):
            raise ValueError(f"{where}: trajectory {name!r} was not flown on the shipped dataset's file "
                             f"(source {f.get('source')!r}, SHA-256 differs or missing); the leaderboard "
                             "ranks results on the dataset's trajectories only")
    unrecorded = sorted({r["name"] for r in result_rows(data)} - {f["name"] for f in files})
    if unrecorded:
        raise ValueError(f"{where}: rows {unrecorded} have no recorded trajectory file")


def check_versions(labelled: Sequence[tuple[str, Mapping]], allow_mixed: bool = False) -> list[str]:
    """The distinct benchmark versions of ``(label, result)`` pairs; raises
    :class:`MixedVersionsError` naming them if there are several and ``allow_mixed`` is off."""
    by_version: dict[str, list[str]] = {}
    for label, data in labelled:
        by_version.setdefault(result_version(data), []).append(label)
    if len(by_version) > 1 and not allow_mixed:
        parts = "; ".join(f"{v}: {', '.join(labels)}" for v, labels in sorted(by_version.items()))
        raise MixedVersionsError(f"results of different benchmark versions ({parts}) are not comparable; "
                                 "pass --allow-mixed-versions to tabulate them anyway")
    return sorted(by_version)


def _fmt(value, digits: int = 2, suffix: str = "") -> str:
    return NOT_MEASURED if value is None else f"{value:.{digits}f}{suffix}"


def _timed_rows(timed: Mapping) -> dict[str, list[dict]]:
    """An agility file's rows per speed, with the feasibility fields computed again by today's
    rule (:func:`~quad_envs.benchmark.feasibility.path_feasibility`, with the episode's time
    limit), from the dataset path, the vehicle limit the file recorded (else the shipped
    vehicle's) and the env the file records."""
    from quad_envs.benchmark.feasibility import WITHIN_CM, path_feasibility, sideways_accel_limit, timed_limits
    from quad_envs.benchmark.variants import schedule_error

    meta = timed.get("meta") or {}
    time_limit, accel = timed_limits(meta.get("env_config"), meta.get("ctrl_dt"))
    accel = float(timed.get("reference_accel", accel))
    out = {}
    for speed, rows in timed["results_by_speed"].items():
        filled = []
        for r in rows:
            a_max = r.get("sideways_accel_limit") or sideways_accel_limit()
            r = dict(r, speed=float(speed), sideways_accel_limit=a_max,
                     **path_feasibility(dataset.load(r["name"]).points, float(speed), a_max, time_limit, accel))
            error = schedule_error(r)
            r["completed_within_3cm"] = bool(r["completed"] and error is not None and error <= WITHIN_CM)
            filled.append(r)
        out[speed] = filled
    return out


def _timed_cell(timed: Mapping | None) -> str:
    """An agility file (``quadtrack-bench --reference-mode timed --speeds ...``): the feasible
    pairs completed within 3 cm, then per commanded speed the completion and mean schedule error;
    a plain timed result: its completion and mean schedule error."""
    if timed is None:
        return NOT_MEASURED
    if "results_by_speed" in timed:
        from quad_envs.benchmark.variants import agility_summary

        summary = agility_summary(_timed_rows(timed))
        cells = [f"{float(speed):g} m/s: {_pct(b['completion_rate'])}, {_fmt(b['schedule_error_mean_cm'])}"
                 for speed, b in summary["by_speed"].items()]
        return f"{summary['completed_within_3cm_feasible']} of {summary['feasible_pairs']} feasible; " + "; ".join(cells)
    s = timed["summary"]
    return f"{_pct(s.get('completion_rate'))}, {_fmt(s.get('schedule_error_mean_cm', s.get('mean_cm')))}"


def _pct(value) -> str:
    return NOT_MEASURED if value is None else f"{100 * value:.0f}%"


def _of(data: Mapping | None) -> str:
    """Completion with the number of trajectories flown: "42% of 11"."""
    if data is None:
        return NOT_MEASURED
    s = data.get("summary", {})
    return f"{_pct(s.get('completion_rate'))} of {s.get('n_trajectories')}"


def _mean_speed(data: Mapping) -> float | None:
    speeds = [r.get("mean_speed") for r in data.get("rows", []) if r.get("mean_speed") is not None]
    return sum(speeds) / len(speeds) if speeds else None


def compare_markdown(paths: Sequence[str], allow_mixed: bool = False) -> str:
    """One row per result file: policy, version, set, mean error, Table II wins, completion, speed."""
    loaded = [(str(p), load_result(p)) for p in paths]
    versions = check_versions(loaded, allow_mixed)
    lines = ["| result | policy | vehicle | benchmark | trajectories (set digest) | mean error (cm) | beats Table II "
             "| completion | mean speed (m/s) |", "| --- | --- | --- | --- | --- | ---: | ---: | ---: | ---: |"]
    for file_label, data in loaded:
        meta = data["meta"]
        digest = (meta.get("trajectory_set") or {}).get("sha256")
        for label, s, rows in _summaries(file_label, data):
            lines.append(f"| {label} | {meta.get('policy', '?')} | {result_vehicle(data)} | {result_version(data)} | "
                         f"{s.get('n_trajectories')} ({digest[:12] if digest else 'no digest'}) | {_fmt(s.get('mean_cm'))} | "
                         f"{s.get('beats_table_ii') or NOT_MEASURED} | {_pct(s.get('completion_rate'))} | "
                         f"{_fmt(_mean_speed({'rows': rows}))} |")
    if len(versions) > 1:
        lines += ["", f"Mixed benchmark versions ({', '.join(versions)}): these rows were not measured on the same task."]
    digests = {(d["meta"].get("trajectory_set") or {}).get("sha256") for _, d in loaded}
    if len(digests) > 1:
        lines += ["", "The rows were measured on different trajectory sets (digests differ)."]
    if len({result_vehicle(d) for _, d in loaded}) > 1:
        lines += ["", "The rows were flown on different vehicles."]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ leaderboard
def load_entries(folder) -> list[dict[str, Any]]:
    """Every ``*/entry.json`` under ``folder``, with its named result files loaded into
    ``entry["loaded"][set]``. A placeholder (``"status": "placeholder"``) is refused."""
    folder = Path(folder)
    files = sorted(folder.glob(f"*/{ENTRY_FILE}"))
    if not files:
        raise FileNotFoundError(f"no leaderboard entries (*/{ENTRY_FILE}) under {folder}")
    entries = []
    for file in files:
        entry = _read_json(file)
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ValueError(f"{file}: an entry needs a 'name'")
        results = entry.get("results") or {}
        unknown = set(results) - set(RESULT_SETS)
        if unknown:
            raise ValueError(f"{file}: unknown result sets {sorted(unknown)}; known: {', '.join(RESULT_SETS)}")
        if entry.get("status") == "placeholder":
            raise ValueError(f"{file}: placeholder entries are not allowed; measure the entry or remove its folder")
        if not results.get("common"):
            raise ValueError(f"{file}: a measured entry needs results.common (the 14 common trajectories)")
        if not results.get("procedural") and (file.parent / "procedural.json").is_file():
            results = dict(results, procedural="procedural.json")
            entry["results"] = results
        entry["loaded"] = {k: load_result(file.parent / v) for k, v in results.items() if v}
        for set_name, data in entry["loaded"].items():
            if set_name != "timed" and is_timed(data):
                raise ValueError(f"{file}: results.{set_name} ({results[set_name]}) is a timed-mode file "
                                 "(results_by_speed); it belongs under results.timed")
        procedural = entry["loaded"].get("procedural")
        if procedural is not None:
            want = [f"procedural_{k:04d}" for k in range(PROCEDURAL_PATHS)]
            if [r["name"] for r in procedural["rows"]] != want:
                raise ValueError(f"{file}: results.procedural must fly procedural:{PROCEDURAL_PATHS} "
                                 f"(quadtrack-bench --trajectories procedural:{PROCEDURAL_PATHS})")
        common = entry["loaded"].get("common")
        if common is not None:
            flown = [r["name"] for r in common["rows"]]
            if sorted(flown) != sorted(dataset.names("common")):
                raise ValueError(f"{file}: results.common must cover the 14 common trajectories, got {flown}")
        for set_name, data in entry["loaded"].items():
            check_dataset_trajectories(data, f"{file}: results.{set_name} ({results[set_name]})")
        vehicles = {result_vehicle(d) for d in entry["loaded"].values()}
        if len(vehicles) > 1:
            raise ValueError(f"{file}: its result files were flown on different vehicles {sorted(vehicles)}")
        entry["vehicle"] = vehicles.pop() if vehicles else entry.get("vehicle", DEFAULT_VEHICLE)
        entry["folder"] = file.parent.name
        entries.append(entry)
    return entries


def _budget(entry: Mapping) -> tuple[str, str]:
    """(env steps, wall-clock) cells: "none" for an untrained entry (``"training": null``)."""
    training = entry.get("training")
    if training is None:
        return "none", "none"
    steps, seconds = training.get("env_steps"), training.get("wall_clock_s")
    steps_cell = NOT_MEASURED if steps is None else (f"{steps / 1e6:.2f} M" if steps >= 1e5 else f"{steps:,}")
    time_cell = NOT_MEASURED if seconds is None else (f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.0f} s")
    return steps_cell, time_cell


def _sort_key(entry):
    s = entry["loaded"].get("common", {}).get("summary", {})
    vehicle = entry["vehicle"]
    return (vehicle != DEFAULT_VEHICLE, vehicle, -(s.get("completion_rate") or 0.0), s.get("mean_cm") or float("inf"),
            entry["name"])


def _completion_and_error(data: Mapping | None) -> str:
    """Completion and mean tracking error of a set: "42%, 1.23"."""
    if data is None:
        return NOT_MEASURED
    s = data.get("summary", {})
    return f"{_pct(s.get('completion_rate'))}, {_fmt(s.get('mean_cm'))}"


def _measured_cells(entry: Mapping) -> list[str]:
    """The row's cells measured by the benchmark (common, held-out, DR, timed, procedural)."""
    common, held, dr, timed, procedural = (entry["loaded"].get(k) for k in RESULT_SETS)
    cs = (common or {}).get("summary", {})
    return [_fmt(cs.get("mean_cm")), cs.get("beats_table_ii") or NOT_MEASURED, _pct(cs.get("completion_rate")),
            _fmt(_mean_speed(common) if common else None), _of(held),
            _pct((dr or {}).get("summary", {}).get("completion_rate")), _timed_cell(timed),
            _completion_and_error(procedural)]


def leaderboard_markdown(folder=DEFAULT_ENTRIES, allow_mixed: bool = False) -> str:
    """docs/leaderboard.md's text, from the entries under ``folder`` (deterministic)."""
    entries = sorted(load_entries(folder), key=_sort_key)
    labelled = [(f"{e['folder']}/{k}", d) for e in entries for k, d in e["loaded"].items()]
    versions = check_versions(labelled, allow_mixed)
    lines = [
        "# QuadTrack leaderboard",
        "",
        "<!-- Generated by `quadtrack-bench leaderboard` from benchmarks/results/leaderboard/*/entry.json: "
        "do not edit by hand. -->",
        "",
        "Common 14 = the trajectories of the report's Table II (1 episode each, seed 0, default env). Rows are "
        "grouped by vehicle (the default crazyflie first; `quadtrack-bench --vehicle`, docs/env.md) and ranked "
        "within it by completion on them, then mean tracking error. `n/m` = not measured. How each entry was "
        "made (commands, budget, hardware, wall-clock) is in its `entry.json`; how to add one: docs/benchmark.md. "
        f"Held-out = the {len(dataset.names('held_out'))} trajectories of the held-out split. Timed: of the "
        "(trajectory, speed) pairs within the vehicle's sideways acceleration limit along the whole path (from its "
        "model), those completed with a mean schedule error of at most 3 cm. "
        f"Procedural-{PROCEDURAL_PATHS} = `quadtrack-bench --trajectories procedural:{PROCEDURAL_PATHS}`, paths no "
        "policy trained on.",
        "",
        "| # | entry | vehicle | mean error, common 14 (cm) | beats Table II | completion | mean speed (m/s) "
        "| held-out completion | DR-eval completion | timed: feasible pairs completed within 3 cm (per speed: "
        f"completion, schedule error cm) | procedural-{PROCEDURAL_PATHS} (completion, error cm) | training env steps "
        "| training wall-clock | hardware | benchmark |",
        "| ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |",
    ]
    ranks: dict[str, int] = {}
    for e in entries:
        rank = ranks[e["vehicle"]] = ranks.get(e["vehicle"], 0) + 1
        cells = _measured_cells(e)
        if all(c == NOT_MEASURED for c in cells):
            raise ValueError(f"entry {e['folder']!r} ({e['name']}) has no measured cell (every one is {NOT_MEASURED}): "
                             "measure it or remove its folder")
        cells += list(_budget(e))
        version = ", ".join(sorted({result_version(d) for d in e["loaded"].values()})) or NOT_MEASURED
        lines.append(f"| {rank} | {e['name']} | {e['vehicle']} | " + " | ".join(cells)
                     + f" | {e.get('hardware') or NOT_MEASURED} | {version} |")
    notes = [f"- **{e['name']}**: {e['notes']}" for e in entries if e.get("notes")]
    if notes:
        lines += ["", "Notes:", "", *notes]
    if len(versions) > 1:
        lines += ["", f"Mixed benchmark versions ({', '.join(versions)}): rows were not measured on the same task."]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ command line
def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=PROG, description="Comparison tables of result JSON files (docs/benchmark.md).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    c = sub.add_parser("compare", help="one markdown table of several result JSON files")
    c.add_argument("results", nargs="+", metavar="RESULT.json")
    c.add_argument("--markdown", metavar="OUT", help="also write the table here")
    lb = sub.add_parser("leaderboard", help="generate docs/leaderboard.md from the committed entries")
    lb.add_argument("--entries", default=DEFAULT_ENTRIES, metavar="DIR", help=f"entry folders (default {DEFAULT_ENTRIES})")
    lb.add_argument("--out", default=DEFAULT_OUT, metavar="OUT", help=f"markdown to write (default {DEFAULT_OUT})")
    lb.add_argument("--check", action="store_true", help="write nothing; exit 1 if OUT differs from the generated table")
    for q in (c, lb):
        q.add_argument("--allow-mixed-versions", action="store_true",
                       help="tabulate results of different benchmark versions together (a version column tells them apart)")
    return p


def main(argv: Sequence[str]) -> int:
    try:
        args = _parser().parse_args(list(argv))
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        if args.command == "compare":
            text = compare_markdown(args.results, args.allow_mixed_versions)
            if args.markdown:
                atomic_write_text(args.markdown, text)
            sys.stdout.write(text)
            return 0
        text = leaderboard_markdown(args.entries, args.allow_mixed_versions)
        out = Path(args.out)
        if args.check:
            if not out.is_file() or out.read_text(encoding="utf-8") != text:
                print(f"{PROG}: {out} is stale: regenerate it with `{PROG} leaderboard`", file=sys.stderr)
                return 1
            return 0
        atomic_write_text(out, text)
        print(f"wrote {out} ({text.count(chr(10)) } lines)")
        return 0
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
