"""Time to quality: the training recipe (``quadtrack-train --preset recipe``, the JAX learner) run
with a wall-clock budget, then ``quadtrack-bench`` on the CPU env on the common 14 and the
held-out split. Writes one JSON with the training time, both benchmark summaries and the goals.

    python benchmarks/time_to_quality.py --time-budget 120 --out runs/ttq --json ttq.json
    python benchmarks/time_to_quality.py --small --time-budget 20 ...   # CPU smoke run
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path



def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--time-budget", type=float, default=120.0, help="training wall-clock seconds (default 120)")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    p.add_argument("--json", type=Path, required=True, help="result file")
    p.add_argument("--small", action="store_true", help="tiny batch, 2 trajectories: a smoke run")
    p.add_argument("extra", nargs="*", help="further quadtrack-train options, after --")
    args = p.parse_args(argv)
    from quad_envs.agents import train
    from quad_envs.bench import evaluate, summarize

    targs = ["--preset", "recipe", "--out", str(args.out), "--time-budget", str(args.time_budget),
             "--no-progress-bar", "--no-tensorboard", *args.extra]
    if args.small:
        targs += ["--num-envs", "64", "--trajectories", "line_x"]
    t0 = time.perf_counter()
    train.main(targs)
    train_wall = time.perf_counter() - t0
    run = json.loads((args.out / "run.json").read_text())
    result = {"train_wall_s": round(train_wall, 1), "env_steps": run.get("env_steps"), "train_command": targs,
              "hardware": run.get("hardware"), "versions": run.get("versions")}
    sets = {"common": "common", "held_out": "held_out"} if not args.small else {"common": ["line_x", "circle"]}
    for name, spec in sets.items():
        t1 = time.perf_counter()
        res = evaluate(str(args.out / "policy.npz"), spec)
        summ = summarize(res)
        result[name] = {"summary": summ, "eval_wall_s": round(time.perf_counter() - t1, 1),
                        "rows": [{k: r.to_row()[k] for k in ("name", "mean_cm", "completed", "mean_speed", "beats_table_ii")}
                                 for r in res]}
    c = result["common"]["summary"]
    result["summary"] = (f"common: {c['mean_cm']} cm, completion {c['completion_rate']}, beats II {c['beats_table_ii']}"
                         + (f"; held-out completion {result['held_out']['summary']['completion_rate']}" if "held_out" in result else ""))
    args.json.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(result["summary"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
