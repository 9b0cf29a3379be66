"""Fly trained run folders (or policy files) through the four benchmark sets of issue 25 with
``quadtrack-bench`` on the CPU env, and print one markdown row per policy, plus the median of
runs named ``NAME_s<seed>``:

    python benchmarks/evaluate_runs.py runs/sweep/recipe_s0 runs/sweep/recipe_s1 ... [--out DIR]

The sets: the common 14; the held-out split; DR eval ranges with 5 episodes per common
trajectory; the timed reference at 1 and 2 m/s. Each result JSON is written to
``RUN/eval/<set>.json`` (or ``--out/<name>/``), and an existing one is reused unless ``--redo``.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path

SETS = {
    "common": ["--trajectories", "common"],
    "held_out": ["--trajectories", "held_out"],
    "dr": ["--trajectories", "common", "--domain-randomization", "eval", "--episodes", "5"],
    "timed": ["--trajectories", "common", "--reference-mode", "timed", "--speeds", "1,2"],
}
COLUMNS = ("env steps", "common completed", "beats Table II", "beats it at >= 1 m/s", "mean error", "mean speed",
           "held-out completed, error", "DR completed",
           "timed 1 m/s: feasible within 3 cm (completed, mean schedule error on the feasible)", "timed 2 m/s: the same")


def policy_of(path: Path) -> str:
    """The ``--policy`` of a run folder, a policy file, or a named policy (``baseline_timed``)."""
    return str(path / "policy.npz") if path.is_dir() else str(path)


def is_named(path: Path) -> bool:
    return not path.exists() and path.name == str(path) and "." not in path.name


def evaluate_sets(path: Path, folder: Path, redo: bool = False) -> dict[str, dict]:
    from quad_envs.benchmark import main as bench

    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, args in SETS.items():
        target = folder / f"{name}.json"
        if redo or not target.exists():
            rc = bench(["--policy", policy_of(path), *args, "--json", str(target), "--quiet"])
            if rc != 0:
                raise SystemExit(f"quadtrack-bench failed ({rc}) on {path}, set {name}")
        out[name] = json.loads(target.read_text())
    return out


def measures(path: Path, res: dict[str, dict]) -> dict[str, float]:
    """The numbers of one row, as numbers (medians are taken of these)."""
    common, held = res["common"], res["held_out"]
    rows = common["rows"]
    speeds = [r["mean_speed"] for r in rows if r.get("mean_speed") is not None]
    timed = res["timed"]["summary"]["by_speed"]
    steps = None
    # the run record: in a run folder, beside a run's policy.npz, or NAME.run.json beside NAME.npz (shipped)
    if path.is_dir():
        run = path / "run.json"
    else:
        run = path.parent / "run.json" if path.name == "policy.npz" else path.with_suffix(".run.json")
    if run.exists():
        steps = json.loads(run.read_text()).get("env_steps")
    out = {
        "env_steps": steps,
        "common_completed": sum(bool(r["completed"]) for r in rows),
        "beats_table_ii": sum(bool(r.get("beats_table_ii")) for r in rows),
        "fast": sum(bool(r.get("beats_table_ii")) and (r.get("mean_speed") or 0) >= 1.0 for r in rows),
        "mean_cm": common["summary"]["mean_cm"],
        "mean_speed": sum(speeds) / len(speeds) if speeds else float("nan"),
        "held_completed": sum(bool(r["completed"]) for r in held["rows"]),
        "held_total": len(held["rows"]),
        "held_cm": held["summary"]["mean_cm"],
        "dr_completed": res["dr"]["summary"]["completion_rate"],
    }
    for speed in ("1", "2"):
        rows_v = res["timed"]["results_by_speed"][speed]
        feasible = [r for r in rows_v if r["feasible"]]
        out[f"timed{speed}_within"] = timed[speed]["completed_within_3cm_feasible"]
        out[f"timed{speed}_feasible"] = timed[speed]["feasible_pairs"]
        out[f"timed{speed}_completed"] = sum(bool(r["completed"]) for r in rows_v)
        out[f"timed{speed}_cm"] = statistics.fmean(r["schedule_error_mean_cm"] for r in feasible) if feasible else float("nan")
    return out


def row(name: str, m: dict[str, float]) -> str:
    steps = f"{m['env_steps'] / 1e6:.1f} M" if m.get("env_steps") else "-"
    cells = [steps, f"{m['common_completed']:g}/14", f"{m['beats_table_ii']:g}/14", f"{m['fast']:g}/14",
             f"{m['mean_cm']:.2f} cm", f"{m['mean_speed']:.2f} m/s",
             f"{m['held_completed']:g}/{m['held_total']:g}, {m['held_cm']:.2f} cm", f"{100 * m['dr_completed']:.0f}%",
             *(f"{m[f'timed{v}_within']:g}/{m[f'timed{v}_feasible']:g} ({m[f'timed{v}_completed']:g}/14 completed, "
               f"{m[f'timed{v}_cm']:.2f} cm)" for v in ("1", "2"))]
    return f"| {name} | " + " | ".join(cells) + " |"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", type=Path, nargs="+",
                   help="run folders (with policy.npz), .npz policy files or named policies (baseline_timed)")
    p.add_argument("--out", type=Path, default=None, help="write the result JSONs here, one folder per run")
    p.add_argument("--redo", action="store_true", help="evaluate again even where a result JSON exists")
    p.add_argument("--json", type=Path, default=None, help="also write every row's numbers here")
    args = p.parse_args(argv)
    for path in args.runs:
        if not (is_named(path) or Path(policy_of(path)).exists()):
            p.error(f"no policy at {policy_of(path)}")
    table, by_config = {}, {}
    for path in args.runs:
        name = path.stem if path.is_file() else path.name
        if is_named(path) and not args.out:
            p.error(f"a named policy ({path}) needs --out")
        folder = (args.out / name) if args.out else (path.parent / f"{name}_eval" if path.is_file() else path / "eval")
        table[name] = measures(path, evaluate_sets(path, folder, args.redo))
        by_config.setdefault(re.sub(r"_s\d+$", "", name), []).append(table[name])
        print(row(name, table[name]), flush=True)
    print("\n| run | " + " | ".join(COLUMNS) + " |\n|" + " --- |" * (len(COLUMNS) + 1))
    for name, m in table.items():
        print(row(name, m))
    for config, ms in by_config.items():
        if len(ms) > 1:
            med = {k: statistics.median([m[k] for m in ms if m[k] is not None] or [0]) for k in ms[0]}
            print(row(f"{config}: median of {len(ms)}", med))
    if args.json:
        args.json.write_text(json.dumps(table, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
