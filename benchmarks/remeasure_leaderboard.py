"""Re-run every leaderboard entry's evaluations with the commands its ``entry.json`` records, then
regenerate docs/leaderboard.md (and the README's copy of its top rows).

    python benchmarks/remeasure_leaderboard.py                      # every entry, every set
    python benchmarks/remeasure_leaderboard.py --entries baseline,behaviour_clone --jobs 2
    python benchmarks/remeasure_leaderboard.py --sets procedural --dry-run
    python benchmarks/remeasure_leaderboard.py --root /tmp/lb --entries baseline --sets common \\
        --extra-args "--max-steps 30" --leaderboard-out /tmp/lb.md --readme none   # a smoke check on a copy

Each entry's ``evaluation.commands`` maps a result set (common, held_out, dr, timed, procedural) to
a ``quadtrack-bench ...`` command; the command runs as ``python -m quad_envs.bench ...`` with this
interpreter, writing its ``--json`` file into the entry's folder under ``--root`` (the file name
the command gives). A command that is not a ``quadtrack-bench`` call (e.g. an example's Python
API) cannot be re-run here and is listed as skipped. After a run, ``entry.json`` records the
set's file under ``results`` (when it named none), its wall-clock under
``evaluation.wall_clock_s`` and the date and machine under ``evaluation.remeasured``. A failed
command is reported with its last lines and the script exits 1; the leaderboard is still
regenerated from what is there. Run it on a quiet machine: timings and nothing else depend on it.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import datetime
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETS = ("common", "held_out", "dr", "timed", "procedural")
README_BEGIN = "<!-- leaderboard:top (checked against docs/leaderboard.md by tests/test_versioning.py) -->"
README_END = "<!-- /leaderboard:top -->"


def plan(root: Path, names: list[str] | None, sets: list[str], extra: list[str]) -> tuple[list[dict], list[str]]:
    """(jobs, skipped): one job per (entry, set) with a re-runnable command."""
    folders = sorted(p.parent for p in root.glob("*/entry.json"))
    if names is not None:
        known = {f.name for f in folders}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise SystemExit(f"remeasure_leaderboard: unknown entries {unknown}; known: {', '.join(sorted(known))}")
        folders = [f for f in folders if f.name in names]
    jobs, skipped = [], []
    for folder in folders:
        entry = json.loads((folder / "entry.json").read_text(encoding="utf-8"))
        commands = (entry.get("evaluation") or {}).get("commands") or {}
        for name in sets:
            command = commands.get(name)
            if not command:
                continue
            argv = shlex.split(command)
            if not argv or argv[0] != "quadtrack-bench" or "--json" not in argv:
                skipped.append(f"{folder.name}/{name}: not a quadtrack-bench --json command: {command}")
                continue
            i = argv.index("--json") + 1
            out = folder / Path(argv[i]).name
            argv[i] = str(out)
            jobs.append({"entry": folder.name, "folder": folder, "set": name, "out": out,
                         "argv": [sys.executable, "-m", "quad_envs.bench", *argv[1:], *extra]})
    return jobs, skipped


def run(job: dict) -> dict:
    start = time.perf_counter()
    proc = subprocess.run(job["argv"], cwd=ROOT, capture_output=True, text=True)
    return dict(job, rc=proc.returncode, seconds=round(time.perf_counter() - start, 1),
                tail="\n".join((proc.stdout + proc.stderr).strip().splitlines()[-5:]))


def record(done: list[dict]) -> None:
    """Write each successful run into its entry.json (results file, wall-clock, when and where)."""
    from quad_envs.benchmark.provenance import hardware

    today = datetime.date.today().isoformat()
    for folder in sorted({d["folder"] for d in done if d["rc"] == 0}):
        path = folder / "entry.json"
        entry = json.loads(path.read_text(encoding="utf-8"))
        evaluation = entry.setdefault("evaluation", {})
        for d in (d for d in done if d["folder"] == folder and d["rc"] == 0):
            results = entry.setdefault("results", {})
            if not results.get(d["set"]):
                results[d["set"]] = d["out"].name
            evaluation.setdefault("wall_clock_s", {})[d["set"]] = d["seconds"]
            evaluation.setdefault("remeasured", {})[d["set"]] = f"{today}, {hardware()}"
        path.write_text(json.dumps(entry, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")


def regenerate(root: Path, out: Path, readme: Path | None) -> None:
    from quad_envs.benchmark.leaderboard import leaderboard_markdown

    text = leaderboard_markdown(root)
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    if readme is None:
        return
    body = readme.read_text(encoding="utf-8")
    head, rest = body.split(README_BEGIN + "\n", 1)
    block, tail = rest.split(README_END, 1)
    n = max(4, sum(line.startswith("|") for line in block.splitlines()))
    rows = [line for line in text.splitlines() if line.startswith("|")][:n]
    readme.write_text(head + README_BEGIN + "\n" + "\n".join(rows) + "\n" + README_END + tail, encoding="utf-8")
    print(f"updated the leaderboard's top rows in {readme}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--entries", default=None, help="comma-separated entry folders (default: all)")
    p.add_argument("--sets", default=",".join(SETS), help=f"result sets to re-run (default: {','.join(SETS)})")
    p.add_argument("--jobs", type=int, default=1, help="commands run at once (default 1)")
    p.add_argument("--root", type=Path, default=ROOT / "benchmarks" / "results" / "leaderboard",
                   help="the entry folders (default: the committed ones)")
    p.add_argument("--extra-args", default="", help="appended to every command (smoke checks only: such results "
                                                     "are not the leaderboard's)")
    p.add_argument("--leaderboard-out", type=Path, default=ROOT / "docs" / "leaderboard.md")
    p.add_argument("--readme", default=str(ROOT / "README.md"), help="README whose top rows to update, or 'none'")
    p.add_argument("--dry-run", action="store_true", help="print the commands, run nothing, write nothing")
    args = p.parse_args(argv)
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    bad = [s for s in sets if s not in SETS]
    if bad or not sets:
        p.error(f"--sets: unknown {bad}; known: {', '.join(SETS)}")
    if args.jobs < 1:
        p.error("--jobs must be >= 1")
    names = None if args.entries is None else [n.strip() for n in args.entries.split(",") if n.strip()]
    jobs, skipped = plan(args.root, names, sets, shlex.split(args.extra_args))
    for s in skipped:
        print(f"skipped {s}")
    if args.dry_run:
        for j in jobs:
            print(f"{j['entry']}/{j['set']}: {shlex.join(j['argv'])}")
        return 0
    done = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for d in pool.map(run, jobs):
            status = "ok" if d["rc"] == 0 else f"FAILED (exit {d['rc']})"
            print(f"{d['entry']}/{d['set']}: {status} in {d['seconds']} s" + ("" if d["rc"] == 0 else f"\n{d['tail']}"))
            done.append(d)
    record(done)
    regenerate(args.root, args.leaderboard_out, None if args.readme == "none" else Path(args.readme))
    return 0 if all(d["rc"] == 0 for d in done) else 1


if __name__ == "__main__":
    sys.exit(main())
