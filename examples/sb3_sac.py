"""Train Stable-Baselines3 SAC on ``gymnasium.make("QuadTrack-v0")`` (CPU MuJoCo env), then
benchmark it with ``quad_envs.bench.evaluate`` and write the result JSON.

    python examples/sb3_sac.py --steps 30000 --out runs/sac      # train, then bench common + held_out
    python examples/sb3_sac.py --smoke                           # a few seconds: CI's check

Writes into --out: ``model.zip`` (the SB3 checkpoint), ``run.json`` (budget, wall-clock,
hardware, command) and ``<set>.json`` per evaluated set (``quadtrack-bench --json``'s format).
SAC is off-policy (the family learning-to-fly uses): one env, a replay buffer, one gradient
step per env step. SB3's SAC defaults apply except where an option below says otherwise.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import quad_envs  # noqa: F401  (registers QuadTrack-v0)
from quad_envs import bench
from quad_envs._files import write_json
from quad_envs.benchmark.provenance import hardware


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=30_000, help="env steps to train (default 30,000)")
    p.add_argument("--trajectories", default="train", help="training pool: a tag or names (default: train)")
    p.add_argument("--learning-starts", type=int, default=1_000, help="random steps before learning (default 1,000)")
    p.add_argument("--gamma", type=float, default=0.98, help="discount (default 0.98, the reference's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval", default="common,held_out", help="comma-separated sets to benchmark (default: common,held_out)")
    p.add_argument("--out", default="runs/sac", help="output folder (default runs/sac)")
    p.add_argument("--smoke", action="store_true", help="tiny run: 300 steps, one short evaluation")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from stable_baselines3 import SAC
    import torch

    torch.set_num_threads(1)
    env_kwargs = {}
    if args.smoke:
        args.steps, args.learning_starts, args.eval = 300, 100, "line_x"
        env_kwargs = {"max_steps": 100}
    out = Path(args.out)
    env = gym.make("QuadTrack-v0", trajectories=args.trajectories, **env_kwargs)
    model = SAC("MlpPolicy", env, learning_starts=args.learning_starts, gamma=args.gamma,
                buffer_size=max(args.steps, 1), seed=args.seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    train_s = time.perf_counter() - start
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    run = {"learner": "stable-baselines3 SAC (MlpPolicy, SB3 defaults otherwise)", "env": "gymnasium.make('QuadTrack-v0')",
           "trajectories": args.trajectories, "env_steps": args.steps, "learning_starts": args.learning_starts,
           "gamma": args.gamma, "seed": args.seed, "wall_clock_s": round(train_s, 1), "hardware": hardware(),
           "command": shlex.join(["python", "examples/sb3_sac.py", *(sys.argv[1:] if argv is None else argv)])}
    write_json(out / "run.json", run)

    def policy(obs):  # obs (19,) -> action (4,), deterministic
        return model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)[0]

    for spec in [s.strip() for s in args.eval.split(",") if s.strip()]:
        results = bench.evaluate(policy, spec, episodes=1, seed=0, env_kwargs=env_kwargs)
        bench.write_json(results, out / f"{spec}.json", meta={"policy": f"SB3 SAC, {args.steps} env steps", "training": run})
        s = bench.summarize(results)
        print(f"{spec}: mean error {s['mean_cm']} cm, completion {s['completion_rate']:.0%}, "
              f"beats Table II {s['beats_table_ii']}")
    print(f"trained {args.steps} steps in {train_s:.0f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
