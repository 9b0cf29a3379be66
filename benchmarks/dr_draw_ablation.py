"""Which factor of one DR draw crashes a policy: the draw of the benchmark's DR episode ``--episode``
(eval ranges), flown as drawn and then with one factor at a time put back to nominal, on the CPU
env (the benchmark's episode loop):

    python benchmarks/dr_draw_ablation.py --policy pretrained --episode 0 --trajectories line_x,circle

Prints the draw and, per trajectory, each variant's outcome (C completed, X crashed, T truncated),
steps and mean tracking error; ``--json`` writes them. Every variant passes its parameters as the
``domain_params`` reset option, so the observation noise is the same for all of them (and not the
benchmark episode's, which draws the parameters from the same stream).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from quad_envs.benchmark.evaluate import episode_steps, start_episode
from quad_envs.benchmark.policies import load_policy_spec, policy_env_kwargs
from quad_envs.benchmark.provenance import hardware
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task.randomization import DRParams

NOMINAL = {"no action delay": {"action_delay": 0}, "1 step of delay": {"action_delay": 1},
           "no motor lag": {"motor_tau": 0.0}, "nominal thrust-to-weight": {"mass_scale": 1.0, "thrust_scale": 1.0},
           "nominal inertia": {"inertia_scale": 1.0}, "nominal drag": {"drag_scale": 1.0},
           "no wind": {"wind": [0.0, 0.0, 0.0]}, "no push": {"push": [0.0, 0.0, 0.0]}}
"""Variants: DRParams fields set back (or part way) to nominal."""


def fly(env, policy, trajectory: str, seed: int, params: DRParams) -> dict:
    obs = start_episode(env, policy, trajectory, seed, domain_params=params)
    errors, last = [], None
    for last in episode_steps(env, policy, obs, trajectory):
        errors.append(last.info["tracking_error"])
    outcome = "C" if last.completed else ("X" if last.terminated else "T")
    return {"outcome": outcome, "steps": len(errors), "mean_cm": round(100.0 * float(np.mean(errors)), 2)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default="pretrained", help="what quadtrack-bench --policy takes (default: pretrained)")
    p.add_argument("--episode", type=int, default=0, help="the benchmark's DR episode (its seed; default 0)")
    p.add_argument("--trajectories", default="line_x,circle", help="comma list of dataset names (default line_x,circle)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    if args.episode < 0:
        p.error("--episode must be >= 0")
    try:
        policy, _ = load_policy_spec(args.policy, None, False)
    except (ValueError, FileNotFoundError) as exc:
        print(f"dr_draw_ablation.py: {exc}", file=sys.stderr)
        return 2
    kwargs = {**policy_env_kwargs(policy), "domain_randomization": "eval"}
    record = {"policy": args.policy, "episode": args.episode,
              "hardware": hardware(), "rows": {}}
    for name in args.trajectories.split(","):
        try:
            env = QuadTrackEnv(trajectory=name, **kwargs)
        except (ValueError, FileNotFoundError) as exc:
            print(f"dr_draw_ablation.py: {exc}", file=sys.stderr)
            return 2
        _, info = env.reset(seed=args.episode, options={"trajectory": name})  # the benchmark episode's draw
        drawn = DRParams(*(np.asarray(info[f"dr_{f}"]) for f in DRParams._fields))
        record["draw"] = {k: np.round(np.asarray(v, float), 4).tolist() for k, v in drawn._asdict().items()}
        rows = {"as drawn": fly(env, policy, name, args.episode, drawn)}
        for label, change in NOMINAL.items():
            params = drawn._replace(**{k: np.asarray(v, dtype=np.asarray(getattr(drawn, k)).dtype) for k, v in change.items()})
            rows[label] = fly(env, policy, name, args.episode, params)
        record["rows"][name] = rows
        print(name, " | ".join(f"{k}: {r['outcome']} {r['steps']} {r['mean_cm']} cm" for k, r in rows.items()), flush=True)
    print("draw:", record["draw"])
    if args.json:
        args.json.write_text(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
