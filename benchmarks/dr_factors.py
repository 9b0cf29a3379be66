"""Which part of the eval domain randomisation costs a policy its completions: the common set
flown with each factor group at its eval range and the rest nominal, next to all of them and
none, on the CPU env (``quad_envs.bench.evaluate``, the benchmark's own episodes):

    python benchmarks/dr_factors.py --policy pretrained --episodes 5 --json factors.json

Prints one row per group (completed, crashed, mean error of the completed); with ``--json``
writes them. The groups partition the ``DRConfig`` fields of ``DR_PRESETS["eval"]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from quad_envs.bench import evaluate
from quad_envs.benchmark.provenance import hardware
from quad_envs.task.config import DR_PRESETS, DRConfig

GROUPS = {
    "push": ("push_force",),
    "wind": ("wind_force",),
    "action_delay": ("action_delay",),
    "motor_lag": ("motor_tau",),
    "obs_noise": ("obs_noise_pos", "obs_noise_vel", "obs_noise_att", "obs_noise_rate"),
    "body": ("mass_scale", "inertia_scale", "thrust_scale", "drag_scale"),
}
"""Factor groups: DRConfig fields drawn together."""


def group_config(fields: tuple[str, ...], base: DRConfig = DR_PRESETS["eval"]) -> DRConfig:
    """``base``'s ranges for ``fields``, nominal elsewhere."""
    return DRConfig(**{f: getattr(base, f) for f in fields})


def configs(names) -> dict[str, DRConfig | None]:
    out = {"none": None, "all": DR_PRESETS["eval"]}
    out.update({n: group_config(GROUPS[n]) for n in names})
    return out


def summarise(results) -> dict:
    rows = [r.to_row() for r in results]
    done = [r["mean_cm"] for r in rows if r["completed"] and r.get("mean_cm") is not None]
    n = len(rows)
    return {"completed": sum(r["completion_rate"] for r in rows) / n, "crashed": sum(r["crash_rate"] for r in rows) / n,
            "truncated": sum(r["truncation_rate"] for r in rows) / n,
            "mean_cm_completed": sum(done) / len(done) if done else None}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default="pretrained", help="what quadtrack-bench --policy takes (default: pretrained)")
    p.add_argument("--trajectories", default="common")
    p.add_argument("--episodes", type=int, default=5, help="episodes per trajectory and group (default 5)")
    p.add_argument("--groups", default=",".join(GROUPS), help=f"comma list of {', '.join(GROUPS)} (default: all)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    names = [g.strip() for g in args.groups.split(",")]
    unknown = [g for g in names if g not in GROUPS]
    if unknown or args.episodes < 1:
        p.error(f"--groups: unknown {unknown} (known: {', '.join(GROUPS)})" if unknown else "--episodes must be >= 1")
    table = {}
    print(f"{'group':14s} completed crashed truncated  error (completed)")
    for name, dr in configs(names).items():
        t0 = time.perf_counter()
        try:
            results = evaluate(args.policy, args.trajectories, episodes=args.episodes, seed=0,
                               env_kwargs={"domain_randomization": dr})
        except (ValueError, FileNotFoundError) as exc:
            print(f"dr_factors.py: {exc}", file=sys.stderr)
            return 2
        row = table[name] = dict(summarise(results), wall_s=round(time.perf_counter() - t0, 1))
        err = "-" if row["mean_cm_completed"] is None else f"{row['mean_cm_completed']:.2f} cm"
        print(f"{name:14s} {row['completed']:9.0%} {row['crashed']:7.0%} {row['truncated']:9.0%}  {err}", flush=True)
    if args.json:
        record = {"policy": args.policy, "trajectories": args.trajectories, "episodes": args.episodes,
                  "eval_ranges": dataclasses.asdict(DR_PRESETS["eval"]), "groups": {k: list(v) for k, v in GROUPS.items()},
                  "hardware": hardware(), "rows": table}
        args.json.write_text(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
